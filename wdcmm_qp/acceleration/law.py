"""The acceleration-level WDCMM law in closed form (formulations/acc_derivation.md).

With the commanded task acceleration (eq. (A2))

    a_d = r_d'' + K_v (r_d' - J q') + K_p (r_d - g(p))                                [m/s^2]

the law (eq. (A4)) resolves ``a_d - J' q'`` with eq. (4)'s damped, Lambda-weighted operator
``P = [J; eta Lambda]^+ [. ; 0]`` and relaxes the velocity, at rate k_n, to the distribution eq. (4)
gives the current task velocity ``J q'``:

    q'' = P (a_d - J' q') + k_n (P J q' + nu N_J xi - q')                              [rad/s^2]

P is linear, so this is eq. (4) itself, ``x4(r') = P r' + nu N_J xi``, at one shifted task velocity
(eq. (A5)):

    q'' = k_n (x4(r'_eff) - q'),     r'_eff = J q' + (a_d - J' q') / k_n               [m/s]

and it is evaluated that way, through the stable closed form of eq. (4)
(:func:`wdcmm_qp.resolution.wdcmm_velocity`): exact for every eta >= 0 and every J.

An acceleration law is an object with ``accelerate(ks, a_task, *, qdot, dt) -> qddot`` (``a_task =
a_d - J' q'`` [m/s^2]), a ``last_info`` dict of per-step facts, and ``has_limits``.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from ..acc_spec import Gains, check_formulation
from ..errors import ConfigError
from ..formulation import Formulation
from ..kinematics import KinematicState
from ..resolution import wdcmm_velocity


class AccelerationLaw(Protocol):
    """What the second-order simulation needs of a law."""

    last_info: dict[str, Any]
    has_limits: bool
    gains: Gains

    def accelerate(self, ks: KinematicState, a_task: np.ndarray, *, qdot: np.ndarray,
                   dt: float | None = None) -> np.ndarray: ...


def commanded_acceleration(a_ref: np.ndarray, v_ref: np.ndarray, r_ref: np.ndarray, r: np.ndarray,
                           rdot: np.ndarray, *, kp: float, kv: float) -> np.ndarray:
    """Eq. (A2): ``a_d = r_d'' + K_v (r_d' - r') + K_p (r_d - r)`` [m/s^2].

    Args:
        a_ref: desired acceleration r_d'' [m/s^2].
        v_ref: desired velocity r_d' [m/s].
        r_ref: desired position r_d [m].
        r: end-effector position g(p) [m].
        rdot: end-effector velocity J q' [m/s].
        kp: K_p [1/s^2].
        kv: K_v [1/s].
    """
    return a_ref + kv * (v_ref - rdot) + kp * (r_ref - r)


def wdcmm_acceleration(J: np.ndarray, xi: np.ndarray, qdot: np.ndarray, a_task: np.ndarray, *, nu: float,
                       eta: float, Lambda: np.ndarray, kn: float) -> np.ndarray:
    """Eq. (A5): ``k_n (x4(J q' + a_task / k_n) - q')`` [rad/s^2], x4 = paper eq. (4).

    Args:
        J: (3, 2+n) integrated Jacobian [m/rad]. xi: (2+n,) dw/dq. qdot: (2+n,) [rad/s].
        a_task: ``a_d - J' q'`` (3,) [m/s^2].
        nu: null-space gain [-]. eta: damping [-]. Lambda: (2+n,) diag of Lambda. kn: k_n [1/s], > 0.
    """
    r_eff = J @ qdot + a_task / kn
    return kn * (wdcmm_velocity(J, xi, r_eff, nu=nu, eta=eta, Lambda=Lambda) - qdot)


class ClosedFormAccelerationLaw:
    """Eq. (A5) configured by an ``acc_wdcmm`` formulation."""

    has_limits = False

    def __init__(self, formulation: Formulation, n_q: int) -> None:
        if formulation.law != "acc_wdcmm":
            raise ConfigError(f"law {formulation.law!r} is not the closed-form acceleration law 'acc_wdcmm'",
                              name="law", value=formulation.law)
        self.formulation = formulation
        self.gains = check_formulation(formulation)
        self.nu, self.eta = formulation.nu, formulation.eta
        self.Lambda = formulation.Lambda_diag(n_q)
        self.last_info: dict[str, Any] = {}

    def accelerate(self, ks: KinematicState, a_task: np.ndarray, *, qdot: np.ndarray,
                   dt: float | None = None) -> np.ndarray:
        return wdcmm_acceleration(ks.J, ks.xi, qdot, a_task, nu=self.nu, eta=self.eta, Lambda=self.Lambda,
                                  kn=self.gains.kn)

    def describe(self) -> dict[str, Any]:
        return {"law": "acc_wdcmm", "gains": self.gains.to_dict()}
