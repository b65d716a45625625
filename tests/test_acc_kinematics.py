"""J-dot q-dot (acceleration level, acc_derivation.md eq. (A1)) against finite differences and against
Pinocchio's classical acceleration of the end-effector frame plus the platform's contribution."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from wdcmm_qp.acceleration.kinematics_term import AccelerationKinematics

N_STATES = 200


def ddrz(phi: float) -> np.ndarray:
    """d^2 Rz(phi) / d phi^2."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[-c, s, 0.0], [-s, -c, 0.0], [0.0, 0.0, 0.0]])


def pinocchio_drift(ref, tools, p: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """r'' at q'' = 0 (= J-dot q-dot) from Pinocchio and the platform written out by hand.

    g = C + Rz(phi) f(theta); with the wheel rates constant, v and omega are constant, so
    C'' = [-v w sin(phi) - d w^2 cos(phi), v w cos(phi) - d w^2 sin(phi), 0] and
    g'' = C'' + w^2 Rz'' f + 2 w Rz' J_arm thetadot + Rz a_arm, a_arm = Pinocchio's classical
    acceleration of the end-effector frame in the base (C) frame at thetaddot = 0.
    """
    pl = ref.robot.platform
    r, b, d = pl.wheel_radius, pl.half_axle, pl.offset
    phi, theta, thd = float(p[2]), p[3:], qdot[2:]
    v = r / 2 * (qdot[0] + qdot[1])
    om = r / (2 * b) * (qdot[1] - qdot[0])
    model, data, fid = ref.model, ref.data, ref.fid
    pin.forwardKinematics(model, data, theta, thd, np.zeros_like(thd))
    pin.updateFramePlacements(model, data)
    a_arm = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
    f, Ja = ref.arm(theta)
    s, c = math.sin(phi), math.cos(phi)
    C_dd = np.array([-v * om * s - d * om * om * c, v * om * c - d * om * om * s, 0.0])
    return C_dd + om * om * ddrz(phi) @ f + 2 * om * tools.drz(phi) @ Ja @ thd + tools.rz(phi) @ np.asarray(a_arm)


@pytest.fixture(scope="module")
def acc_kin(kin):
    return AccelerationKinematics(kin)


@pytest.fixture(scope="module")
def cases(kin, tools):
    rng = np.random.default_rng(20240614)
    states = tools.sample_states(kin, N_STATES, seed=1414)
    return [(p, rng.uniform(-2.0, 2.0, kin.robot.n_q)) for p in states]


def test_against_finite_differences(acc_kin, kin, pin_ref, tools, cases):
    worst = worst_pin = 0.0
    for p, qd in cases:
        pdot = tools.platform_map(kin.robot, p[2]) @ qd
        got = acc_kin.jdot_qdot(p, qd)
        ours = tools.derivative(lambda x, qd=qd: kin.jacobian(x) @ qd, p, pdot)
        theirs = tools.derivative(lambda x, qd=qd: pin_ref.jacobian(x) @ qd, p, pdot)  # no CasADi at all
        worst = max(worst, tools.rel_err(got, ours))
        worst_pin = max(worst_pin, tools.rel_err(got, theirs))
    assert worst <= 1e-8 and worst_pin <= 1e-8, (worst, worst_pin)


def test_against_pinocchio_classical_acceleration(acc_kin, pin_ref, tools, cases):
    worst = max(tools.rel_err(acc_kin.jdot_qdot(p, qd), pinocchio_drift(pin_ref, tools, p, qd)) for p, qd in cases)
    assert worst <= 1e-8, worst


def test_second_derivative_of_the_position_along_a_constant_velocity_motion(acc_kin, kin, tools, cases):
    """r'' = J-dot q-dot when q'' = 0: the second time derivative of g(p(t)) along the exact motion
    p(t) with constant wheel and joint rates (the platform's arc, integrated in closed form)."""
    pl = kin.robot.platform
    r, b, d = pl.wheel_radius, pl.half_axle, pl.offset
    for p, qd in cases[:20]:
        v, om = r / 2 * (qd[0] + qd[1]), r / (2 * b) * (qd[1] - qd[0])

        def g_at(t: float, p=p, qd=qd, v=v, om=om) -> np.ndarray:
            phi = p[2] + om * t  # the mount point C moves along a circular arc (or a line)
            if abs(om) > 1e-12:
                x = p[0] + v / om * (math.sin(phi) - math.sin(p[2])) + d * (math.cos(phi) - math.cos(p[2]))
                y = p[1] - v / om * (math.cos(phi) - math.cos(p[2])) + d * (math.sin(phi) - math.sin(p[2]))
            else:
                x, y = p[0] + v * t * math.cos(phi), p[1] + v * t * math.sin(phi)
            return kin.position(np.r_[x, y, phi, p[3:] + qd[2:] * t])

        h = 1e-3
        num = (-g_at(2 * h) + 16 * g_at(h) - 30 * g_at(0.0) + 16 * g_at(-h) - g_at(-2 * h)) / (12 * h * h)
        assert tools.rel_err(acc_kin.jdot_qdot(p, qd), num) <= 1e-7


def test_one_call_matches_the_kinematics(acc_kin, kin, cases):
    for p, qd in cases[:10]:
        ks, drift = acc_kin.evaluate(p, qd)
        ref = kin.evaluate(p)
        for name in ("position", "J", "xi", "xi_arm"):
            np.testing.assert_array_equal(getattr(ks, name), getattr(ref, name))
        assert ks.w == ref.w and ks.w_arm == ref.w_arm
        np.testing.assert_array_equal(drift, acc_kin.jdot_qdot(p, qd))


def test_second_arm(iiwa_kin, iiwa_pin_ref, tools):
    acc = AccelerationKinematics(iiwa_kin)
    rng = np.random.default_rng(7)
    for p in tools.sample_states(iiwa_kin, 20, seed=3):
        qd = rng.uniform(-1, 1, iiwa_kin.robot.n_q)
        assert tools.rel_err(acc.jdot_qdot(p, qd), pinocchio_drift(iiwa_pin_ref, tools, p, qd)) <= 1e-8
