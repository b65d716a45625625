"""The exact discrete model of the robot over one control interval, as CasADi functions (used by
the offline planner, :mod:`wdcmm_qp.planning`, and the predictive law, :mod:`wdcmm_qp.mpc`).

State ``x = [x_C, y_C, phi, theta_1 .. theta_n, phi_l, phi_r]`` (5 + n; the simulator's layout:
``p`` then the wheel angles) [m, m, rad, rad, rad]; control ``u = qdot = [phidot_l, phidot_r,
theta_dot]`` (2 + n) [rad/s], held constant over the interval ``h`` [s] (zero-order hold).

With ``v = r/2 (phidot_l + phidot_r)`` [m/s] and ``omega = r/(2b) (phidot_r - phidot_l)`` [rad/s]
(docs/model.md) the axle midpoint ``M = C - d [cos phi, sin phi]`` moves along its heading at
``v``, so the unicycle integrates in closed form::

    phi+  = phi + omega h
    M+    = M + v h sinc(omega h / 2) [cos(phi + omega h / 2), sin(phi + omega h / 2)]
    C+    = M+ + d [cos phi+, sin phi+]
    theta+ = theta + h theta_dot,   [phi_l, phi_r]+ = [phi_l, phi_r] + h [phidot_l, phidot_r]

``sinc(z) = sin(z) / z`` is evaluated with its Taylor series for ``|z| < 1e-3`` (truncation below
1e-25) and with a guarded argument elsewhere, so the value and every derivative are finite and
smooth at ``omega = 0`` (what an NLP solver differentiates).

The end-effector position ``r(p)`` [m] and the arm manipulability ``w_arm(theta)`` are the
project's own symbolic kinematics (:class:`~wdcmm_qp.kinematics.Kinematics`), so any robot the
project loads has its model here.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .kinematics import Kinematics, symbolic
from .robot import Robot

#: Below this |z| the sinc is its Taylor series (to z^6: error < z^8 / 9! < 3e-30).
SINC_SERIES_BELOW = 1e-3


def sinc(z: ca.SX) -> ca.SX:
    """sin(z) / z of a CasADi SX expression, smooth and finite with all derivatives at z = 0."""
    small = ca.fabs(z) < SINC_SERIES_BELOW
    zs = ca.if_else(small, 1.0, z)  # the unused branch never divides by zero
    z2 = z * z
    series = 1 - z2 / 6 * (1 - z2 / 20 * (1 - z2 / 42))
    return ca.if_else(small, series, ca.sin(zs) / zs)


@dataclass(frozen=True)
class DiscreteModel:
    """CasADi functions of one robot's exact discrete kinematics (module docstring).

    Attributes:
        robot: the robot.
        n: number of arm joints.
        nx: state size, 5 + n.
        nu: control size, 2 + n.
        step: ``step(x, u, h) -> x+`` over one interval of ``h`` [s] with ``u`` held [rad/s].
        position: ``position(x) -> r`` (3,) [m], the end-effector world position (x's wheel angles unused).
        w_arm: ``w_arm(x) -> det(J_arm J_arm^T)`` (scalar), the arm manipulability.
        rates: ``rates(x, u) -> x'``, the continuous-time rate the simulator integrates.
    """

    robot: Robot
    n: int
    nx: int
    nu: int
    step: ca.Function
    position: ca.Function
    w_arm: ca.Function
    rates: ca.Function


def discrete_model(robot: Robot, *, kinematics: Kinematics | None = None) -> DiscreteModel:
    """Build the :class:`DiscreteModel` of ``robot`` (its symbolic kinematics reused if given)."""
    kin = kinematics if kinematics is not None else Kinematics(robot)
    sym = symbolic(kin)
    n = robot.n_arm
    pl = robot.platform
    r, b, d = pl.wheel_radius, pl.half_axle, pl.offset
    x = ca.SX.sym("x", 5 + n)
    u = ca.SX.sym("u", 2 + n)
    h = ca.SX.sym("h")
    xc, yc, phi = x[0], x[1], x[2]
    v = r / 2 * (u[0] + u[1])
    om = r / (2 * b) * (u[1] - u[0])
    half = om * h / 2
    phi1 = phi + om * h
    s = v * h * sinc(half)
    mx1 = xc - d * ca.cos(phi) + s * ca.cos(phi + half)
    my1 = yc - d * ca.sin(phi) + s * ca.sin(phi + half)
    x1 = ca.vertcat(mx1 + d * ca.cos(phi1), my1 + d * ca.sin(phi1), phi1,
                    x[3:3 + n] + h * u[2:], x[3 + n:] + h * u[:2])
    step = ca.Function("wmm_step", [x, u, h], [x1], ["x", "u", "h"], ["x_next"])
    p = sym["p"]
    g = ca.Function("wmm_g", [p], [sym["g"]])
    wa = ca.Function("wmm_w_arm", [p], [sym["w_arm"]])
    position = ca.Function("wmm_position_x", [x], [g(x[:3 + n])], ["x"], ["r"])
    w_arm = ca.Function("wmm_w_arm_x", [x], [wa(x[:3 + n])], ["x"], ["w_arm"])
    rate = ca.vertcat(v * ca.cos(phi) - d * om * ca.sin(phi), v * ca.sin(phi) + d * om * ca.cos(phi), om,
                      u[2:], u[:2])
    rates = ca.Function("wmm_rates", [x, u], [rate], ["x", "u"], ["xdot"])
    return DiscreteModel(robot, n, 5 + n, 2 + n, step, position, w_arm, rates)
