"""The compiled QP loop (``simulate(..., compiled=True)`` for QP laws) and the compiled QP step.

References: the uncompiled QP law (numpy SVDs, the DAQP backend, the generic certificate) at the
loop's own states; whole uncompiled runs where the closed loop is not sensitive. With
``wdcmm_qp_limits`` and its variants it is (see tests/test_kernel_qp.py: once the wheel bound is
active, a rounding-level difference grows to millimetres, between two uncompiled solvers too),
so those are compared step by step only.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fault_tasks import BrokenCircle

from wdcmm_qp import CircleTask, ConfigError, load_formulation, simulate
from wdcmm_qp.errors import SolverError, WdcmmError
from wdcmm_qp.kernels.qp_control import CompiledQPStep
from wdcmm_qp.kernels.qp_run import STOPS
from wdcmm_qp.qp import make_qp_law
from wdcmm_qp.qp.eq4 import metric
from wdcmm_qp.trajectories.paper import VTrajectory

pytestmark = pytest.mark.filterwarnings("ignore:CompiledQPStep is deprecated:DeprecationWarning")

ARRAYS = ("q", "pose", "qdot", "r", "r_d", "w", "w_arm")
CIRCLE = CircleTask(duration=8.0)
EPS = float(np.finfo(float).eps)


def _law(robot, form, dt):
    law = make_qp_law(load_formulation(form), robot.n_q, robot=robot)
    law.bind(dt=dt)
    return law


def _used_loop(res) -> bool:
    return res.params["kernel"].get("loop") == "qp_rk4"


def _law_at_own_states(robot, kin, res, form, task):
    """(worst relative difference of the uncompiled law's qdot from the run's, given the run's
    previous velocity, at every recorded state; that law's box_relaxed per state)."""
    form = load_formulation(form)
    law = make_qp_law(form, robot.n_q, robot=robot)
    law.bind(dt=res.params["dt_s"])
    ref = task.reference(res.r[0])
    worst, relaxed = 0.0, []
    for k in range(len(res.t)):
        p = np.r_[res.pose[k], res.q[k, 2:]]
        prev = res.qdot[k - 1] if k else None
        ks = kin.evaluate(p)
        r_d, v_d = ref(float(res.t[k]))
        x = law(ks, v_d + form.lambda_p * (r_d - ks.position), q=res.q[k], qdot_prev=prev)
        worst = max(worst, float(np.max(np.abs(x - res.qdot[k]))) / max(1.0, float(np.max(np.abs(x)))))
        lb, ub, infeasible = law.box(res.q[k], prev)
        if infeasible:  # the policy's relaxed box
            lb, ub = law.limits.relaxed_box(res.q[k], prev, law.dt)
        assert np.all(res.qdot[k] >= lb - 1e-9) and np.all(res.qdot[k] <= ub + 1e-9)
        relaxed.append(law.last_info["box_relaxed"])
    return worst, np.array(relaxed)


@pytest.mark.parametrize(("name", "task"), [("wdcmm_qp_limits", CIRCLE), ("wdcmm_qp_limits", VTrajectory()),
                                            ("wdcmm_qp_joint_limits", CIRCLE), ("wdcmm_qp_accel", VTrajectory()),
                                            ("wdcmm_qp_accel", CIRCLE)])
def test_loop_is_the_law_at_its_own_states(robot, kin, name, task):
    """At every recorded state of the compiled loop, the uncompiled law, given the loop's previous
    velocity, gives the loop's velocity; and the recorded certificate holds."""
    res = simulate(robot, name, task, kinematics=kin, compiled=True)
    assert _used_loop(res) and res.complete
    worst, _ = _law_at_own_states(robot, kin, res, name, task)
    active = int(np.sum(res.extra["solver_status"] == "optimal"))
    assert worst <= 1e-9, worst  # measured 3.5e-12; 4.7e-10 next to a floored metric (accel, circle)
    assert 0 < active
    assert np.nanmax(res.extra["bound_violation"]) <= 1e-9
    assert np.all(res.extra["cert_stationarity"] <= res.params["law"]["certificate"]["stationarity"])
    inside = res.extra["solver_status"] == "inside_box"
    assert np.all(res.extra["solver_iterations"][inside] == 0.0)


@pytest.mark.parametrize("name", ["scheme1_qp_limits", "scheme1_qp_accel", "wdcmm_qp"])
@pytest.mark.parametrize("task", [CIRCLE, VTrajectory(), VTrajectory(timing="corners", duration=20.005)],
                         ids=["circle", "v", "v-corner-inside-a-step"])
def test_whole_runs_agree_where_the_loop_is_not_sensitive(robot, kin, name, task):
    """Stages 2-4 (their previous velocity), the acceleration bound from rest, and a breakpoint
    inside a step (the V's corner at t = 10.0025 s: a sub-step after it, not recorded), over whole
    runs."""
    a = simulate(robot, name, task, kinematics=kin, compiled=True)
    b = simulate(robot, name, task, kinematics=kin, compiled=False)
    assert _used_loop(a)
    assert np.array_equal(a.t, b.t) and set(a.extra) == set(b.extra) and a.events == b.events
    for k in ARRAYS:
        assert float(np.max(np.abs(getattr(a, k) - getattr(b, k)))) <= 1e-10, k
    m = a.metrics  # the times the loop does not measure are NaN and left out, not NaN metrics
    assert "solve_time_median_us" not in m and m["solver_success_rate"] == 1.0


def test_floored_metric_steps_stay_in_the_loop(robot, kin):
    """wdcmm_qp_accel on the circle reaches, from t = 7.82 s, states whose metric the numpy law
    floors: the loop floors it too (the law at those states: the test above) and hands nothing back."""
    a = simulate(robot, "wdcmm_qp_accel", CIRCLE, kinematics=kin, compiled=True)
    assert _used_loop(a) and a.complete and a.params["kernel"]["python_steps"] == 0
    assert np.all(np.isnan(a.extra["build_time"]))  # no row stepped in Python
    b = simulate(robot, "wdcmm_qp_accel", CIRCLE, kinematics=kin, compiled=False)
    assert a.events == b.events


def test_handed_back_steps_follow_the_policy(robot, kin):
    """Limits in conflict now and then (a narrow joint window, a small acceleration bound) under the
    policy "clip": every infeasible step is handed back, relaxed by
    the law in Python as in the uncompiled run (same events, same arrays), and the loop resumes."""
    f = load_formulation("wdcmm_qp_accel")
    th0 = np.array(CIRCLE.theta0)
    lim = {**f.tables["limits"], "acceleration": 0.05,
           "joint_position": {"gain": 5.0, "lower": (th0 - 0.02).tolist(), "upper": (th0 + 0.02).tolist()}}
    f = f.with_params(tables={**f.tables, "limits": lim, "fallback": {"policy": "clip"}})
    task = CircleTask(duration=4.0)
    a = simulate(robot, f, task, kinematics=kin, compiled=True)
    b = simulate(robot, f, task, kinematics=kin, compiled=False)
    assert _used_loop(a) and a.params["kernel"]["python_steps"] > 0
    assert a.events == b.events and a.events["infeasible_steps"] > 0
    assert 0 < a.params["kernel"]["python_steps"] < len(a.t)  # the loop resumed in between
    assert set(a.params["kernel"]["python_reasons"]) <= {STOPS[3], STOPS[4]}  # the empty box
    worst, relaxed = _law_at_own_states(robot, kin, a, f, task)
    assert worst <= 1e-9, worst
    assert np.array_equal(a.extra["box_relaxed"], relaxed) and relaxed.sum() > 0
    # whole runs: the same to 4e-9 rad over the 4 s (the narrow window amplifies rounding)
    assert float(np.max(np.abs(a.q - b.q))) <= 1e-7


def test_other_solvers_run_in_python(robot, kin):
    a = simulate(robot, "scheme1_qp_limits", CircleTask(duration=2.0), kinematics=kin, compiled=True,
                 law_options={"solver": "quadprog"})
    assert "solver 'quadprog'" in a.params["kernel"]["fallback"]
    assert a.params["law"]["backend"]["name"].endswith("quadprog")


def test_failures_are_the_python_loops(robot, kin):
    """A NaN reference and an empty box stop the loop; the run then fails as the uncompiled one
    (the law's input error, the solver error of the infeasible box in a SimulationError)."""
    for task, form in ((BrokenCircle(duration=2.0), "wdcmm_qp_limits"), (CIRCLE, _conflicting())):
        with pytest.raises(WdcmmError) as ea:
            simulate(robot, form, task, kinematics=kin, compiled=True)
        with pytest.raises(WdcmmError) as eb:
            simulate(robot, form, task, kinematics=kin, compiled=False)
        assert type(ea.value) is type(eb.value) and str(ea.value) == str(eb.value)
        assert type(ea.value.__cause__) is type(eb.value.__cause__)


def _conflicting():
    """A joint window excluding the start, approached from rest under a tiny acceleration bound."""
    f = load_formulation("wdcmm_qp_accel")
    th0 = np.array(CIRCLE.theta0)
    lim = {**f.tables["limits"], "acceleration": 0.05,
           "joint_position": {"gain": 5.0, "lower": (th0 + 0.5).tolist(), "upper": (th0 + 1.0).tolist()}}
    return f.with_params(tables={**f.tables, "limits": lim})


@pytest.mark.parametrize("eta", [0.0, 1e-6, 1e-2, 1.0])
def test_compiled_step_is_the_law(robot, kin, eta):
    """One compiled QP step against the uncompiled law at random states (joint-position and
    velocity bounds, a previous velocity for the acceleration bound), over the eta range; singular
    states included (the arm stretched: theta_2 = theta_3 = 0), and empty boxes; below eta_floor
    the metric is floored (cond(M) up to 1e8), so the bound scales with the QP's conditioning."""
    base = load_formulation("wdcmm_qp_accel")
    th0 = np.array(CIRCLE.theta0)
    lim = {**base.tables["limits"], "joint_position": {"gain": 5.0, "lower": (th0 - 1.0).tolist(),
                                                       "upper": (th0 + 1.0).tolist()}}
    form = base.with_params(eta=eta, tables={**base.tables, "limits": lim})
    step = CompiledQPStep(robot, form, dt=0.01)
    law = make_qp_law(form, robot.n_q, robot=robot)
    law.bind(dt=0.01)
    free = make_qp_law(form.with_params(tables={**form.tables, "limits": {}}), robot.n_q, robot=robot)  # eq. (4)
    rng = np.random.default_rng(11)
    worst, kinds = 0.0, set()
    for k in range(500):
        p = np.r_[rng.normal(size=2), rng.uniform(-math.pi, math.pi), th0 + rng.uniform(-1.05, 1.05, robot.n_arm)]
        if k % 10 == 0:
            p[4:6] = 0.0
        prev = None if k % 7 == 0 else np.r_[rng.uniform(-4.0, 4.0, 2), rng.uniform(-0.3, 0.3, robot.n_arm)]
        ks = kin.evaluate(p)
        r_d = ks.position + rng.normal(scale=0.3 if k % 2 else 1e-4, size=3)
        v_d = rng.normal(scale=0.2 if k % 2 else 1e-3, size=3)
        rp = v_d + form.lambda_p * (r_d - ks.position)
        if k % 2 == 0 and prev is not None:  # near eq. (4): the acceleration box may contain it
            prev = free(ks, rp) + rng.uniform(-0.005, 0.005, robot.n_q)
        try:
            y = law(ks, rp, q=np.r_[0.0, 0.0, p[3:]], qdot_prev=prev)
        except SolverError:  # an empty box under the policy "raise": the compiled step raises it too
            with pytest.raises(SolverError):
                step.step(p, r_d, v_d, prev)
            kinds.add("infeasible")
            continue
        x = step.step(p, r_d, v_d, prev)
        kinds.add("fallback" if step.last["fallback"] else "inside" if step.last["inside"] else "active")
        # the QP's own conditioning bounds how far two correct solutions may lie apart: cond(M) up to
        # 1 / eta_floor^2 = 1e8 where the metric is floored (measured: at most 7 eps cond(M))
        kappa = float(np.linalg.cond(metric(ks.J, eta=eta, Lambda=form.Lambda_diag(robot.n_q))))
        rel = float(np.max(np.abs(x - y))) / max(1.0, float(np.max(np.abs(y))))
        worst = max(worst, rel / (1e-9 + 10 * EPS * kappa))
    assert worst <= 1.0, worst
    assert {"inside", "active"} <= kinds


def test_compiled_step_refuses(robot):
    with pytest.raises(ConfigError):
        CompiledQPStep(robot, "wdcmm", dt=0.01)
    with pytest.raises(ConfigError):
        CompiledQPStep(robot, "wdcmm_qp_priority_limits", dt=0.01)
    for dt in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ConfigError) as ei:
            CompiledQPStep(robot, "wdcmm_qp_limits", dt=dt)
        assert ei.value.name == "dt"


def test_failing_compiler_leaves_the_python_loop(robot, kin, tmp_path, monkeypatch):
    """No compiled library: the run is the Python loop's on the graph (same arrays), the compiler's
    message shown once; the one-call step refuses with a typed error."""
    from wdcmm_qp.errors import ModelError
    from wdcmm_qp.kernels import cache as kc

    cc = tmp_path / "bad-cc"
    cc.write_text("#!/bin/sh\necho 'bad-cc: simulated failure' >&2\nexit 1\n")
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.setenv("WDCMM_QP_KERNEL_CACHE", str(tmp_path / "cache"))  # a new cache: nothing loaded yet
    monkeypatch.setattr(kc, "_NOTICES", set())
    task = CircleTask(duration=0.5)
    with pytest.warns(kc.KernelNotice, match="simulated failure"):
        a = simulate(robot, "scheme1_qp_limits", task, kinematics=kin, compiled=True)
    assert "no compiled library" in a.params["kernel"]["fallback"]
    b = simulate(robot, "scheme1_qp_limits", task, kinematics=kin, compiled=False)
    for key in ARRAYS:
        assert float(np.max(np.abs(getattr(a, key) - getattr(b, key)))) <= 1e-10, key
    with pytest.raises(ModelError):
        CompiledQPStep(robot, "wdcmm_qp_limits", dt=0.01)


@pytest.mark.parametrize("bad", ["p_size", "r_d_size", "prev_size", "prev_text", "p_nan", "prev_nan", "r_d_inf",
                                 "rdot_d_nan"])
def test_compiled_step_bad_input_is_a_typed_error(robot, bad):
    """Wrong sizes, text, NaN or inf in any input: a ConfigError naming it, never a velocity (C's
    fmin / fmax would turn a NaN bound into a finite one)."""
    step = CompiledQPStep(robot, "wdcmm_qp_accel", dt=0.01)
    args = {"p": np.r_[0.0, 0.0, 0.3, 0.1, 0.5, -0.4, 0.2, 0.3, 0.1], "r_d": np.zeros(3), "rdot_d": np.zeros(3),
            "qdot_prev": np.zeros(robot.n_q)}
    what, kind = bad.rsplit("_", 1)
    key = {"prev": "qdot_prev"}.get(what, what)
    args[key] = {"size": np.zeros(2), "text": "x", "nan": np.full_like(args[key], np.nan),
                 "inf": np.full_like(args[key], np.inf)}[kind]
    with pytest.raises(ConfigError) as ei:
        step.step(args["p"], args["r_d"], args["rdot_d"], args["qdot_prev"])
    assert ei.value.name in (key, "r_prime")  # a bad reference reaches the law as its command r'


@pytest.mark.parametrize(("name", "task"), [("wdcmm_clipped", CIRCLE), ("wdcmm_clipped", VTrajectory()),
                                            ("wdcmm_clipped_accel", VTrajectory()), ("scheme1_clipped", CIRCLE),
                                            ("scheme1_clipped_accel", CIRCLE)])
def test_clipped_baseline_runs_in_the_loop(robot, kin, name, task):
    """The clipped baseline (eq. (4) clipped into the box) as one compiled loop: the same arrays,
    facts and events as the Python loop."""
    a = simulate(robot, name, task, kinematics=kin, compiled=True)
    b = simulate(robot, name, task, kinematics=kin, compiled=False)
    assert a.params["kernel"]["loop"] == "clipped_rk4" and a.params["kernel"]["python_steps"] == 0
    assert set(a.extra) == set(b.extra) and a.events == b.events
    for key in ARRAYS:
        assert float(np.max(np.abs(getattr(a, key) - getattr(b, key)))) <= 1e-10, key
    assert np.array_equal(a.extra["box_relaxed"], b.extra["box_relaxed"])
    assert float(np.max(np.abs(a.extra["bound_violation"] - b.extra["bound_violation"]))) <= 1e-12


def test_clipped_baseline_at_its_own_states_and_relaxed_boxes(robot, kin):
    """Scheme 1 clipped on the V comes near the arm's singularity (w_arm ~ 7e-8), where the
    closed loop amplifies rounding (whole runs part after t = 5.1 s): the uncompiled law at the
    loop's own states gives the loop's velocity. Conflicting limits: the empty boxes are handed to
    the law, which relaxes them as in the uncompiled run."""
    from wdcmm_qp.laws import make_law

    task = VTrajectory()
    a = simulate(robot, "scheme1_clipped", task, kinematics=kin, compiled=True)
    form = load_formulation("scheme1_clipped")
    law = make_law(form, robot.n_q, robot=robot)
    law.bind(dt=a.params["dt_s"])
    ref = task.reference(a.r[0])
    worst = 0.0
    for k in range(len(a.t)):
        ks = kin.evaluate(np.r_[a.pose[k], a.q[k, 2:]])
        r_d, v_d = ref(float(a.t[k]))
        x = law(ks, v_d + form.lambda_p * (r_d - ks.position), q=a.q[k], qdot_prev=a.qdot[k - 1] if k else None)
        worst = max(worst, float(np.max(np.abs(x - a.qdot[k]))))
    assert worst <= 1e-9, worst  # measured 2.8e-12
    f = _conflicting().with_params(law="clipped", tables={"limits": _conflicting().tables["limits"]})
    c = simulate(robot, f, CircleTask(duration=2.0), kinematics=kin, compiled=True)
    d = simulate(robot, f, CircleTask(duration=2.0), kinematics=kin, compiled=False)
    assert c.params["kernel"]["python_steps"] > 0 and c.events == d.events and c.events["relaxed_steps"] > 0
    for key in ARRAYS:
        assert float(np.max(np.abs(getattr(c, key) - getattr(d, key)))) <= 1e-10, key
