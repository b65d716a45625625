"""The exact discrete model of wdcmm_qp.planning against fine RK4 of the simulator's own rates."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from wdcmm_qp.kinematics import Kinematics
from wdcmm_qp.planning import discrete_model, sinc
from wdcmm_qp.robot import load_robot

ROBOT = load_robot("wmsdm")
KIN = Kinematics(ROBOT)
MODEL = discrete_model(ROBOT, kinematics=KIN)
N = ROBOT.n_arm
C = ROBOT.platform.wheel_radius / (2 * ROBOT.platform.half_axle)


def _rate(y: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The continuous rate of docs/model.md, in extended precision (np.longdouble)."""
    pl = ROBOT.platform
    r, b, d = (np.longdouble(v) for v in (pl.wheel_radius, pl.half_axle, pl.offset))
    v = r / 2 * (u[0] + u[1])
    om = r / (2 * b) * (u[1] - u[0])
    c, s = np.cos(y[2]), np.sin(y[2])
    return np.concatenate(([v * c - d * om * s, v * s + d * om * c, om], u[2:], u[:2]))


def _fine_rk4(x0: np.ndarray, u: np.ndarray, h: float, steps: int = 4000) -> np.ndarray:
    """Classical RK4 of the continuous rate in tiny steps, in extended precision (rounding far below 1e-12)."""
    y = x0.astype(np.longdouble)
    uu = u.astype(np.longdouble)
    dt = np.longdouble(h) / steps
    for _ in range(steps):
        k1 = _rate(y, uu)
        k2 = _rate(y + dt / 2 * k1, uu)
        k3 = _rate(y + dt / 2 * k2, uu)
        k4 = _rate(y + dt * k3, uu)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y.astype(float)


def test_rate_is_the_simulators() -> None:
    rng = np.random.default_rng(1)
    x0 = np.r_[0.3, -1.2, 2.0, rng.uniform(-1, 1, N), 0.4, -0.2]
    u = rng.uniform(-4, 4, 2 + N)
    sim = np.concatenate((KIN.platform_rates(x0[2], u), u[:2]))
    assert np.max(np.abs(_rate(x0, u).astype(float) - sim)) <= 1e-15
    assert np.max(np.abs(np.asarray(MODEL.rates(x0, u)).ravel() - sim)) <= 1e-15


def _u(omega: float, v: float, rng: np.random.Generator) -> np.ndarray:
    """Wheel speeds giving platform speeds v [m/s], omega [rad/s], arm speeds random."""
    r = ROBOT.platform.wheel_radius
    s = 2 * v / r  # phidot_l + phidot_r
    dlt = omega / C  # phidot_r - phidot_l
    return np.r_[(s - dlt) / 2, (s + dlt) / 2, rng.uniform(-0.3, 0.3, N)]


@pytest.mark.parametrize("omega", [0.0, 1e-9, -3e-7, 1e-3 * 2 / 0.05, 0.7, -2.5, 12.0])
def test_step_matches_fine_rk4(omega: float) -> None:
    rng = np.random.default_rng(7)
    x0 = np.r_[0.3, -1.2, 7 * np.pi / 8, rng.uniform(-1, 1, N), 0.4, -0.2]
    u = _u(omega, 0.35, rng)
    h = 0.05
    exact = np.asarray(MODEL.step(x0, u, h)).ravel()
    ref = _fine_rk4(x0, u, h)
    assert np.max(np.abs(exact - ref)) <= 1e-12
    assert exact[2] == pytest.approx(x0[2] + omega * h, abs=1e-15)


def test_step_over_long_interval_and_pure_rotation() -> None:
    rng = np.random.default_rng(3)
    x0 = np.r_[0.0, 0.0, 0.2, np.zeros(N), 0.0, 0.0]
    # a whole turn and a bit over 1 s: the unicycle's arc, not a linearisation
    u = _u(7.0, 0.5, rng)
    exact = np.asarray(MODEL.step(x0, u, 1.0)).ravel()
    assert np.max(np.abs(exact - _fine_rk4(x0, u, 1.0, steps=40000))) <= 1e-12
    # turning on the spot (v = 0): the axle midpoint stays, C circles it at radius d
    u = _u(1.3, 0.0, rng)
    ex = np.asarray(MODEL.step(x0, u, 0.8)).ravel()
    d = ROBOT.platform.offset
    mid0 = x0[:2] - d * np.r_[np.cos(x0[2]), np.sin(x0[2])]
    mid1 = ex[:2] - d * np.r_[np.cos(ex[2]), np.sin(ex[2])]
    assert np.max(np.abs(mid1 - mid0)) <= 1e-15


def test_derivatives_finite_and_match_finite_differences_at_zero_turn() -> None:
    x = ca.SX.sym("x", MODEL.nx)
    u = ca.SX.sym("u", MODEL.nu)
    h = ca.SX.sym("h")
    jac = ca.Function("j", [x, u, h], [ca.jacobian(MODEL.step(x, u, h), ca.vertcat(x, u))])
    hess = ca.Function("hs", [x, u, h], [ca.hessian(ca.sum1(MODEL.step(x, u, h)), u)[0]])
    rng = np.random.default_rng(11)
    x0 = np.r_[0.1, 0.2, 1.0, rng.uniform(-1, 1, N), 0.0, 0.0]
    for omega in (0.0, 1e-9, 0.5):
        u0 = _u(omega, 0.4, rng)
        J = np.asarray(jac(x0, u0, 0.05))
        assert np.isfinite(J).all() and np.isfinite(np.asarray(hess(x0, u0, 0.05))).all()
        # central differences in the controls (step 1e-6 rad/s: omega stays within the series branch at 0)
        z0 = np.r_[x0, u0]
        fd = np.empty_like(J)
        for k in range(len(z0)):
            e = np.zeros_like(z0)
            e[k] = 1e-6
            fp = np.asarray(MODEL.step((z0 + e)[:MODEL.nx], (z0 + e)[MODEL.nx:], 0.05)).ravel()
            fm = np.asarray(MODEL.step((z0 - e)[:MODEL.nx], (z0 - e)[MODEL.nx:], 0.05)).ravel()
            fd[:, k] = (fp - fm) / 2e-6
        assert np.max(np.abs(J - fd)) <= 1e-8


def test_sinc_both_branches_agree_at_the_switch() -> None:
    import mpmath

    mpmath.mp.dps = 40
    z = ca.SX.sym("z")
    f = ca.Function("s", [z], [sinc(z), ca.gradient(sinc(z), z)])
    for zz in (0.0, 1e-12, -3e-7, 9.999e-4, 1.0001e-3, 0.3, -5.0):
        val, der = (float(a) for a in f(zz))
        zm = mpmath.mpf(zz)
        ref = mpmath.mpf(1) if zz == 0 else mpmath.sin(zm) / zm
        dref = mpmath.diff(lambda t: mpmath.sinc(t), zm)
        assert val == pytest.approx(float(ref), rel=2e-16, abs=1e-300)
        assert der == pytest.approx(float(dref), rel=1e-9, abs=1e-30)


def test_position_and_w_arm_are_the_projects_kinematics() -> None:
    rng = np.random.default_rng(5)
    x0 = np.r_[0.5, -0.4, 0.3, rng.uniform(-1, 1, N), 1.0, 2.0]
    ks = KIN.evaluate(x0[:3 + N])
    assert np.max(np.abs(np.asarray(MODEL.position(x0)).ravel() - ks.position)) <= 1e-15
    assert float(MODEL.w_arm(x0)) == pytest.approx(ks.w_arm, rel=1e-13)
