"""The Controller's compiled step against its numpy path (the simulator's law) at many states."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.errors import ConfigError, SolverError
from wdcmm_qp.kernels import KernelNotice
from wdcmm_qp.qp.eq4 import metric

EPS = float(np.finfo(float).eps)
CIRCLE = w.CircleTask(duration=8.0)


def _pair(robot: w.Robot, **kw: object) -> tuple[w.Controller, w.Controller]:
    fast = w.Controller(robot, **kw)  # type: ignore[arg-type]
    slow = w.Controller(robot, compiled=False, **kw)  # type: ignore[arg-type]
    assert fast.path == "kernel" and slow.path == "numpy"
    return fast, slow


@pytest.mark.parametrize("eta", [0.0, 1e-6, 1e-2, 1.0])
def test_compiled_steps_are_the_numpy_steps(robot, kin, eta):
    """Random states with velocity, joint-position and acceleration bounds (active and not),
    singular states (the arm stretched), empty boxes; bound 1e-9 relative or 10 eps cond(M) where
    that is larger (cond(M) reaches 1e8 where the metric is floored)."""
    th0 = np.array(CIRCLE.theta0)
    prm = w.Parameters(nu=6.0, eta=eta)
    limits = [w.VelocityLimit(wheel=4.0, joint=0.3), w.AccelerationLimit(1.0),
              w.JointPositionLimit(gain=5.0, lower=(th0 - 1.0).tolist(), upper=(th0 + 1.0).tolist())]
    fast, slow = _pair(robot, parameters=prm, solver="daqp", limits=limits, dt=0.01)
    free = w.Controller(robot, prm, solver="daqp", compiled=False)  # eq. (4) without limits
    rng = np.random.default_rng(7)
    worst, kinds = 0.0, set()
    for k in range(400):
        p = np.r_[rng.normal(size=2), rng.uniform(-math.pi, math.pi), th0 + rng.uniform(-1.05, 1.05, robot.n_arm)]
        if k % 10 == 0:
            p[4:6] = 0.0
        q = np.r_[rng.normal(size=2), p[3:]]
        prev = None if k % 7 == 0 else np.r_[rng.uniform(-4.0, 4.0, 2), rng.uniform(-0.3, 0.3, robot.n_arm)]
        ks = kin.evaluate(p)
        r_d = ks.position + rng.normal(scale=0.3 if k % 2 else 1e-4, size=3)
        v_d = rng.normal(scale=0.2 if k % 2 else 1e-3, size=3)
        rp = v_d + prm.lambda_p * (r_d - ks.position)
        if k % 2 == 0 and prev is not None:  # near eq. (4): the acceleration box may contain it
            prev = free.step(p, q, rp).qdot + rng.uniform(-0.005, 0.005, robot.n_q)
        fast.qdot_prev = slow.qdot_prev = prev
        to = k % 3 == 0
        try:
            ys = slow.step_to(p, q, r_d, v_d) if to else slow.step(p, q, rp)
            y = ys.qdot
        except SolverError:  # an empty box under the policy "raise": the compiled path raises it too
            with pytest.raises(SolverError):
                fast.step_to(p, q, r_d, v_d) if to else fast.step(p, q, rp)
            kinds.add("infeasible")
            continue
        s = fast.step_to(p, q, r_d, v_d) if to else fast.step(p, q, rp)
        assert np.array_equal(fast.qdot_prev, s.qdot)
        # a kernel step is certified by construction; a step handed to numpy is judged as numpy judges it
        assert s.certified if s.info.get("compiled") == 1.0 else s.certified == ys.certified
        kinds.add("numpy" if s.info.get("compiled") != 1.0 else s.info["solver_status"])
        kappa = float(np.linalg.cond(metric(ks.J, eta=eta, Lambda=fast.formulation.Lambda_diag(robot.n_q))))
        rel = float(np.max(np.abs(s.qdot - y))) / max(1.0, float(np.max(np.abs(y))))
        worst = max(worst, rel / max(1e-9, 10 * EPS * kappa))
    assert worst <= 1.0, worst
    assert {"inside_box", "optimal"} <= kinds


def test_run_of_steps_equals_numpy_run(robot):
    """A closed loop of 300 steps on the circle (the 0.3 / 4 rad/s box, active), each path fed its
    own previous state: the two trajectories agree to 1e-9."""
    task = w.CircleTask(duration=3.0)
    fast, slow = _pair(robot, solver="daqp", limits=[w.VelocityLimit(wheel=4.0, joint=0.3)])
    p0 = task.initial_p(robot.n_arm)
    ref = task.reference(w.Kinematics(robot).evaluate(p0).position)
    out = []
    for ctrl in (fast, slow):
        p, qdots = p0.copy(), []
        for k in range(300):
            r_d, v_d = ref(0.01 * k)
            qd = ctrl.step_to(p, np.r_[0.0, 0.0, p[3:]], r_d, v_d).qdot
            qdots.append(qd)
            p = p + 0.01 * ctrl.kinematics.platform_rates(p[2], qd)
        out.append(np.array(qdots))
    assert np.max(np.abs(out[0][:, :2])) >= 4.0 - 1e-12  # the wheel bound binds
    np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-9)


@pytest.mark.parametrize("law", ["wdcmm", "scheme1", "mvn", "gradient_projection"])
def test_closed_form_controllers(robot, law):
    fast, slow = _pair(robot, law=law)
    rng = np.random.default_rng(3)
    for _ in range(100):
        p = np.r_[rng.normal(size=2), rng.uniform(-math.pi, math.pi, 1 + robot.n_arm)]
        q = np.r_[0.0, 0.0, p[3:]]
        rp = rng.normal(size=3)
        a, b = fast.step(p, q, rp), slow.step(p, q, rp)
        assert a.certified and b.certified
        np.testing.assert_allclose(a.qdot, b.qdot, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(b.qdot).max()))
        c = fast.step_to(p, q, rp, np.zeros(3))
        assert np.allclose(c.qdot, slow.step_to(p, q, rp, np.zeros(3)).qdot, rtol=1e-9, atol=1e-9)
        assert a.info["w"] == pytest.approx(b.info["w"], rel=1e-12, abs=1e-18)


def test_compiled_bad_input_is_the_numpy_error(robot):
    for compiled in (True, False):
        ctrl = w.Controller(robot, solver="daqp", limits=[w.VelocityLimit(wheel=4.0)], compiled=compiled)
        with pytest.raises(ConfigError, match="r_prime"):
            ctrl.step(np.zeros(9), np.zeros(8), np.array([np.nan, 0.0, 0.0]))
        with pytest.raises(ConfigError, match="shapes"):
            ctrl.step(np.zeros(8), np.zeros(8), np.zeros(3))
        with pytest.raises(ConfigError, match="shapes"):
            ctrl.step(np.zeros(9), np.r_[np.zeros(7), np.inf], np.zeros(3))
        with pytest.raises(ConfigError, match="numbers"):
            ctrl.step(["a"] * 9, np.zeros(8), np.zeros(3))
        with pytest.raises(ConfigError, match="rdot_d"):
            ctrl.step_to(np.zeros(9), np.zeros(8), np.zeros(3), [0.0, math.inf, 0.0])
        for bad in ("abc", [0.0, "x", 1.0], object()):  # not numbers: the input named, not numpy's ValueError
            with pytest.raises(ConfigError, match="r_prime"):
                ctrl.step(np.zeros(9), np.zeros(8), bad)
            with pytest.raises(ConfigError, match="r_d"):
                ctrl.step_to(np.zeros(9), np.zeros(8), bad, np.zeros(3))


def test_other_paths_say_why(robot, monkeypatch):
    import wdcmm_qp.kernels.cache as kc

    monkeypatch.setattr(kc, "_NOTICES", set())  # each notice is given once a process: not before this test
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        data = w.Controller(robot, solver="quadprog", limits=[w.VelocityLimit(wheel=4.0, joint=0.3)])
        damped = w.Controller(robot, solver="daqp", damper=w.ManipulabilityDamper(),
                              limits=[w.VelocityLimit(wheel=4.0)])
    assert data.path == "data" and damped.path == "kernel"  # the weighted QP with the damper: its own kernel
    assert sum(issubclass(g.category, KernelNotice) for g in got) == 1
    p = np.r_[0.0, 0.0, 0.4, np.full(6, 0.3)]
    ref = w.Controller(robot, solver="daqp", limits=[w.VelocityLimit(wheel=4.0, joint=0.3)], compiled=False)
    a, b = data.step(p, np.r_[0.0, 0.0, p[3:]], [1.0, 0.5, 0.2]), ref.step(p, np.r_[0.0, 0.0, p[3:]], [1.0, 0.5, 0.2])
    assert a.certified and np.allclose(a.qdot, b.qdot, rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("kwargs, fragment", [
    ({"law": "wdcmm", "solver": "daqp"}, "solver"),
    ({"law": "mvn", "limits": [w.VelocityLimit(joint=0.3)]}, "limits"),
    ({"law": "scheme1", "parameters": w.Parameters(eta=0.1)}, "eta"),
    ({"law": "pid"}, "unknown controller law"),
    ({}, "explicit solver"),
    ({"solver": "daqp", "compiled": "yes"}, "compiled"),
])
def test_bad_controller_kind(robot, kwargs, fragment):
    with pytest.raises(ConfigError, match=fragment):
        w.Controller(robot, **kwargs)


def test_compiled_qp_step_is_deprecated(robot):
    from wdcmm_qp.kernels import CompiledQPStep

    with pytest.warns(DeprecationWarning, match="Controller"):
        CompiledQPStep(robot, "wdcmm_qp_limits", dt=0.01)


def test_a_kernel_call_that_stops_early_is_not_vouched_for(robot, kin):
    """DAQP limited to one iteration fails inside the kernel at a step with many active bounds: the
    kernel call returns nonzero before it writes its flag, and the step goes to the numpy law (which
    fails too, so the policy's fallback), never a stale or half-written row taken as certified."""
    ctrl = w.Controller(robot, solver="daqp", limits=[w.VelocityLimit(wheel=0.5, joint=0.02)],
                        settings={"iter_limit": 1}, fallback="zero")
    assert ctrl.path == "kernel"
    rng = np.random.default_rng(3)
    stopped = 0
    for _ in range(20):
        p = np.r_[rng.normal(size=2), rng.uniform(-math.pi, math.pi), np.array(CIRCLE.theta0) + rng.normal(size=6)]
        r_d = kin.evaluate(p).position + rng.normal(scale=0.3, size=3)
        s = ctrl.step_to(p, np.r_[0.0, 0.0, p[3:]], r_d, np.zeros(3))
        ctrl.reset()
        if ctrl._engine.last_return() != 0:  # the kernel's DAQP stopped
            stopped += 1
            assert s.info.get("compiled", 0.0) != 1.0 and not s.certified
    assert stopped > 0


@pytest.mark.parametrize("kind", ["weighted", "tracking_first", "time_scaled", "closed_form"])
def test_compiled_steps_refuse_inputs_that_would_broadcast(kind: str) -> None:
    """A scalar, a 1-vector or a vector one entry short or long is a ConfigError naming the input on
    every compiled path (the kernel's buffers would broadcast a scalar into every entry)."""
    robot = w.load_robot("wmsdm")
    vel = w.VelocityLimit(wheel=4.0, joint=0.3)
    opts = {"weighted": dict(solver="daqp", limits=[vel]), "closed_form": dict(law="wdcmm"),
            "tracking_first": dict(solver="daqp", objective="tracking_first", limits=[vel],
                                   damper=w.ManipulabilityDamper(floor=0.5, gain=1.0)),
            "time_scaled": dict(solver="daqp", objective="time_scaled", limits=[vel])}[kind]
    ctrl = w.Controller(robot, w.Parameters(nu=6.0, eta=0.01), **opts)
    assert ctrl.path == "kernel"
    p = w.CircleTrajectory().initial_p(robot.n_arm)
    q, r = np.r_[0.0, 0.0, p[3:]], np.array([0.1, 0.0, 0.0])
    bad = [(0.5, q, r), (p[:1], q, r), (p, 0.1, r), (p, q[:-1], r), (p, np.r_[q, 0.0], r), (p, q, 0.1),
           (p, q, r[:1]), (p[:-1], q, r)]
    for args in bad:
        ctrl.reset()
        with pytest.raises(ConfigError):
            if kind == "time_scaled":
                ctrl.step_scaled(*args, np.zeros(3))
            else:
                ctrl.step(*args)
    if kind != "time_scaled":
        with pytest.raises(ConfigError):
            ctrl.step_to(p, q, 0.5, np.zeros(3))
    ctrl.reset()  # lists of the right length are fine, and take the kernel
    step = ctrl.step_scaled(list(p), list(q), [0.1, 0.0, 0.0], [0.0, 0.0, 0.0])[0] if kind == "time_scaled" \
        else ctrl.step(list(p), list(q), [0.1, 0.0, 0.0])
    assert step.info["compiled"] == 1.0
