"""The compiled tracking-first loop (``simulate(..., compiled=True)`` for ``objective =
"tracking_first"``: :mod:`wdcmm_qp.kernels.priority_run`).

References: the Python :class:`~wdcmm_qp.qp.priority_law.TrackingFirstLaw` (numpy eq. (4) and
metric, the DAQP backend, the NNLS certificate) at the compiled run's own recorded states, and
whole Python runs (short: the closed loop amplifies rounding once bounds bind)."""

from __future__ import annotations

import numpy as np
import pytest

from wdcmm_qp import CircleTask, SimulationError, VTask, load_formulation, simulate
from wdcmm_qp.kernels import priority_run
from wdcmm_qp.qp import make_qp_law
from wdcmm_qp.qp.backends import make_backend
from wdcmm_qp.qp.priority import tracking_stage
from wdcmm_qp.resolution import wdcmm_velocity
from wdcmm_qp.simulator import _anchored

ARRAYS = ("q", "pose", "qdot", "r", "r_d", "w", "w_arm")
EPS = float(np.finfo(float).eps)


def _variant(name: str, *, kappa: float | None = None, damper: bool = True, stationarity: float | None = None):
    base = load_formulation(name)
    tables = {k: dict(v) if isinstance(v, dict) else v for k, v in base.tables.items()}
    if kappa is not None:
        tables["qp"]["tracking_tolerance"] = kappa
    if not damper:
        tables.pop("damper", None)
    if stationarity is not None:
        tables["certificate"] = {"stationarity": stationarity}
    return base.with_params(name=f"{name}_variant", tables=tables)


def _python_law(robot, form, res, **kw):
    """A fresh Python law bound to the run's step, its damper's w_arm(0) that of the run's start."""
    law = make_qp_law(form, robot.n_q, robot=robot, **kw)
    law.bind(dt=float(res.params["dt_s"]))
    if law.damper is not None:
        law.damper.w_arm0 = float(res.w_arm[0])
    return law


def _state(res, k):
    return np.r_[res.pose[k], res.q[k, 2:]]


def _reference_steps(robot, kin, form, task, res):
    """The Python law at each recorded state of the compiled run ``res`` (its previous velocity the
    recorded one): ``(qdot, statuses, bound)``. The reference asks DAQP for ``primal_tol = 1e-12``
    (the compiled stages' own): at the law's default 1e-9 its DAQP leaves rows violated by up to
    1e-9 m/s (measured 9.5e-10), which moves a WDCMM stage's point by up to ~1e-8. ``bound`` per
    step: ``max(1e-9, eps cond(H1_FF))``, H1_FF the tracking stage's Hessian on the coordinates
    free at its solution (cond up to ~1/MU_TRACK where more coordinates are free than J has rows:
    the stage then fixes them only to that, and rounding-level differences of x4 between the
    kernel and numpy move the point by as much)."""
    law = _python_law(robot, form, res, settings={"primal_tol": 1e-12})
    ref = _anchored(task, kin.evaluate(_state(res, 0)).position)
    out, status, bound = [], [], []
    for k in range(len(res.t)):
        ks = kin.evaluate(_state(res, k))
        rd, vd = ref(float(res.t[k]), 1)
        prev = res.qdot[k - 1] if k > 0 else None
        rp = vd + form.lambda_p * (rd - ks.position)
        out.append(law(ks, rp, q=res.q[k], qdot_prev=prev))
        status.append(law.last_info["solver_status"])
        x4 = wdcmm_velocity(ks.J, ks.xi, rp, nu=law.nu, eta=law.eta, Lambda=law.Lambda)
        lb, ub, _ = law.box(res.q[k], prev)
        prob = tracking_stage(ks.J, x4, lb, ub, law._damper_row(ks))
        d = np.asarray(make_backend("daqp", robot.n_q, settings={"primal_tol": 1e-12}).solve(prob).x)
        free = (d > prob.lb + 1e-12) & (d < prob.ub - 1e-12)
        cond = float(np.linalg.cond(prob.H[np.ix_(free, free)])) if free.any() else 1.0
        bound.append(max(1e-9, EPS * cond))
    return np.array(out), status, np.array(bound)


def _agree(res, qdot, bound):
    """Per step, |qdot - reference| / max(1, |reference|) within the step's bound."""
    err = np.max(np.abs(res.qdot - qdot), axis=1) / np.maximum(1.0, np.max(np.abs(qdot), axis=1))
    assert np.all(err <= bound), f"worst step {int(np.argmax(err / bound))}: {float(np.max(err / bound)):.3g} x bound"


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


@pytest.mark.parametrize("kappa", [None, 0.0], ids=["tolerance_0.1", "strict"])
def test_compiled_steps_agree_with_the_python_law(robot, kin, kappa):
    """At every recorded state of a compiled run the Python law gives the same velocity (within
    :func:`_reference_steps`' bound: 1e-9 at most steps, measured <= 2.4e-11 there), status and
    certificate outcome; the loop took every step itself."""
    form = _variant("wdcmm_qp_priority_limits", kappa=kappa)
    task = CircleTask(duration=1.5)
    res = simulate(robot, form, task, kinematics=kin, compiled=True)
    k = res.params["kernel"]
    assert k["loop"] == "tf_rk4" and k["python_steps"] == 0
    qdot, status, bound = _reference_steps(robot, kin, form, task, res)
    _agree(res, qdot, bound)
    assert np.mean(bound == 1e-9) > 0.5  # the loose bound is the exception
    assert list(res.extra["solver_status"]) == status
    assert set(status) >= {"optimal"}  # the stages were solved, not only eq. (4) taken
    assert np.all(res.extra["cert_ok"] == 1.0) and np.all(res.extra["bound_violation"] <= 1e-9)
    assert np.all(res.extra["cert_stationarity"] <= 1e-6)


def test_compiled_run_matches_the_python_run(robot, kin):
    """Whole runs, compiled and Python, with the damper and the tracking tolerance: the same arrays
    (1e-9; measured 3e-11 on qdot over 3 s), facts and events; the damper's floor holds."""
    task = CircleTask(duration=1.0)
    a = simulate(robot, "wdcmm_qp_priority_limits", task, kinematics=kin, compiled=True)
    b = simulate(robot, "wdcmm_qp_priority_limits", task, kinematics=kin, compiled=False)
    assert "kernel" in a.params and a.params["kernel"]["python_steps"] == 0
    assert b.params.get("kernel", {}).get("loop") is None  # compiled=False: the Python loop
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert _rel(x, y) <= 1e-9, name
    assert set(a.extra) == set(b.extra)
    assert a.events == b.events
    assert np.array_equal(a.extra["solver_status"], b.extra["solver_status"])
    assert np.allclose(a.extra["tracking_loss"], b.extra["tracking_loss"], rtol=1e-9, atol=1e-9)
    assert np.min(a.w_arm / a.w_arm[0]) >= 0.5


def test_without_damper(robot, kin):
    form = _variant("wdcmm_qp_priority_limits", damper=False)
    task = CircleTask(duration=1.0)
    res = simulate(robot, form, task, kinematics=kin, compiled=True)
    assert res.params["kernel"]["python_steps"] == 0
    qdot, status, bound = _reference_steps(robot, kin, form, task, res)
    _agree(res, qdot, bound)
    assert list(res.extra["solver_status"]) == status


def test_a_second_run_takes_its_own_w_arm0(robot, kin):
    """The damper's w_arm(0) is taken per run (a fresh law each run): a second run of the same
    problem is identical to the first."""
    task = CircleTask(duration=0.5)
    a = simulate(robot, "wdcmm_qp_priority_limits", task, kinematics=kin, compiled=True)
    b = simulate(robot, "wdcmm_qp_priority_limits", task, kinematics=kin, compiled=True)
    assert np.array_equal(a.qdot, b.qdot)


def test_stage2_failure_keeps_stage1(robot, kin):
    """A WDCMM stage that does not certify (a stationarity tolerance no solve meets) leaves the
    tracking stage's certified point, counted in ``secondary_failures``; that point is the
    Python tracking stage's solution at the same state (DAQP backend, 1e-9)."""
    form = _variant("wdcmm_qp_priority_limits", stationarity=1e-300)
    task = CircleTask(duration=0.5)
    res = simulate(robot, form, task, kinematics=kin, compiled=True)
    st = res.extra["solver_status"]
    only = np.flatnonzero(np.char.startswith(st.astype(str), "tracking stage only"))
    assert only.size > 0 and res.events["secondary_failures"] >= only.size
    law = _python_law(robot, form, res)
    ref = _anchored(task, kin.evaluate(_state(res, 0)).position)
    for k in only[:20]:
        ks = kin.evaluate(_state(res, k))
        rd, vd = ref(float(res.t[k]), 1)
        x4 = wdcmm_velocity(ks.J, ks.xi, vd + form.lambda_p * (rd - ks.position), nu=law.nu, eta=law.eta,
                            Lambda=law.Lambda)
        lb, ub, _ = law.box(res.q[k], res.qdot[k - 1] if k else None)
        prob = tracking_stage(ks.J, x4, lb, ub, law._damper_row(ks))
        sol = law.backend.solve(prob)
        assert sol.success
        x1 = np.clip(x4 + sol.x, lb, ub)
        # stage 1 fixes only J d (cond(J^T J + mu I) ~ 1/mu): compare its task velocity
        assert np.max(np.abs(ks.J @ (res.qdot[k] - x1))) <= 1e-9 * max(1.0, float(np.max(np.abs(ks.J @ x4))))


def test_steps_the_kernel_cannot_settle_go_to_the_python_law(robot, kin, monkeypatch):
    """A row tolerance no step meets flags every step that solves a stage: each is handed to the
    Python law (counted in ``python_steps``), and the run is the Python run."""
    real = priority_run.tf_prm

    def strict(*args):
        prm = real(*args)
        prm[-5] = -1.0  # row_tol < 0: no tracking stage certifies
        return prm

    monkeypatch.setattr(priority_run, "tf_prm", strict)
    task = CircleTask(duration=0.5)
    a = simulate(robot, "wdcmm_qp_priority_limits", task, kinematics=kin, compiled=True)
    b = simulate(robot, "wdcmm_qp_priority_limits", task, kinematics=kin, compiled=False)
    k = a.params["kernel"]
    n_solved = int(np.sum(b.extra["solver_status"] != "closed form feasible"))
    assert k["loop"] == "tf_rk4" and k["python_steps"] >= n_solved > 0
    assert any("cannot settle" in r for r in k["python_reasons"])
    for name in ARRAYS:
        assert _rel(getattr(a, name), getattr(b, name)) <= 1e-9, name
    assert np.array_equal(a.extra["solver_status"], b.extra["solver_status"])
    assert a.events == b.events


@pytest.mark.slow
@pytest.mark.parametrize("name", ["scheme1_qp_priority_limits", "wdcmm_qp_priority_accel", "scheme1_qp_priority_accel"])
@pytest.mark.parametrize("kappa", [None, 0.0], ids=["tolerance_0.1", "strict"])
def test_other_tracking_first_formulations(robot, kin, name, kappa):
    form = _variant(name, kappa=kappa)
    task = CircleTask(duration=1.5)
    res = simulate(robot, form, task, kinematics=kin, compiled=True)
    assert res.params["kernel"]["loop"] == "tf_rk4" and res.params["kernel"]["python_steps"] == 0
    qdot, status, bound = _reference_steps(robot, kin, form, task, res)
    _agree(res, qdot, bound)
    assert list(res.extra["solver_status"]) == status


@pytest.mark.slow
def test_v_across_its_breakpoint(robot, kin):
    """The paper's V: its turn is a breakpoint (the RK4 step split there, the sub-step after it
    with the recorded previous velocity): every recorded step agrees with the Python law within
    the bound."""
    form = load_formulation("wdcmm_qp_priority_limits")
    task = VTask()
    res = simulate(robot, form, task, kinematics=kin, compiled=True)
    assert res.params["kernel"]["loop"] == "tf_rk4"
    qdot, status, bound = _reference_steps(robot, kin, form, task, res)
    _agree(res, qdot, bound)
    assert list(res.extra["solver_status"]) == status


def test_a_step_python_cannot_take_either_raises_as_python_does(robot, kin):
    """A V too fast for the limits: DAQP cycles on a tracking stage, the kernel hands the step to
    the Python law, which fails there too under ``policy = "raise"``; the run is then the Python
    loop's, with its error."""
    task = VTask(duration=6.0)
    with pytest.raises(SimulationError) as compiled:
        simulate(robot, "wdcmm_qp_priority_limits", task, kinematics=kin, compiled=True)
    with pytest.raises(SimulationError) as python:
        simulate(robot, "wdcmm_qp_priority_limits", task, kinematics=kin, compiled=False)
    assert str(compiled.value) == str(python.value) and "tracking stage" in str(python.value)
    assert compiled.value.step == python.value.step
