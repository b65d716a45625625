"""Paper eq. (4) as a QP that stays exact for every eta >= 0 and every J (derivation:
``formulations/qp_derivation.md``).

The QP ``min 1/2 (x - x4)^T M (x - x4)`` over the limits' box has eq. (4), ``x4``, as its
unconstrained minimizer for every symmetric positive definite metric M. Two choices make it exact
where the textbook form ``H = J^T J + eta^2 Lambda^2 (+ N_A)``, ``f = -J^T r' - nu H N_J xi`` is not:

* **Deviation form.** The decision variable is ``d = x - x4``, with ``x4`` from the stable closed
  form (:mod:`wdcmm_qp.resolution`); the QP is ``min 1/2 d^T M d`` over ``lb - x4 <= d <= ub - x4``.
  With no active bound its solution is d = 0 exactly, whatever the conditioning of M.
* **A floored metric.** ``M = J^T J + max(eta, eta_floor)^2 Lambda^2 + N_A`` for eta > 0 and
  ``M = J^T J (singular values floored at eta_floor) + N_J`` for eta = 0, its eigenvalues then
  floored at ``eta_floor^2 max(1, lambda_max)`` (which acts only where the undamped columns of J are
  nearly dependent), so ``cond(M) <= 1 / eta_floor^2`` (1e8 for the default ``eta_floor = 1e-4``) and a
  Cholesky-based solver keeps 8 digits in a constrained step. For eta >= eta_floor and a J that is
  not nearly singular, M is the textbook H, so constrained steps are today's H-metric projection of
  eq. (4); for eta < eta_floor the constrained step is that of eta_floor, which differs from the
  eta-weighted one by O(eta_floor^2) (both are within O(eta^2) of the eta -> 0+ limit). Where the
  eigenvalue floor acts (the undamped columns of J nearly dependent: the end effector near the
  wheel-axle line) a constrained step can differ from eq. (4)'s box optimum by much more (measured:
  up to several rad/s within 3 cm of that line); :mod:`.eq4_certificate` marks such a step
  ``regularised`` with its distance, and does not certify it.

:func:`build_wdcmm_qp` also gives the textbook form in x (``f = -M x4``, same minimizer), which
the solver benchmark uses to stress solvers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import SolverError
from ..resolution import RCOND, wdcmm_velocity
from .problem import QPProblem

#: Smallest damping weight (and singular value of J) the metric uses [-].
ETA_FLOOR = 1e-4


def metric(J: np.ndarray, *, eta: float, Lambda: np.ndarray, eta_floor: float = ETA_FLOOR) -> np.ndarray:
    """The QP metric M of the module docstring, (2+n, 2+n), symmetric positive definite."""
    nq = J.shape[1]
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    k = int(np.sum(s > RCOND * s[0])) if s[0] > 0 else 0
    V = Vt[:k]
    if eta > 0.0 and np.any(Lambda > 0.0):
        M = J.T @ J + np.diag((max(eta, eta_floor) * Lambda) ** 2)
        free = Lambda == 0.0
        if np.any(free):
            # N_A = I - A^+ A is nonzero only when the undamped columns of J are dependent
            sf = np.linalg.svd(J[:, free], compute_uv=False)
            if free.sum() > J.shape[0] or sf[-1] <= 1e-8 * max(sf[0], 1.0):
                A = np.vstack([J, max(eta, eta_floor) * np.diag(Lambda)])
                _, sa, Vat = np.linalg.svd(A, full_matrices=False)
                Va = Vat[:int(np.sum(sa > RCOND * sa[0]))]
                M = M + np.eye(nq) - Va.T @ Va
    else:
        # Scheme 1 (A = [J; 0]): M = J^T J + N_J, the kept singular values floored
        sk = np.maximum(s[:k], eta_floor)
        M = (V.T * sk**2) @ V + np.eye(nq) - V.T @ V
    M = 0.5 * (M + M.T)
    if not np.all(np.isfinite(M)):  # (eta Lambda)^2 overflows past eta ~ 1e154
        raise SolverError(f"the metric of eq. (4) is not finite at eta = {eta:g} (its square overflows)")
    lam = np.linalg.eigvalsh(M)
    floor = eta_floor**2 * max(1.0, float(lam[-1]))
    if lam[0] < floor:  # nearly dependent undamped columns: floor the spectrum, cond(M) <= 1/eta_floor^2
        lam, Q = np.linalg.eigh(M)
        M = (Q * np.maximum(lam, floor)) @ Q.T
        M = 0.5 * (M + M.T)
    return M


@dataclass
class WdcmmQP:
    """One control step of paper eq. (4) as a QP in deviation form.

    Attributes:
        problem: ``min 1/2 d^T M d`` over the shifted box, in ``d = x - x4`` [rad/s].
        x4: eq. (4), the unconstrained solution (2+n,) [rad/s].
        M: the metric (2+n, 2+n).
        lb, ub: the box on x = qdot [rad/s] (None: unbounded).
    """

    problem: QPProblem
    x4: np.ndarray
    M: np.ndarray
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def qdot(self, d: np.ndarray) -> np.ndarray:
        """x = x4 + d, projected into the box (the project's promise: no bound is exceeded)."""
        x = self.x4 + d
        if self.lb is not None:
            x = np.maximum(x, self.lb)
        if self.ub is not None:
            x = np.minimum(x, self.ub)
        return x


def build_wdcmm_step(J: np.ndarray, xi: np.ndarray, r_prime: np.ndarray, *, nu: float, eta: float,
                     Lambda: np.ndarray, lb: np.ndarray | None = None, ub: np.ndarray | None = None,
                     eta_floor: float = ETA_FLOOR, meta: dict[str, Any] | None = None) -> WdcmmQP:
    """The deviation-form QP of one control step (module docstring).

    Args:
        J: (3, 2+n) integrated Jacobian [m/rad], any rank. xi: (2+n,) dw/dq.
        r_prime: (3,) commanded task velocity [m/s].
        nu: null-space gain [-]. eta: damping [-]. Lambda: (2+n,) diag of Lambda.
        lb, ub: box on qdot [rad/s] (None: unbounded).
        eta_floor: smallest damping weight of the metric [-].
    """
    x4 = wdcmm_velocity(J, xi, r_prime, nu=nu, eta=eta, Lambda=Lambda)
    M = metric(J, eta=eta, Lambda=Lambda, eta_floor=eta_floor)
    info = {"nu": nu, "eta": eta, "form": "deviation", **(meta or {})}
    prob = QPProblem(M, np.zeros_like(x4), None if lb is None else lb - x4, None if ub is None else ub - x4,
                     reference=np.zeros_like(x4), meta=info)
    return WdcmmQP(prob, x4, M, lb, ub, meta=info)


def build_wdcmm_qp(J: np.ndarray, xi: np.ndarray, r_prime: np.ndarray, *, nu: float, eta: float,
                   Lambda: np.ndarray, lb: np.ndarray | None = None, ub: np.ndarray | None = None,
                   with_reference: bool = False, eta_floor: float = ETA_FLOOR,
                   meta: dict[str, Any] | None = None) -> QPProblem:
    """Eq. (4) as a QP in x = qdot (textbook form): ``min 1/2 x^T M x - (M x4)^T x`` over the box.

    Its unconstrained minimizer is eq. (4) for every eta >= 0; a solver meets it only to about
    ``cond(M) eps`` (the deviation form, :func:`build_wdcmm_step`, meets it exactly).

    Args:
        with_reference: store eq. (4) (the unconstrained minimizer) as ``reference``.
    """
    step = build_wdcmm_step(J, xi, r_prime, nu=nu, eta=eta, Lambda=Lambda, eta_floor=eta_floor)
    info = {"nu": nu, "eta": eta, "form": "textbook", **(meta or {})}
    return QPProblem(step.M, -(step.M @ step.x4), lb, ub, reference=step.x4 if with_reference else None,
                     meta=info)


def wdcmm_qp_matrices(J: np.ndarray, xi: np.ndarray, r_prime: np.ndarray, *, nu: float, eta: float,
                      Lambda: np.ndarray, eta_floor: float = ETA_FLOOR) -> tuple[np.ndarray, np.ndarray]:
    """(M, f) of the textbook form of :func:`build_wdcmm_qp`."""
    step = build_wdcmm_step(J, xi, r_prime, nu=nu, eta=eta, Lambda=Lambda, eta_floor=eta_floor)
    return step.M, -(step.M @ step.x4)
