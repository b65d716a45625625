"""The compiled acceleration-level loop (``simulate_acceleration(..., compiled=True)``).

References: the Python loop with the Python laws (numpy SVDs, the DAQP backend, the generic
certificate) over whole short runs, and the Python law at the compiled run's own recorded states
(where the closed loop with active limits amplifies rounding, as at the velocity level).
"""

from __future__ import annotations

import numpy as np
import pytest
from fault_tasks import BrokenCircle, parallel_wheels_task

from wdcmm_qp import CircleTask, load_formulation
from wdcmm_qp.acc_simulation import simulate_acceleration
from wdcmm_qp.acceleration import (
    AccelerationKinematics,
    commanded_acceleration,
    make_acceleration_law,
    wdcmm_acceleration,
)
from wdcmm_qp.errors import SimulationError
from wdcmm_qp.kernels.acc_run import STOPS
from wdcmm_qp.trajectories.paper import VTrajectory

ARRAYS = ("q", "pose", "qdot", "r", "r_d", "w", "w_arm")
FORMS = ("acc_wdcmm", "acc_scheme1", "acc_wdcmm_qp", "acc_wdcmm_qp_limits")


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b))) / max(1.0, float(np.max(np.abs(b))))


def _pair(robot, kin, form, task, **kw):
    a = simulate_acceleration(robot, form, task, kinematics=kin, compiled=True, **kw)
    b = simulate_acceleration(robot, form, task, kinematics=kin, compiled=False, **kw)
    return a, b


@pytest.mark.parametrize("form", FORMS)
def test_compiled_run_is_the_python_run(robot, kin, form):
    """Every acceleration-level formulation on 1.5 s of the circle: the same arrays as the Python loop
    to 1e-9 relative (measured <= 3e-15), the same per-step facts, events and parameters besides
    the kernel's. The limited QP once a joint runs at its velocity limit: there q'' is a QP whose
    unconstrained point y lies thousands of rad/s^2 outside a box of width ~1e-9, solved (in C
    and in Python) to DAQP's tolerance 1e-9 relative to |y|, so its q'' agree to 1e-6 rad/s^2
    (measured 1.1e-7) and the states to 1e-8 (measured 7e-10); the law at its own states below."""
    a, b = _pair(robot, kin, form, CircleTask(duration=1.5))
    k = a.params["kernel"]
    assert k["loop"] == "acc_rk4" and k["compiled"] and k["python_steps"] == 0
    assert "kernel" not in b.params or "loop" not in b.params["kernel"]
    assert np.array_equal(a.t, b.t) and set(a.extra) == set(b.extra) and a.events == b.events
    limited = form.endswith("limits")
    for key in ARRAYS:
        assert _rel(getattr(a, key), getattr(b, key)) <= (1e-8 if limited else 1e-9), key
    assert _rel(a.extra["qddot"], b.extra["qddot"]) <= (1e-6 if limited else 1e-9)
    assert {x: v for x, v in a.params.items() if x != "kernel"} == {x: v for x, v in b.params.items()
                                                                    if x != "kernel"}
    if form.startswith("acc_wdcmm_qp"):
        assert np.all(a.extra["solver_status"] == "optimal") and np.all(a.extra["cert_ok"] == 1.0)
        assert np.nanmax(a.extra["bound_violation"]) <= 1e-9


@pytest.mark.parametrize("task", [CircleTask(duration=3.0), VTrajectory(duration=6.0)], ids=["circle", "v"])
def test_limited_qp_is_the_python_law_at_its_own_states(robot, kin, task):
    """acc_wdcmm_qp_limits (sampled control): at every recorded state, the Python law gives the
    recorded q'' to 1e-9 relative to the QP's scale max(1, |y|, |q''|) (y: the closed form,
    eq. (A5); both solve to DAQP's tolerance 1e-9 at that scale; measured 2.5e-12); the recorded
    velocities keep the limits, q'' its box."""
    res = simulate_acceleration(robot, "acc_wdcmm_qp_limits", task, kinematics=kin, compiled=True)
    assert res.params["kernel"]["loop"] == "acc_rk4" and res.complete
    form = load_formulation("acc_wdcmm_qp_limits")
    law = make_acceleration_law(form, robot.n_q, robot=robot)
    akin = AccelerationKinematics(kin)
    ref = task.reference(res.r[0])
    worst, active = 0.0, 0
    for k, t in enumerate(res.t):
        p, qdot = np.r_[res.pose[k], res.q[k, 2:]], res.qdot[k]
        ks, drift = akin.evaluate(p, qdot)
        r_d, v_d = ref(float(t))
        a_d = commanded_acceleration(ref.acceleration(float(t)), v_d, r_d, ks.position, ks.J @ qdot,
                                     kp=law.gains.kp, kv=law.gains.kv)
        x = law.accelerate(ks, a_d - drift, qdot=qdot, dt=res.params["dt_s"])
        y = wdcmm_acceleration(ks.J, ks.xi, qdot, a_d - drift, nu=law.nu, eta=law.eta, Lambda=law.Lambda,
                               kn=law.gains.kn)
        scale = max(1.0, float(np.max(np.abs(y))), float(np.max(np.abs(x))))
        worst = max(worst, float(np.max(np.abs(res.extra["qddot"][k] - x))) / scale)
        active += int(res.extra["cert_eq4_distance"][k] != res.extra["cert_eq4_distance"][k])  # NaN: a bound touched
    assert worst <= 1e-9, worst
    assert active > 0  # the limits were active somewhere
    assert np.max(np.abs(res.qdot[:, 2:])) <= 0.3 + 1e-9 and np.max(np.abs(res.qdot[:, :2])) <= 4.0 + 1e-9
    assert np.max(np.abs(res.extra["qddot"])) <= 1.0 + 1e-9


def test_handed_back_steps_are_the_python_laws(robot, kin):
    """A stationarity tolerance no solver meets (1e-300) under the policy "clip": every step with a
    bound touched fails the kernel's certificate and is handed back, the Python law's certificate
    fails too and its policy clips; the loop resumes in between. The same events and arrays as
    the Python run, and the fallbacks reported in the run's params."""
    f = load_formulation("acc_wdcmm_qp_limits")
    f = f.with_params(tables={**f.tables, "certificate": {"stationarity": 1e-300}, "fallback": {"policy": "clip"}})
    a, b = _pair(robot, kin, f, CircleTask(duration=2.0))
    k = a.params["kernel"]
    assert 0 < k["python_steps"] < len(a.t) and k["python_reasons"] == [STOPS[3]]
    assert a.events == b.events and a.events["fallbacks"] > 0
    assert int(np.sum(a.extra["fallback_used"])) == a.events["fallbacks"] == k["python_steps"]
    for key in ARRAYS:
        assert _rel(getattr(a, key), getattr(b, key)) <= 1e-8, key
    assert np.array_equal(a.extra["fallback_used"], b.extra["fallback_used"])


def test_where_the_loop_does_not_apply_the_python_loop_says_why(robot, kin):
    """An adaptive integrator, a law object, the textbook QP form: the Python loop, the reason in params."""
    task = CircleTask(duration=0.2)
    r = simulate_acceleration(robot, "acc_wdcmm", task, kinematics=kin, integrator="RK45", compiled=True)
    assert "rk4" in r.params["kernel"]["fallback"]
    law = make_acceleration_law(load_formulation("acc_wdcmm"), robot.n_q)
    r = simulate_acceleration(robot, "acc_wdcmm", task, kinematics=kin, law=law, compiled=True)
    assert "law object" in r.params["kernel"]["fallback"]
    r = simulate_acceleration(robot, "acc_wdcmm_qp", task, kinematics=kin, qp_form="textbook", compiled=True)
    assert "textbook" in r.params["kernel"]["fallback"]
    r = simulate_acceleration(robot, "acc_wdcmm", task, kinematics=kin, compiled=False)
    assert "kernel" not in r.params


def test_compiled_is_the_default_and_env_opts_out(robot, kin, monkeypatch):
    task = CircleTask(duration=0.2)
    assert simulate_acceleration(robot, "acc_wdcmm", task, kinematics=kin).params["kernel"]["loop"] == "acc_rk4"
    monkeypatch.setenv("WDCMM_QP_COMPILED", "0")
    assert "kernel" not in simulate_acceleration(robot, "acc_wdcmm", task, kinematics=kin).params


@pytest.mark.slow
def test_start_velocity_and_breakpoints(robot, kin):
    """A non-zero start velocity, and the V's corners (acceleration breakpoints inside steps: the
    continuous mode's sub-steps after them), compiled as in Python."""
    q0 = np.r_[0.5, -0.3, np.full(robot.n_arm, 0.05)]
    task = VTrajectory(timing="corners", duration=20.005)
    a, b = _pair(robot, kin, "acc_wdcmm", task, qdot0=q0)
    assert a.params["kernel"]["python_steps"] == 0
    for key in ARRAYS:
        assert _rel(getattr(a, key), getattr(b, key)) <= 1e-9, key
    assert _rel(a.extra["qddot"], b.extra["qddot"]) <= 1e-9


def test_the_step_flags_a_degenerate_state(robot, kin):
    """Where the two wheel columns of J are parallel the partitioned eq. (4) is not defined: the
    closed-form step flags the state (the loop hands it to the Python law, as the QP's steps above),
    and elsewhere its q'' is the Python law's."""
    from wdcmm_qp.kernels.acc_kernel import closed_step_function, step_inputs, structure

    form = load_formulation("acc_wdcmm")
    free, _ = structure(form, robot.n_q)
    f = closed_step_function(robot, free, "acc_step_test")
    law = make_acceleration_law(form, robot.n_q)
    prm, lim = step_inputs(law, form, robot.n_q, 0.01)
    akin = AccelerationKinematics(kin)
    bad = parallel_wheels_task(kin)
    ref = np.r_[0.1, 0.2, 0.3, 0.01, -0.02, 0.0, 0.0, 0.0, 0.1]
    qdot = np.r_[0.3, -0.2, np.full(robot.n_arm, 0.05)]
    for theta, flagged in ((np.array(bad.theta0), 1.0), (np.array(CircleTask().theta0), 0.0)):
        p = np.r_[0.0, 0.0, bad.phi0, theta]
        out = np.asarray(f(np.r_[p, qdot], ref, prm, lim)).ravel()
        assert out[-1] == flagged
        if not flagged:
            ks, drift = akin.evaluate(p, qdot)
            a_d = commanded_acceleration(ref[6:], ref[3:6], ref[:3], ks.position, ks.J @ qdot, kp=law.gains.kp,
                                         kv=law.gains.kv)
            x = law.accelerate(ks, a_d - drift, qdot=qdot)
            assert _rel(out[5:5 + robot.n_q], x) <= 1e-12


@pytest.mark.parametrize("form", ["acc_wdcmm", "acc_wdcmm_qp"])
def test_sampled_control_without_limits(robot, kin, form):
    """Sampled control (q'' held over each step) of the laws without limits, compiled as in Python."""
    a, b = _pair(robot, kin, form, CircleTask(duration=1.0), control="sampled")
    assert a.params["kernel"]["control"] == "sampled" and a.params["kernel"]["python_steps"] == 0
    for key in ARRAYS:
        assert _rel(getattr(a, key), getattr(b, key)) <= 1e-9, key
    assert _rel(a.extra["qddot"], b.extra["qddot"]) <= 1e-9


@pytest.mark.parametrize("form", ["acc_wdcmm", "acc_wdcmm_qp_limits"])
def test_a_failing_run_ends_as_the_python_run(robot, kin, form):
    """A reference that turns NaN at t = 1 s: the compiled run hands the step back, the Python law
    fails there too, and the run ends with the Python loop's error and recorded steps."""
    task = BrokenCircle(duration=2.0)
    with pytest.raises(SimulationError) as ea:
        simulate_acceleration(robot, form, task, kinematics=kin, compiled=True)
    with pytest.raises(SimulationError) as eb:
        simulate_acceleration(robot, form, task, kinematics=kin, compiled=False)
    assert str(ea.value) == str(eb.value)
    ra, rb = ea.value.result, eb.value.result
    assert len(ra.t) == len(rb.t) > 1
    assert ra.params["kernel"]["fallback"] in ("a non-finite acceleration",
                                               "a step handed back to Python failed there too (SolverError)")


def test_continuous_steps_handed_back(robot, kin):
    """eta = 1e-6, below the metric's floor: every metric is one the numpy metric floors, which the
    kernel does not compile, so every continuous-control step (its four stages) is the Python
    law's; the run is the Python run's."""
    f = load_formulation("acc_wdcmm_qp").with_params(eta=1e-6)
    a, b = _pair(robot, kin, f, CircleTask(duration=0.5))
    k = a.params["kernel"]
    assert k["control"] == "continuous" and k["python_steps"] == len(a.t) and k["python_reasons"] == [STOPS[3]]
    assert a.events == b.events and set(a.extra) == set(b.extra)
    for key in ARRAYS:
        assert _rel(getattr(a, key), getattr(b, key)) <= 1e-12, key
    assert _rel(a.extra["qddot"], b.extra["qddot"]) <= 1e-12


def test_simulate_command_compiled_by_default(tmp_path, capsys, monkeypatch):
    """``wdcmm-qp simulate`` with an acceleration-level formulation runs the compiled loop; with
    ``--no-compiled`` the Python loop, the same q'' to 1e-6 rad/s^2 (the limited QP's bound of
    test_compiled_run_is_the_python_run)."""
    from wdcmm_qp.cli import main
    from wdcmm_qp.result import SimulationResult

    monkeypatch.setenv("WDCMM_QP_COMPILED", "1")  # restored afterwards (--no-compiled sets it to 0)
    runs = {}
    for flag in ([], ["--no-compiled"]):
        assert main(["simulate", "--formulation", "acc_wdcmm_qp_limits", "--task-param", "duration=1", "--out",
                     str(tmp_path), "--name", f"run{len(flag)}", "--no-progress", *flag]) == 0
        runs[len(flag)] = SimulationResult.load(tmp_path / f"run{len(flag)}.npz")
    capsys.readouterr()
    assert runs[0].params["kernel"]["loop"] == "acc_rk4" and "kernel" not in runs[1].params
    assert _rel(runs[0].extra["qddot"], runs[1].extra["qddot"]) <= 1e-6


def test_without_a_compiler_the_python_loop_runs(robot, kin, tmp_path, monkeypatch):
    """No C compiler: a one-line notice, and the Python loop makes the run (the reason in params)."""
    from wdcmm_qp.kernels import cache as kc

    monkeypatch.setattr(kc, "_NOTICES", set())
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("WDCMM_QP_KERNEL_CACHE", str(tmp_path / "cache"))
    task = CircleTask(duration=0.3)
    with pytest.warns(kc.KernelNotice, match="no C compiler"):
        res = simulate_acceleration(robot, "acc_wdcmm", task, kinematics=kin, compiled=True)
    assert res.params["kernel"]["fallback"] == "no compiled library (the loop needs generated C)"
    ref = simulate_acceleration(robot, "acc_wdcmm", task, kinematics=kin, compiled=False)
    assert np.array_equal(res.q, ref.q) and np.array_equal(res.extra["qddot"], ref.extra["qddot"])
