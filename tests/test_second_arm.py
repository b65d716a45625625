"""A second, different robot (wdcmm_qp/robots/iiwa7_like.toml: seven joints, a yawed joint origin,
a fixed tool offset with roll, other platform numbers r = 0.08, b = 0.25, d = 0.15): the same
Pinocchio and finite-difference checks as test_kinematics.py, and a short tracking run.
Nothing in the library may be specific to the six-joint WMSDM arm.

Error metric: norm-based relative error ``||ours - ref||_F / ||ref||_F``, max over 60 seeded
random non-singular configurations; requirement <= 1e-7.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wdcmm_qp import CircleTask, simulate

N_CONFIGS = 60
TOL = 1e-7


@pytest.fixture(scope="module")
def states(iiwa_kin, tools):
    return tools.sample_states(iiwa_kin, N_CONFIGS, seed=7770001)


def test_robot_description(iiwa, iiwa_kin):
    assert iiwa.n_arm == 7 and iiwa.n_q == 9
    assert [j.name for j in iiwa.arm_joints] == [f"a{i}" for i in range(1, 8)]
    assert iiwa.chain[-1].kind == "fixed"  # the flange is part of the chain
    pl = iiwa.platform
    assert (pl.wheel_radius, pl.half_axle, pl.offset) == (0.08, 0.25, 0.15)
    assert iiwa_kin.n == 7


@pytest.fixture(scope="module")
def pin_errors(iiwa_kin, iiwa_pin_ref, states, tools):
    return tools.measure_against_pinocchio(iiwa_kin, iiwa_pin_ref, states)


@pytest.mark.parametrize("quantity", ["position", "J", "J_arm", "w", "w_arm", "evaluate_position", "evaluate_J"])
def test_matches_pinocchio(pin_errors, quantity, record_property):
    record_property(f"iiwa_max_rel_err_{quantity}_vs_pinocchio", pin_errors[quantity])
    assert pin_errors[quantity] <= TOL, f"{quantity}: max relative error {pin_errors[quantity]:.3g} vs Pinocchio"


@pytest.fixture(scope="module")
def fd_errors(iiwa_kin, iiwa_pin_ref, states, tools):
    return tools.measure_against_fd(iiwa_kin, states, ref=iiwa_pin_ref)


@pytest.mark.parametrize("quantity", ["J", "xi", "J_pin", "xi_pin"])
def test_matches_finite_differences(fd_errors, quantity, record_property):
    record_property(f"iiwa_max_rel_err_{quantity}_vs_fd", fd_errors[quantity])
    assert fd_errors[quantity] <= TOL, f"{quantity}: max relative error {fd_errors[quantity]:.3g} vs FD"


def test_shapes_follow_the_arm(iiwa_kin, states):
    p = states[0]
    ks = iiwa_kin.evaluate(p)
    assert ks.J.shape == (3, 9)
    assert ks.xi.shape == (9,)
    assert iiwa_kin.arm_jacobian(p).shape == (3, 7)
    assert iiwa_kin.frame_points(p).shape == (len(iiwa_kin.robot.chain) + 1, 3)
    # no column is structurally zero on this arm (unlike theta_6 of the WMSDM)
    assert np.all(np.linalg.norm(ks.J, axis=0) > 1e-4)


def test_zero_configuration(iiwa_kin, iiwa_pin_ref):
    """All zero, C at the origin, phi = 0: the arm points straight up (hand-computed from the URDF)."""
    p = np.zeros(10)
    # the tool offset (0, 0.02, 0.126) is expressed in l7's frame, yawed by pi/4 at joint a4
    z = 0.45 + 0.19 + 0.21 + 0.19 + 0.21 + 0.19 + 0.081 + 0.126
    expected_f = np.array([0.05 + 0.02 * -math.sin(math.pi / 4), 0.02 * math.cos(math.pi / 4), z])
    np.testing.assert_allclose(iiwa_kin.position(p), expected_f, rtol=0, atol=1e-12)
    np.testing.assert_allclose(iiwa_pin_ref.position(p), expected_f, rtol=0, atol=1e-12)


def test_short_circle_tracks(iiwa, iiwa_kin):
    """A 5 s circle of radius 0.3 m from a bent, non-singular 7-joint pose tracks with small error."""
    theta0 = (0.3, 0.6, 0.2, -1.2, 0.1, 0.8, 0.0)
    task = CircleTask(theta0=theta0, phi0=0.0, duration=5.0, radius=0.3)
    res = simulate(iiwa, "wdcmm", task, kinematics=iiwa_kin)
    N = 501
    assert res.q.shape == (N, 9) and res.qdot.shape == (N, 9) and res.pose.shape == (N, 3)
    np.testing.assert_allclose(res.q[0], np.r_[0.0, 0.0, theta0], atol=0)
    err = res.position_error
    assert err.max() < 5e-6, err.max()  # measured ~5.8e-7
    # the path was actually followed: the end-effector went round a circle of radius 0.3 m
    centre = res.r[0] - np.array([0.3, 0.0, 0.0])
    np.testing.assert_allclose(np.linalg.norm(res.r - centre, axis=1), 0.3, atol=1e-5)
    assert np.ptp(res.r[:, 0]) == pytest.approx(0.6, abs=1e-5)
    # both the platform and the arm took part
    assert np.abs(res.qdot[:, :2]).max() > 1e-3 and np.abs(res.qdot[:, 2:]).max() > 1e-3
    assert res.w_arm.min() > 0.01
    assert res.params["robot"]["n_arm"] == 7
