"""Closed-form redundancy-resolution laws (paper eq. (2) and eq. (4)).

Every law maps the kinematic state at p and the commanded task velocity
``r' = rdot_d + lambda_p (r_d - g(p))`` [m/s] to joint/wheel velocities ``qdot`` [rad/s]:

* ``mvn``: ``qdot = J^+ r'`` (minimum velocity norm, paper section III-A).
* ``gradient_projection``: ``qdot = J^+ r' + nu (I - J^+ J) xi`` (paper eq. (2)).
* ``wdcmm``: ``qdot = [J; eta Lambda]^+ [r'; 0] + nu (I - J^+ J) xi`` (paper eq. (4)); eta = 0 is
  Scheme 1, and then eq. (4) equals eq. (2).

A law is a callable ``law(ks, r_prime, *, q, qdot_prev) -> qdot``; it may set ``last_info`` (a
dict of per-step solver facts) which the simulator records.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from .errors import ConfigError
from .formulation import Formulation
from .kinematics import KinematicState
from .qp.limits import BoxLaw
from .qp.problem import bound_violation
from .resolution import null_space_projector, null_space_term, pinv_solve, wdcmm_velocity


class Law(Protocol):
    """What the simulator needs of a law."""

    last_info: dict[str, Any]

    def __call__(self, ks: KinematicState, r_prime: np.ndarray, *, q: np.ndarray,
                 qdot_prev: np.ndarray | None) -> np.ndarray: ...


class ClosedFormLaw:
    """A closed-form law of paper eq. (2)/(4) configured by a :class:`Formulation`."""

    def __init__(self, formulation: Formulation, n_q: int) -> None:
        if formulation.law not in ("mvn", "gradient_projection", "wdcmm"):
            raise ConfigError(f"law {formulation.law!r} is not a closed-form law", name="law",
                              value=formulation.law)
        self.formulation = formulation
        self.kind = formulation.law
        self.nu = formulation.nu
        self.eta = formulation.eta
        self.Lambda = formulation.Lambda_diag(n_q)
        self.last_info: dict[str, Any] = {}

    def __call__(self, ks: KinematicState, r_prime: np.ndarray, *, q: np.ndarray | None = None,
                 qdot_prev: np.ndarray | None = None) -> np.ndarray:
        J = ks.J
        if self.kind == "mvn":
            return pinv_solve(J, r_prime)
        if self.kind == "gradient_projection":
            return pinv_solve(J, r_prime) + self.nu * null_space_term(J, ks.xi)
        return wdcmm_velocity(J, ks.xi, r_prime, nu=self.nu, eta=self.eta, Lambda=self.Lambda)


class ClippedLaw(BoxLaw):
    """The naive baseline: closed-form eq. (4), then clipped into the limits' box (law = "clipped").

    Where the limits conflict (an empty box) it clips into
    :meth:`~wdcmm_qp.qp.limits.LimitSet.relaxed_box`, which keeps the velocity limits.
    """

    def __init__(self, formulation: Formulation, n_q: int, *, robot: Any = None) -> None:
        super().__init__(formulation, n_q, robot)
        self.events["relaxed_steps"] = 0

    def __call__(self, ks: KinematicState, r_prime: np.ndarray, *, q: np.ndarray | None = None,
                 qdot_prev: np.ndarray | None = None) -> np.ndarray:
        self.check_inputs(ks, r_prime=r_prime, q=q, qdot_prev=qdot_prev)
        with np.errstate(over="ignore", invalid="ignore"):
            x = wdcmm_velocity(ks.J, ks.xi, r_prime, nu=self.nu, eta=self.eta, Lambda=self.Lambda)
        if not np.all(np.isfinite(x)):  # clipping would carry a NaN through (np.maximum keeps it)
            raise ConfigError(f"eq. (4) is not finite in double precision at this state for r' = "
                              f"{np.asarray(r_prime).tolist()} [m/s]: nothing to clip", name="r_prime",
                              value=np.asarray(r_prime).tolist())
        lb, ub, infeasible = self.box(q, qdot_prev)
        if infeasible:
            self.events["infeasible_steps"] += 1
            self.events["relaxed_steps"] += 1
            lb, ub = self.limits.relaxed_box(q, qdot_prev, self.dt)  # type: ignore[arg-type]
        if lb is not None:
            x = np.minimum(np.maximum(x, lb), ub)  # type: ignore[arg-type]
        self.last_info = {"bound_violation": bound_violation(x, lb, ub), "box_relaxed": float(infeasible)}
        return x


def make_law(formulation: Formulation, n_q: int, *, robot: Any = None, **kw: Any) -> Law:
    """Build the law a formulation names: closed form, ``"qp"`` (the QP layer, options ``solver=``,
    ``settings=``, ``warm_start=``, ``fallback=``) or ``"clipped"`` (eq. (4) clipped to the limits).

    Args:
        robot: the robot model, for limits that read the URDF.
    """
    if formulation.law.startswith("acc_"):
        raise ConfigError(f"formulation {formulation.name!r} is acceleration-level (law {formulation.law!r}): run "
                          "it with wdcmm_qp.simulate_acceleration", name="law", value=formulation.law)
    if formulation.law == "qp":
        from .qp import make_qp_law  # the QP layer; imported lazily (it is the heavier part)

        return make_qp_law(formulation, n_q, robot=robot, **kw)
    if formulation.law == "mpc":
        raise ConfigError(f"formulation {formulation.name!r} is predictive (law 'mpc'): run it with wdcmm_qp.simulate "
                          "or wdcmm_qp.PredictiveController", name="law", value=formulation.law)
    if formulation.law == "clipped":
        if kw:
            raise ConfigError(f"options {sorted(kw)} apply only to QP formulations", name="options",
                              value=sorted(kw))
        return ClippedLaw(formulation, n_q, robot=robot)
    if kw:
        raise ConfigError(f"options {sorted(kw)} apply only to QP formulations, not law "
                          f"{formulation.law!r}", name="options", value=sorted(kw))
    return ClosedFormLaw(formulation, n_q)


__all__ = ["ClippedLaw", "ClosedFormLaw", "Law", "make_law", "null_space_projector", "wdcmm_velocity"]
