"""The drift term of the task acceleration, ``J-dot q-dot``, from the CasADi kinematics.

Differentiating ``r' = J(vartheta) q'`` (paper eq. (1)) once more gives

    r'' = J q'' + J' q',    J' q' = d/ds [J(p + s p') q']_{s=0},   p' = T(phi) q'        (acc. eq. (A1))

(``formulations/acc_derivation.md``): the directional derivative of ``J(p) q'`` along the state's
own rate, with q' held fixed. It is built symbolically with CasADi's ``jtimes`` (a forward-mode
directional derivative, no finite difference) and evaluated in one compiled call together with
g, J, w, w_arm and xi. Units: ``J' q'`` [m/s^2] for q' [rad/s].
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import ConfigError
from ..kinematics import Kinematics, KinematicState, _Buffered, symbolic


class AccelerationKinematics:
    """:class:`~wdcmm_qp.kinematics.Kinematics` plus ``J-dot q-dot``, evaluated in one call.

    Args:
        kinematics: the robot's kinematics (its symbolic expressions are reused).
    """

    def __init__(self, kinematics: Kinematics) -> None:
        self.kinematics = kinematics
        self.robot = kinematics.robot
        self.n = kinematics.n
        sym = symbolic(kinematics)
        p, J, T = sym["p"], sym["J"], sym["T"]
        nq = 2 + self.n
        qd = ca.SX.sym("qdot", nq)
        jdqd = ca.jtimes(J @ qd, p, T @ qd)  # (dJ/dp . p') q' with p' = T(phi) q'
        x = ca.vertcat(p, qd)
        out = ca.vertcat(sym["g"], ca.vec(J), sym["w"], sym["w_arm"], sym["xi"], sym["xi_arm"], jdqd)
        self.f_drift = ca.Function("wmm_jdot_qdot", [p, qd], [jdqd], ["p", "qdot"], ["jdot_qdot"])
        self._all = _Buffered(ca.Function("wmm_acc_kinematics", [x], [out]))

    def _check(self, p: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(p, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        if p.shape != (3 + self.n,):
            raise ConfigError(f"state p must have shape ({3 + self.n},), got {p.shape}", name="p", value=p.shape)
        if qdot.shape != (2 + self.n,):
            raise ConfigError(f"qdot must have shape ({2 + self.n},), got {qdot.shape}", name="qdot",
                              value=qdot.shape)
        return p, qdot

    def jdot_qdot(self, p: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """``J-dot q-dot`` (3,) [m/s^2] at state p = [x_C, y_C, phi, theta] and velocity qdot [rad/s]."""
        p, qdot = self._check(p, qdot)
        return np.asarray(self.f_drift(p, qdot)).ravel()

    def evaluate(self, p: np.ndarray, qdot: np.ndarray) -> tuple[KinematicState, np.ndarray]:
        """(g, J, w, w_arm, xi, xi_arm as a :class:`KinematicState`, ``J-dot q-dot`` [m/s^2]) in one call."""
        v = self._all(np.r_[p, qdot])
        n2 = 2 + self.n
        J = v[3:3 + 3 * n2].reshape((3, n2), order="F")
        k = 3 + 3 * n2
        ks = KinematicState(v[:3], J, float(v[k]), float(v[k + 1]), v[k + 2:k + 2 + n2], v[k + 2 + n2:k + 2 + 2 * n2])
        return ks, v[k + 2 + 2 * n2:]
