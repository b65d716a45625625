"""The per-step API: a Controller with composable limit objects gives the simulator's steps."""

from __future__ import annotations

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.errors import ConfigError


def test_controller_loop_equals_simulator_steps(kin: w.Kinematics) -> None:
    """Replaying a simulated run's states through a Controller gives the recorded velocities (the
    Python loop's, through the numpy Controller; the compiled step's agreement with it is
    tests/test_controller_objectives.py's, the compiled loop's tests/test_kernel_priority.py's)."""
    res = w.simulate("wmsdm", "wdcmm_qp_priority_limits", w.CircleTask(duration=3.0), kinematics=kin, compiled=False)
    ctrl = w.Controller(w.load_robot(), w.Parameters(nu=6.0, eta=0.01), solver="daqp", objective="tracking_first",
                        limits=[w.VelocityLimit(wheel=4.0, joint=0.3)], damper=w.ManipulabilityDamper(0.5, 1.0),
                        tracking_tolerance=0.1, compiled=False)  # as the formulation's [qp] tracking_tolerance
    ref = w.CircleTask(duration=3.0).reference(res.r[0])
    for k in range(0, len(res.t), 7):
        p = np.r_[res.pose[k], res.q[k, 2:]]
        r_d, v_d = ref(res.t[k])
        ctrl.law.damper.w_arm0 = res.w_arm[0]
        step = ctrl.step(p, res.q[k], v_d + 20.0 * (r_d - res.r[k]))
        assert step.certified
        assert np.allclose(step.qdot, res.qdot[k], rtol=0, atol=1e-12)


def test_limit_objects_give_their_boxes() -> None:
    q = np.r_[0.0, 0.0, np.full(6, 0.2)]
    lb, ub = w.VelocityLimit(wheel=4.0, joint=0.3).box(q)
    assert np.array_equal(ub, np.r_[4.0, 4.0, np.full(6, 0.3)]) and np.array_equal(lb, -ub)
    lb, ub = w.AccelerationLimit(2.0).box(q, dt=0.01, qdot_prev=np.full(8, 0.1))
    assert np.allclose(lb, 0.08) and np.allclose(ub, 0.12)
    lb, ub = w.JointPositionLimit(gain=5.0, lower=[0.0] * 6, upper=[0.3] * 6).box(q)
    assert np.allclose(lb[2:], -1.0) and np.allclose(ub[2:], 0.5) and np.all(np.isinf(ub[:2]))


@pytest.mark.parametrize("kwargs, fragment", [
    ({"limits": [w.VelocityLimit(joint=0.3), w.VelocityLimit(joint=0.2)]}, "twice"),
    ({"limits": ["wheel_velocity"]}, "limit objects"),
    ({"limits": [w.AccelerationLimit(1.0)]}, "dt"),
    ({"limits": [w.VelocityLimit(joint=-1.0)]}, "> 0"),
    ({"objective": "fastest"}, "objective"),
    ({"dt": float("nan")}, "dt"),
])
def test_bad_controller_input(kwargs: dict, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        w.Controller(w.load_robot(), solver="daqp", **kwargs)


def test_bad_parameters_and_state() -> None:
    with pytest.raises(ConfigError, match="eta"):
        w.Parameters(eta=-1.0)
    ctrl = w.Controller(w.load_robot(), solver="daqp")
    with pytest.raises(ConfigError, match="r_prime"):
        ctrl.step(np.zeros(9), np.zeros(8), np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ConfigError, match="shapes"):
        ctrl.step(np.zeros(8), np.zeros(8), np.zeros(3))
