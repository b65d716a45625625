"""Symbolic kinematics of the wheeled mobile manipulator, built with CasADi from a :class:`Robot`.

Coordinates (docs/model.md):

* ``q = [phi_l, phi_r, theta_1 .. theta_n]`` (2 + n): wheel angles [rad] and arm coordinates
  ([rad] for revolute joints, [m] for prismatic ones; :attr:`Robot.coordinates` names them).
* ``p = [x_C, y_C, phi, theta]`` (3 + n): platform mount point C [m], heading phi [rad], arm [rad].
* ``vartheta = [phi, theta]``: what the Jacobian depends on (paper eq. (1)).

Everything below is derived symbolically from the URDF chain and the platform (r, b, d):

* ``g(p)``: end-effector world position [m], ``r_w = [x_C, y_C, 0] + Rz(phi) f(theta)``.
* ``J(vartheta)``: the integrated 3 x (2 + n) Jacobian of paper eq. (1), ``r_w' = J q'``, through
  the differential-drive map ``v = r/2 (phidot_l + phidot_r)``, ``omega = r/(2b)(phidot_r - phidot_l)``.
* ``w = det(J J^T)`` and ``w_arm = det(J_arm J_arm^T)`` (paper section IV-A) [m^6/s^0, unitless per rad].
* ``xi = dw/dq`` (paper section III-B) and ``xi_arm = d w_arm / dq``. The wheel angles act only through phi, so
  ``dw/dphi_l = -r/(2b) dw/dphi`` and ``dw/dphi_r = +r/(2b) dw/dphi``.

All of it is exposed as one compiled-graph CasADi function per quantity group, evaluated through
CasADi's in-place buffer interface (no per-call allocation).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .errors import ConfigError
from .robot import JointSpec, Robot


def _rot_rpy(r: float, p: float, y: float) -> ca.SX:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    m = np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])
    m[np.abs(m) < 1e-15] = 0.0  # exact zeros for cos(pi/2) keep the expression graph small
    return ca.SX(m)


def _rot_axis(axis: tuple[float, float, float], q: ca.SX) -> ca.SX:
    """Rotation by angle q [rad] about a unit axis (Rodrigues)."""
    x, y, z = axis
    c, s = ca.cos(q), ca.sin(q)
    C = 1 - c
    return ca.vertcat(
        ca.horzcat(c + x * x * C, x * y * C - z * s, x * z * C + y * s),
        ca.horzcat(y * x * C + z * s, c + y * y * C, y * z * C - x * s),
        ca.horzcat(z * x * C - y * s, z * y * C + x * s, c + z * z * C),
    )


def _arm_fk(chain: tuple[JointSpec, ...], theta: ca.SX) -> tuple[ca.SX, list[ca.SX]]:
    """Arm forward kinematics in the platform (C) frame: end-effector position and the joint origins.

    A coordinate takes the next entry of theta; a frozen joint its value; a mimic joint
    ``multiplier * leader + offset``. A revolute / continuous joint rotates about its axis by the
    value [rad], a prismatic one translates along it by the value [m].
    """
    R = ca.SX.eye(3)
    t = ca.SX.zeros(3)
    points = [t]
    index = {j.name: k for k, j in enumerate(jj for jj in chain if jj.coordinate)}  # a leader may come later
    for j in chain:
        t = t + R @ ca.SX(np.array(j.xyz))
        R = R @ _rot_rpy(*j.rpy)
        if j.actuated:
            if j.frozen is not None:
                q: Any = j.frozen
            elif j.mimic is not None:
                q = j.mimic[1] * theta[index[j.mimic[0]]] + j.mimic[2]
            else:
                q = theta[index[j.name]]
            if j.kind == "prismatic":
                t = t + R @ ca.SX(np.array(j.axis)) * q
            else:
                R = R @ _rot_axis(j.axis, q)
        points.append(t)
    return t, points


@dataclass(frozen=True)
class KinematicState:
    """Kinematic quantities at one configuration.

    Attributes:
        position: g(p), end-effector world position (3,) [m].
        J: integrated Jacobian (3, 2+n), paper eq. (1) [m/rad].
        w: det(J J^T), whole-system manipulability.
        w_arm: det(J_arm J_arm^T), arm manipulability.
        xi: dw/dq (2+n,), paper section III-B.
        xi_arm: d w_arm / dq (2+n,; zero in the wheel entries), for the manipulability damper.
    """

    position: np.ndarray
    J: np.ndarray
    w: float
    w_arm: float
    xi: np.ndarray
    xi_arm: np.ndarray | None = None


class _Buffered:
    """Evaluate a single-input single-output CasADi function in place, with little overhead."""

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        self.n_in = f.size1_in(0)
        self.n_out = f.nnz_out(0)
        self._in = np.zeros(self.n_in)
        self._out = np.zeros(self.n_out)
        try:
            self._buf, self._eval = f.buffer()
            self._buf.set_arg(0, memoryview(self._in))  # type: ignore[arg-type, call-arg]
            self._buf.set_res(0, memoryview(self._out))  # type: ignore[arg-type, call-arg]
        except Exception:  # pragma: no cover - older CasADi without buffer()
            self._buf = None  # type: ignore[assignment]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self._buf is None:  # pragma: no cover
            return np.asarray(self.f(x)).ravel(order="F")
        self._in[:] = x
        self._eval()
        return self._out.copy()


class Kinematics:
    """CasADi-derived kinematics of a :class:`Robot` (see module docstring for the formulas).

    Args:
        robot: the robot (arm chain and platform geometry).
        codegen: if True, generate C code for the evaluation function and compile it (needs a C
            compiler); the result is identical, only faster to evaluate.
    """

    def __init__(self, robot: Robot, *, codegen: bool = False) -> None:
        self.robot = robot
        n = robot.n_arm
        self.n = n
        pl = robot.platform
        r, b, d = pl.wheel_radius, pl.half_axle, pl.offset
        self._c = r / (2 * b)
        p = ca.SX.sym("p", 3 + n)
        xC, yC, phi, theta = p[0], p[1], p[2], p[3:]
        f, points = _arm_fk(robot.chain, theta)
        Rz = ca.vertcat(
            ca.horzcat(ca.cos(phi), -ca.sin(phi), 0),
            ca.horzcat(ca.sin(phi), ca.cos(phi), 0),
            ca.horzcat(0, 0, 1),
        )
        base = ca.vertcat(xC, yC, 0)
        g = base + Rz @ f
        # d g / d p (3 x (3+n)), then the platform map p' = T(phi) q'  ((3+n) x (2+n)).
        Jp = ca.jacobian(g, p)
        c = self._c
        T = ca.SX.zeros(3 + n, 2 + n)
        T[0, 0] = r / 2 * ca.cos(phi) + d * c * ca.sin(phi)
        T[0, 1] = r / 2 * ca.cos(phi) - d * c * ca.sin(phi)
        T[1, 0] = r / 2 * ca.sin(phi) - d * c * ca.cos(phi)
        T[1, 1] = r / 2 * ca.sin(phi) + d * c * ca.cos(phi)
        T[2, 0] = -c
        T[2, 1] = c
        for k in range(n):
            T[3 + k, 2 + k] = 1
        J = ca.simplify(Jp @ T)
        J_arm = ca.jacobian(f, theta)
        w = ca.det(J @ J.T)
        w_arm = ca.det(J_arm @ J_arm.T)
        dw = ca.gradient(w, p)  # d w / d p; zero in x_C, y_C
        xi = ca.vertcat(-c * dw[2], c * dw[2], dw[3:])
        xi_arm = ca.vertcat(0, 0, ca.gradient(w_arm, theta))  # w_arm does not depend on the wheels
        out = ca.vertcat(g, ca.vec(J), w, w_arm, xi, xi_arm)
        self._sym = {"p": p, "g": g, "J": J, "J_arm": J_arm, "w": w, "w_arm": w_arm, "xi": xi,
                     "xi_arm": xi_arm, "T": T}
        self.f_all = ca.Function("wmm_kinematics", [p], [out], ["p"], ["out"])
        self.f_position = ca.Function("wmm_position", [p], [g])
        self.f_jacobian = ca.Function("wmm_jacobian", [p], [J])
        self.f_xi = ca.Function("wmm_xi", [p], [xi])
        self.f_arm_jacobian = ca.Function("wmm_arm_jacobian", [p], [J_arm])
        world_pts = [base + Rz @ pt for pt in points]
        self.f_points = ca.Function("wmm_points", [p], [ca.horzcat(*world_pts).T])
        if codegen:
            self.f_all = _compile(self.f_all)
        self._all = _Buffered(self.f_all)

    # -- numeric evaluation -------------------------------------------------------------
    def _check_p(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        if p.shape != (3 + self.n,):
            raise ConfigError(f"state p must have shape ({3 + self.n},) = [x_C, y_C, phi, theta(n={self.n})], "
                              f"got shape {p.shape}", name="p", value=p.shape)
        return p

    def evaluate(self, p: np.ndarray) -> KinematicState:
        """g, J, w, w_arm and xi at state p = [x_C, y_C, phi, theta] in one call.

        Raises:
            ConfigError: p of the wrong shape, or not finite.
        """
        p = self._check_p(p)
        if not np.isfinite(p).all():
            raise ConfigError(f"state p must be finite, got {p.tolist()}", name="p", value=p.tolist())
        v = self._all(p)
        n2 = 2 + self.n
        J = v[3:3 + 3 * n2].reshape((3, n2), order="F")
        k = 3 + 3 * n2
        return KinematicState(v[:3], J, float(v[k]), float(v[k + 1]), v[k + 2:k + 2 + n2], v[k + 2 + n2:])

    def position(self, p: np.ndarray) -> np.ndarray:
        """g(p): end-effector world position [m]."""
        return np.asarray(self.f_position(self._check_p(p))).ravel()

    def jacobian(self, p: np.ndarray) -> np.ndarray:
        """J(vartheta), 3 x (2+n) [m/rad] (paper eq. (1)); x_C, y_C in p are ignored."""
        return np.asarray(self.f_jacobian(self._check_p(p)))

    def arm_jacobian(self, p: np.ndarray) -> np.ndarray:
        """J_arm = d f / d theta, 3 x n, in the platform (C) frame [m/rad]."""
        return np.asarray(self.f_arm_jacobian(self._check_p(p)))

    def xi(self, p: np.ndarray) -> np.ndarray:
        """xi = dw/dq (2+n,) (paper section III-B)."""
        return np.asarray(self.f_xi(self._check_p(p))).ravel()

    def frame_points(self, p: np.ndarray) -> np.ndarray:
        """World positions of C, every joint origin along the chain, and the end-effector, (k, 3) [m]."""
        return np.asarray(self.f_points(self._check_p(p)))

    def platform_rates(self, phi: float, qdot: np.ndarray) -> np.ndarray:
        """p' = T(phi) q': [x_C', y_C' [m/s], phi' [rad/s], theta' [rad/s]] from q' (docs/model.md)."""
        pl = self.robot.platform
        r, d, c = pl.wheel_radius, pl.offset, self._c
        v = r / 2 * (qdot[0] + qdot[1])
        om = c * (qdot[1] - qdot[0])
        cph, sph = np.cos(phi), np.sin(phi)
        out = np.empty(3 + self.n)
        out[0] = v * cph - d * om * sph
        out[1] = v * sph + d * om * cph
        out[2] = om
        out[3:] = qdot[2:]
        return out


def _compile(f: ca.Function) -> ca.Function:
    """Generate C code for ``f``, compile it to a shared library and load it back (needs cc)."""
    import os
    import subprocess
    import tempfile

    tmp = tempfile.mkdtemp(prefix="wdcmm_codegen_")
    src = os.path.join(tmp, f"{f.name()}.c")
    lib = os.path.join(tmp, f"{f.name()}.so")
    cg = ca.CodeGenerator(f"{f.name()}.c")
    cg.add(f)
    cg.generate(tmp + os.sep)
    try:
        subprocess.run(["cc", "-O2", "-fPIC", "-shared", src, "-o", lib], check=True,
                       capture_output=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        from .errors import ModelError

        raise ModelError(f"CasADi code generation could not compile {src!r}: {exc}") from exc
    return ca.external(f.name(), lib)


def symbolic(kin: Kinematics) -> dict[str, Any]:
    """The CasADi SX expressions behind ``kin`` (keys p, g, J, J_arm, w, w_arm, xi, T)."""
    return dict(kin._sym)
