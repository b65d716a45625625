"""The compiled time-scaled step (:mod:`wdcmm_qp.kernels.ts_kernel`, :mod:`wdcmm_qp.kernels.ts_run`)
against :class:`~wdcmm_qp.qp.priority_law.TimeScaledLaw` in Python."""

from __future__ import annotations

import numpy as np
import pytest

from wdcmm_qp import CircleTask, load_formulation, simulate
from wdcmm_qp.errors import SolverError
from wdcmm_qp.kernels.closed_form import structure
from wdcmm_qp.kernels.ts_kernel import ts_kernel
from wdcmm_qp.kernels.ts_run import FLAGGED, _Stage
from wdcmm_qp.laws import make_law
from wdcmm_qp.qp.damper import MARGIN
from wdcmm_qp.qp.eq4 import metric
from wdcmm_qp.qp.priority import MU_LP
from wdcmm_qp.tasks import VTask

SCALED = ("wdcmm_qp_timescaled_limits", "scheme1_qp_timescaled_limits")
EPS = np.finfo(float).eps
ARRAYS = ("q", "pose", "qdot", "r", "r_d", "w", "w_arm")


def _no_damper(name):
    form = load_formulation(name)
    return form.with_params(name=f"{name}_no_damper", tables={k: v for k, v in form.tables.items() if k != "damper"})


def _stage(robot, kin, name, task):
    form = load_formulation(name)
    law = make_law(form, robot.n_q, robot=robot)
    law.bind(dt=0.01)
    ref = task.reference(kin.evaluate(task.initial_p(robot.n_arm)).position)
    kernel = ts_kernel(robot, structure(form, robot.n_q)[0], law.backend.settings)
    assert kernel is not None and kernel.compiled
    return _Stage(kernel, law, form, robot, kin, ref, np.r_[task.initial_p(robot.n_arm), 0.0, 0.0, 0.0]), law


def _states(res):
    """The states y = [p, phi_l, phi_r, tau] of a recorded run."""
    return np.c_[res.pose, res.q[:, 2:], res.q[:, :2], res.extra["progress_tau"]]


@pytest.mark.parametrize("name", [*SCALED, _no_damper(SCALED[0])], ids=[*SCALED, "no_damper"])
@pytest.mark.parametrize("task", [CircleTask(duration=1.0), VTask(duration=1.0)], ids=["circle", "V"])
def test_each_step_agrees_with_the_python_law(robot, kin, name, task):
    """At every recorded state of a Python run from the paper's initial state (with its previous
    velocity), the compiled step's velocity and progress rate are within 1e-9 relative of the Python
    law's (measured: at most 2.8e-11, Scheme 2 on the circle); steps inside the limits to 1e-12.
    Elsewhere the agreement is the certified accuracy of the progress stage (the tests below)."""
    b = simulate(robot, name, task, kinematics=kin, compiled=False)
    stage, law = _stage(robot, kin, name, task)
    n_p, nq = 3 + robot.n_arm, robot.n_q
    solved = 0
    for i, y in enumerate(_states(b)):
        stage.set_prev(None if i == 0 else b.qdot[i - 1])
        ydot, out, _, facts = stage(y)
        assert facts is None  # certified in C: no step of these runs is handed back
        qdot, info = out[n_p + 3 + 5:n_p + 3 + 5 + nq], out[n_p + 3 + 5 + nq:]
        bound = 1e-9 if info[0] else 1e-12
        scale = max(1.0, float(np.abs(b.qdot[i]).max()))
        assert np.abs(qdot - b.qdot[i]).max() <= bound * scale, i
        assert abs(ydot[-1] - b.extra["progress_rate"][i]) <= bound, i
        assert (b.extra["solver_status"][i] == "closed form feasible") == (info[0] == 0.0), i
        assert info[1] <= 1e-9 and info[2] <= law.stationarity_tol  # the compiled certificate holds
        solved += int(info[0])
    assert solved > 0  # the limits bind: the stages were solved


def _agree_within_the_certified_accuracy(robot, kin, name, task):
    """Per step at the Python run's states: the compiled velocity within
    ``max(1e-9, (stat_C + stat_Py + eps) / (MU_LP lambda_min(M)))`` relative of the Python law's
    where both solved the stages (stat: each one's certified relative stationarity; the progress
    stage's Hessian is MU_LP M, so a residual r leaves its d0 determined only to r / (MU_LP
    lambda_min(M))), 1e-12 where x4(1) is feasible; steps where the Python law's WDCMM stage failed
    (it integrates the progress stage's point) are counted, not compared. Returns the largest
    ratio of the difference to that bound."""
    b = simulate(robot, name, task, kinematics=kin, compiled=False)
    stage, law = _stage(robot, kin, name, task)
    n_p, nq = 3 + robot.n_arm, robot.n_q
    worst = 0.0
    for i, y in enumerate(_states(b)):
        stage.set_prev(None if i == 0 else b.qdot[i - 1])
        _, out, _, facts = stage(y)
        status = str(b.extra["solver_status"][i])
        if facts is not None or status not in ("optimal", "closed form feasible"):
            continue  # handed to the law in C's stead, or the law's own fallback
        qdot, info = out[n_p + 3 + 5:n_p + 3 + 5 + nq], out[n_p + 3 + 5 + nq:]
        lam_min = np.linalg.eigvalsh(metric(kin.evaluate(y[:n_p]).J, eta=law.eta, Lambda=law.Lambda))[0]
        stat = info[2] + b.extra["cert_stationarity"][i] + EPS
        bound = max(1e-9, stat / (MU_LP * lam_min)) if info[0] else 1e-12
        err = float(np.abs(qdot - b.qdot[i]).max()) / max(1.0, float(np.abs(b.qdot[i]).max()))
        assert err <= bound, (i, err, bound)
        worst = max(worst, err / bound)
    return worst


def test_each_step_from_another_start_agrees_within_the_certified_accuracy(robot, kin):
    """The WMSDM with every joint at 0.3 rad (measured: up to 5.5e-5 relative, 0.017 of the bound)."""
    task = CircleTask(duration=1.0, theta0=(0.3,) * robot.n_arm)
    assert _agree_within_the_certified_accuracy(robot, kin, SCALED[1], task) <= 1.0


@pytest.mark.slow
@pytest.mark.parametrize("name", SCALED)
def test_each_step_on_another_arm_agrees_within_the_certified_accuracy(name):
    """The 7-joint iiwa-like arm (its own kernel; measured: up to 1e-4 relative, 0.042 of the bound)."""
    from wdcmm_qp import Kinematics, load_robot

    arm = load_robot("iiwa7_like")
    task = CircleTask(duration=1.0, theta0=tuple(arm.home) if arm.home is not None else (0.3,) * arm.n_arm)
    assert _agree_within_the_certified_accuracy(arm, Kinematics(arm), name, task) <= 1.0


@pytest.mark.parametrize("name", SCALED)
def test_the_run_agrees_with_the_python_loop(robot, kin, name):
    task = CircleTask(duration=1.0)
    a = simulate(robot, name, task, kinematics=kin)  # compiled: the default
    b = simulate(robot, name, task, kinematics=kin, compiled=False)
    assert a.params["kernel"]["loop"] == "ts_step" and a.params["kernel"]["python_steps"] == 0
    assert "kernel" not in b.params  # compiled=False: the Python loop and law
    assert np.array_equal(a.t, b.t)
    for k in ARRAYS:
        x, y = getattr(a, k), getattr(b, k)
        assert np.abs(x - y).max() <= 1e-8 * max(1.0, np.abs(y).max()), k
    assert set(a.extra) == set(b.extra)
    np.testing.assert_allclose(a.extra["progress_tau"], b.extra["progress_tau"], rtol=0, atol=1e-8)
    assert np.array_equal(a.extra["solver_status"], b.extra["solver_status"])
    assert np.all(a.extra["cert_ok"] == 1.0) and np.nanmax(a.extra["cert_stationarity"]) <= 1e-8
    assert a.events["path_completed"] == b.events["path_completed"]


def test_uncertified_stages_go_to_the_python_law(robot, kin, monkeypatch):
    """With the compiled certificate made impossible (stationarity tolerance 0), every solved stage is
    handed to the Python law, which certifies it; the run still agrees and counts them."""
    init = _Stage.__init__

    def strict(self, *args, **kw):
        init(self, *args, **kw)
        self.call.inputs[2][1] = 0.0  # prm[1]: the stationarity tolerance of the compiled check

    monkeypatch.setattr(_Stage, "__init__", strict)
    task = CircleTask(duration=0.5)
    a = simulate(robot, "wdcmm_qp_timescaled_limits", task, kinematics=kin)
    b = simulate(robot, "wdcmm_qp_timescaled_limits", task, kinematics=kin, compiled=False)
    solved = int(np.sum(b.extra["solver_status"] != "closed form feasible"))
    assert solved > 0 and a.params["kernel"]["python_steps"] >= solved
    assert a.params["kernel"]["python_reasons"]
    for k in ARRAYS:
        x, y = getattr(a, k), getattr(b, k)
        assert np.abs(x - y).max() <= 1e-8 * max(1.0, np.abs(y).max()), k
    assert np.all(a.extra["cert_ok"] == 1.0)
    assert a.params["kernel"]["python_reasons"] == [FLAGGED]


def test_a_stage_that_fails_in_python_too_reruns_the_python_loop(robot, kin, monkeypatch):
    """Where the law fails on a handed-back stage, simulate runs the whole trajectory in the Python
    loop with a fresh law (which then makes the run, or raises the run's error) and says why."""
    def fail(self, *args):
        raise SolverError("stand-in failure", problem=None, solver="daqp", status="infeasible")

    monkeypatch.setattr(_Stage, "_python", fail)
    monkeypatch.setattr(_Stage, "__call__", lambda self, y: self._python(y, None, None, "test"))
    task = CircleTask(duration=0.2)
    a = simulate(robot, "wdcmm_qp_timescaled_limits", task, kinematics=kin)
    b = simulate(robot, "wdcmm_qp_timescaled_limits", task, kinematics=kin, compiled=False)
    assert "failed there too" in a.params["kernel"]["fallback"]
    for k in ARRAYS:
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert a.events == b.events


def test_another_solver_runs_the_python_loop(robot, kin):
    task = CircleTask(duration=0.1)
    a = simulate(robot, "wdcmm_qp_timescaled_limits", task, kinematics=kin, law_options={"solver": "quadprog"})
    assert "solver 'quadprog'" in a.params["kernel"]["fallback"]
    b = simulate(robot, "wdcmm_qp_timescaled_limits", task, kinematics=kin, compiled=False,
                 law_options={"solver": "quadprog"})
    for k in ARRAYS:
        assert np.array_equal(getattr(a, k), getattr(b, k)), k


def test_an_empty_box_and_a_conflicting_damper_are_handed_back(robot, kin):
    """An empty box (lb > ub) and a damper row that no velocity in the box satisfies: the kernel does
    not settle them (its flag, or DAQP's failure) and the Python law takes the stage."""
    task = CircleTask(duration=1.0)
    stage, law = _stage(robot, kin, "wdcmm_qp_timescaled_limits", task)
    y = np.r_[task.initial_p(robot.n_arm), 0.0, 0.0, 0.0]
    nq = robot.n_q
    lim = stage.lim0.copy()
    stage.lim0[nq] = stage.lim0[0] - 1.0  # the kernel's box: ub[0] below lb[0]
    stage.set_prev(None)
    _, _, _, facts = stage(y)
    assert stage.count == 1 and facts is not None and facts["cert_ok"] == 1.0  # the law, in its own box
    stage.lim0[:] = lim
    stage.set_prev(None)
    assert stage(y)[3] is None and stage.count == 1  # the same state in the kernel's own box: settled in C
    # the damper's floor out of reach, for the kernel and the law alike: a^T x >= gain (c - w_arm)
    d = law.damper
    d.w_arm0 = 1e9
    stage.call.inputs[5][2] = (d.floor + min(MARGIN, (1.0 - d.floor) / 2)) * d.w_arm0
    stage.y_in[:] = y
    stage.call.eval()
    assert stage.call._buf.ret() != 0  # DAQP: infeasible progress stage, the call fails
    with pytest.raises(SolverError):  # the law's policy ("raise"), as in the Python loop
        stage(y)
    assert stage.count == 2


def _suite_helix_piece(duration):
    """The suite's helix on iiwa7_like (wdcmm_qp_timescaled_limits), its nominal duration shortened to
    ``duration`` [s]: from ~0.7 of the path on, not even sigma = 0 keeps the path inside the limits."""
    import dataclasses

    from wdcmm_qp.suite.spec import make_suite_spec

    spec = make_suite_spec(["wdcmm_qp_timescaled_limits"], ["iiwa7_like"], trajectories=["helix"])
    cfg = next(iter(spec.configs.values()))
    return cfg.model_copy(update={"task": dataclasses.replace(cfg.task, duration=duration)})


def test_the_suite_helix_leaves_the_path_in_c():
    """Where the progress stage is infeasible (checked independently: HiGHS finds the same LPs
    infeasible) the law leaves the path (tracking first at sigma = 0); the compiled loop takes those
    stages with the compiled tracking-first step instead of handing them to Python. Measured on a
    6 s piece (1801 steps): 1417 path-left stages, all compiled, 1 handed back (before: 1418 handed
    back); the bound 10 leaves room for an occasional stage whose compiled certificate is stricter
    than the law's (then Python takes it, as it should)."""
    res = simulate(_suite_helix_piece(6.0))
    k = res.params["kernel"]
    assert k["loop"] == "ts_step"
    assert k["python_steps"] <= 10, k
    assert res.events["path_left_steps"] >= 1000 and k["path_left_compiled"] >= res.events["path_left_steps"] - 10
    left = res.extra["progress_rate"] == 0.0
    assert left.sum() > 100 and np.all(res.extra["cert_ok"] == 1.0)
    assert np.nanmax(res.extra["bound_violation"]) <= 1e-9


def test_the_suite_helix_path_left_stages_agree_with_the_python_law(monkeypatch):
    """At every stage the compiled loop takes as path-left, the Python law at the same state (its
    own progress stage and tracking-first stages, DAQP's Python package) also leaves the path
    (sigma = 0) with the same velocity, within 1e-5 relative: both are tracking-first steps whose
    stage 1 is certified only to STAGE1_STATIONARITY = 1e-6 relative stationarity (measured: at most
    1.2e-6, median ~5e-10)."""
    left = _Stage._path_left
    seen = []

    def checked(self, y, r_d):
        out = left(self, y, r_d)
        if out is not None:
            events = dict(self.law.events)
            n_p = self.n_p
            ks = self.kin.evaluate(y[:n_p])
            q = np.concatenate((y[n_p:n_p + 2], y[3:n_p]))
            qdot, sigma = self.law.step(ks, self.ref.path(y[-1])[1], self.lam * (r_d - ks.position), q=q,
                                        qdot_prev=self._prev)
            self.law.events.clear()
            self.law.events.update(events)
            x = out[1][n_p + 3 + 5:n_p + 3 + 5 + self.nq]
            seen.append((sigma, float(np.abs(x - qdot).max()) / max(1.0, float(np.abs(qdot).max()))))
        return out

    monkeypatch.setattr(_Stage, "_path_left", checked)
    res = simulate(_suite_helix_piece(6.0))
    assert res.params["kernel"]["path_left_compiled"] == len(seen) > 1000
    sigma, err = np.array(seen).T
    assert np.all(sigma == 0.0)
    assert err.max() <= 1e-5, err.max()
