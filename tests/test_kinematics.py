"""Kinematics of the default robot (WMSDM): g, J, J_arm, w, w_arm, xi against Pinocchio, finite
differences and numpy, plus the three sanity checks of docs/model.md.

Error metric everywhere: norm-based relative error ``||ours - ref||_F / ||ref||_F`` (see
``conftest.rel_err``), over 60 seeded random configurations with a non-singular arm
(sigma_min(J_arm) >= 0.05 m/rad). Requirement: <= 1e-7.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from wdcmm_qp.kinematics import symbolic

N_CONFIGS = 60
TOL = 1e-7


@pytest.fixture(scope="module")
def states(kin, tools):
    return tools.sample_states(kin, N_CONFIGS, seed=20240601)


# -- against Pinocchio ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pin_errors(kin, pin_ref, states, tools):
    return tools.measure_against_pinocchio(kin, pin_ref, states)


@pytest.mark.parametrize("quantity", ["position", "J", "J_arm", "w", "w_arm", "evaluate_position", "evaluate_J"])
def test_matches_pinocchio(pin_errors, quantity, record_property):
    record_property(f"max_rel_err_{quantity}_vs_pinocchio", pin_errors[quantity])
    assert pin_errors[quantity] <= TOL, f"{quantity}: max relative error {pin_errors[quantity]:.3g} vs Pinocchio"


def test_pinocchio_reference_is_not_trivial(pin_ref, states, kin, tools):
    """Guard: the reference responds to every coordinate (the comparison could not pass vacuously)."""
    p = states[0]
    J = pin_ref.jacobian(p)
    assert J.shape == (3, 8)
    # every column except theta_6 (docs/model.md: its column is zero) is non-zero
    norms = np.linalg.norm(J, axis=0)
    assert np.all(norms[:7] > 1e-3), norms
    # and a perturbed configuration gives a different J
    assert tools.rel_err(pin_ref.jacobian(p + 0.1), J) > 1e-3


def test_frame_points_match_pinocchio(kin, pin_ref, states, tools):
    """frame_points = C, then the child frame of every chain joint (the last is the end-effector)."""
    for p in states[:10]:
        pts = kin.frame_points(p)
        assert pts.shape == (len(kin.robot.chain) + 1, 3)
        np.testing.assert_allclose(pts[0], [p[0], p[1], 0.0], atol=1e-14)
        ref = np.array(pin_ref.frame_positions(p))
        assert tools.rel_err(pts[1:], ref) <= TOL
        np.testing.assert_allclose(pts[-1], kin.position(p), atol=1e-13)


# -- against finite differences ------------------------------------------------------------------


@pytest.fixture(scope="module")
def fd_errors(kin, pin_ref, states, tools):
    return tools.measure_against_fd(kin, states, ref=pin_ref)


@pytest.mark.parametrize("quantity", ["J", "xi", "J_pin", "xi_pin"])
def test_matches_finite_differences(fd_errors, quantity, record_property):
    """J vs FD of g along p' = T(phi) e_k; xi vs FD of w along vartheta mapped to the wheels
    (4th-order central stencil, h = 1e-3); *_pin: the same with the Pinocchio-composed g and J."""
    record_property(f"max_rel_err_{quantity}_vs_fd", fd_errors[quantity])
    assert fd_errors[quantity] <= TOL, f"{quantity}: max relative error {fd_errors[quantity]:.3g} vs FD"


def test_jacobian_predicts_motion_along_a_trajectory(kin, robot, states, tools):
    """J qdot == d/dt g(p(t)) for a generic qdot, with p' = T(phi) qdot integrated (not linearised):
    FD in time of g along an integrated trajectory with constant qdot."""
    rng = np.random.default_rng(7)
    for p0 in states[:10]:
        qdot = rng.normal(size=robot.n_q)

        def flow(t, p0=p0, qdot=qdot):
            # integrate p' = T(phi) qdot from 0 to t (phi is linear in t): Simpson's rule per sub-step
            p, n = p0.copy(), 8
            h = t / n
            for _ in range(n):
                k1 = tools.platform_map(robot, p[2]) @ qdot
                k2 = tools.platform_map(robot, p[2] + h / 2 * k1[2]) @ qdot
                k4 = tools.platform_map(robot, p[2] + h * k1[2]) @ qdot
                p = p + h / 6 * (k1 + 4 * k2 + k4)
            return kin.position(p)

        h = 1e-3
        d_dt = (-flow(2 * h) + 8 * flow(h) - 8 * flow(-h) + flow(-2 * h)) / (12 * h)
        assert tools.rel_err(kin.jacobian(p0) @ qdot, d_dt) <= TOL


def test_platform_rates_match_model(kin, robot, states, tools):
    rng = np.random.default_rng(3)
    for p in states[:10]:
        qdot = rng.normal(size=robot.n_q)
        np.testing.assert_allclose(kin.platform_rates(p[2], qdot), tools.platform_map(robot, p[2]) @ qdot,
                                   rtol=0, atol=1e-14)
    # the axle midpoint has no lateral velocity, C has d * omega (docs/model.md: nonholonomic)
    phi = 0.4
    qdot = np.r_[-1.0, 1.0, np.zeros(robot.n_arm)]  # turn on the spot
    rates = kin.platform_rates(phi, qdot)
    omega = tools.wheel_factor(robot) * 2.0
    assert rates[2] == pytest.approx(omega)
    lateral = np.array([-math.sin(phi), math.cos(phi)])
    assert rates[:2] @ lateral == pytest.approx(robot.platform.offset * omega)


# -- w, w_arm against numpy ----------------------------------------------------------------------


def test_w_and_w_arm_are_determinants(kin, states, tools):
    worst_w = worst_wa = 0.0
    for p in states:
        ks = kin.evaluate(p)
        Ja = kin.arm_jacobian(p)
        worst_w = max(worst_w, tools.rel_err(ks.w, np.linalg.det(ks.J @ ks.J.T)))
        worst_wa = max(worst_wa, tools.rel_err(ks.w_arm, np.linalg.det(Ja @ Ja.T)))
        assert ks.w > 0 and ks.w_arm > 0
    assert worst_w <= TOL
    assert worst_wa <= TOL


def test_individual_functions_agree_with_evaluate(kin, states):
    for p in states[:10]:
        ks = kin.evaluate(p)
        np.testing.assert_allclose(kin.position(p), ks.position, rtol=0, atol=1e-14)
        np.testing.assert_allclose(kin.jacobian(p), ks.J, rtol=0, atol=1e-14)
        np.testing.assert_allclose(kin.xi(p), ks.xi, rtol=1e-13, atol=1e-15)


def test_xi_matches_paper_trace_formula(kin, states, tools):
    """xi_i = w tr((J J^T)^{-1} (dJ/dq_i J^T + J dJ/dq_i^T)) (paper section III-B), with dJ/dq_i by FD:
    wheel i acts through phi with factor -/+ r/(2b)."""
    robot = kin.robot
    c = tools.wheel_factor(robot)
    E = np.eye(3 + kin.n)
    for p in states[:10]:
        ks = kin.evaluate(p)
        J, w = ks.J, ks.w
        Minv = np.linalg.inv(J @ J.T)
        dJ_dvt = [tools.derivative(kin.jacobian, p, E[i]) for i in range(2, 3 + kin.n)]
        dJ = [-c * dJ_dvt[0], c * dJ_dvt[0], *dJ_dvt[1:]]
        xi = np.array([w * np.trace(Minv @ (D @ J.T + J @ D.T)) for D in dJ])
        assert tools.rel_err(ks.xi, xi) <= TOL


def test_w_does_not_depend_on_heading_or_wheels(kin, states):
    """J = Rz(phi) K(theta), so det(J J^T) is invariant in phi: xi's wheel entries vanish."""
    for p in states[:10]:
        ks = kin.evaluate(p)
        assert abs(ks.xi[0]) <= 1e-9 * np.linalg.norm(ks.xi)
        assert ks.xi[0] == pytest.approx(-ks.xi[1], abs=1e-12 * np.linalg.norm(ks.xi))
        q = p.copy()
        q[2] += 1.234
        assert kin.evaluate(q).w == pytest.approx(ks.w, rel=1e-12)


# -- docs/model.md sanity checks ---------------------------------------------------------------


def test_all_zero_ee_at_1_738(kin):
    np.testing.assert_allclose(kin.position(np.zeros(9)), [0.0, 0.0, 1.738], rtol=0, atol=1e-12)


def test_zero_configuration_pinocchio_agrees(pin_ref):
    np.testing.assert_allclose(pin_ref.position(np.zeros(9)), [0.0, 0.0, 1.738], rtol=0, atol=1e-12)


def test_theta6_column_is_zero(kin, states):
    for p in states:
        J = kin.jacobian(p)
        assert np.all(np.abs(J[:, 7]) <= 1e-14), J[:, 7]
        assert np.linalg.norm(J[:, 6]) > 1e-3  # theta_5's is not: the check is not vacuous
        # and theta_6 really does not move the end-effector
        q = p.copy()
        q[8] += 1.0
        np.testing.assert_allclose(kin.position(q), kin.position(p), rtol=0, atol=1e-14)


def test_phi_and_theta1_enter_only_as_their_sum(kin, states):
    rng = np.random.default_rng(11)
    sym = symbolic(kin)
    dg_dp = ca.Function("dg_dp", [sym["p"]], [ca.jacobian(sym["g"], sym["p"])])
    for p in states[:20]:
        a = rng.uniform(-3, 3)
        q = p.copy()
        q[2] += a
        q[3] -= a
        np.testing.assert_allclose(kin.position(q), kin.position(p), rtol=0, atol=1e-13)
        D = np.asarray(dg_dp(p))
        np.testing.assert_allclose(D[:, 2], D[:, 3], rtol=0, atol=1e-13)  # dg/dphi == dg/dtheta_1
        # while changing only one of them does move the end-effector
        q = p.copy()
        q[2] += 0.5
        assert np.linalg.norm(kin.position(q) - kin.position(p)) > 1e-3


def test_jacobian_shape_and_rank(kin, states):
    for p in states[:10]:
        J = kin.jacobian(p)
        assert J.shape == (3, 8)
        assert np.linalg.matrix_rank(J) == 3
        assert kin.arm_jacobian(p).shape == (3, 6)
        assert kin.xi(p).shape == (8,)


def test_codegen_matches(robot, kin, states):
    """The compiled (C code generation) evaluation gives the same numbers."""
    import shutil

    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    from wdcmm_qp import Kinematics

    kc = Kinematics(robot, codegen=True)
    for p in states[:5]:
        a, b = kc.evaluate(p), kin.evaluate(p)
        np.testing.assert_allclose(a.J, b.J, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(a.xi, b.xi, rtol=1e-10, atol=1e-14)


def test_reference_detects_a_wrong_platform(robot, kin, states, tools):
    """Guard: the Pinocchio comparison is sensitive to the platform numbers (1 cm of offset d)."""
    from wdcmm_qp import Platform

    pl = robot.platform
    other = tools.PinocchioReference(robot.with_platform(Platform(pl.wheel_radius, pl.half_axle, pl.offset + 0.01)))
    assert max(tools.rel_err(kin.jacobian(p), other.jacobian(p)) for p in states[:10]) > 1e-3
