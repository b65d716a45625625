"""The QP whose unconstrained minimizer is paper eq. (4) (derivation: formulations/qp_derivation.md).

With ``A = [J; eta Lambda]``, ``b = [r'; 0]``, ``N_J = I - J^+ J`` and ``N_A = I - A^+ A``::

    minimize   1/2 x^T H x + f^T x       over x = qdot [rad/s]
    H = A^T A + N_A          = J^T J + eta^2 Lambda^2 + N_A
    f = -A^T b - H (nu N_J xi) = -J^T r' - nu H N_J xi
    subject to lb <= x <= ub  (optional limits, see limits.py)

The unconstrained minimizer is ``x* = A^+ b + nu N_J xi``, i.e. eq. (4) exactly, for eta > 0 and for
eta = 0 (Scheme 1; then H = J^T J + N_J, positive definite although J^T J is singular). N_A is
zero when A has full column rank (eta > 0 and the columns of J that Lambda does not damp are
independent), so it is only formed when needed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError


def bound_violation(x: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None) -> float:
    """max(lb - x, x - ub, 0) over all entries (a side that is None is absent) [rad/s]."""
    v = 0.0
    if lb is not None:
        v = max(v, float(np.max(lb - x)))
    if ub is not None:
        v = max(v, float(np.max(x - ub)))
    return v


@dataclass
class QPProblem:
    """``min 1/2 x^T P x + q^T x  s.t.  lb <= x <= ub`` (box constraints only).

    Attributes:
        P: (n, n) symmetric positive definite cost matrix.
        q: (n,) cost vector.
        lb, ub: (n,) bounds [rad/s]; +-inf where absent (sanitised per backend).
        reference: the unconstrained minimizer (paper eq. (4)), if computed.
        meta: what built it (which limits were active, ...).
    """

    P: np.ndarray
    q: np.ndarray
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    reference: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.q.shape[0])

    @property
    def has_bounds(self) -> bool:
        return self.lb is not None or self.ub is not None

    def objective(self, x: np.ndarray) -> float:
        return float(0.5 * x @ self.P @ x + self.q @ x)

    def bound_violation(self, x: np.ndarray) -> float:
        """max(lb - x, x - ub, 0) over all entries [rad/s]."""
        return bound_violation(x, self.lb, self.ub)

    def check_bounds(self) -> None:
        """Raise ConfigError on NaN bounds or lb > ub (an infeasible box)."""
        for name, b in (("lb", self.lb), ("ub", self.ub)):
            if b is not None and np.any(np.isnan(b)):
                raise ConfigError(f"QP bound {name} contains NaN: {b}", name=name, value=b)
        if self.lb is not None and self.ub is not None and np.any(self.lb > self.ub):
            i = int(np.argmax(self.lb - self.ub))
            raise ConfigError(f"infeasible bounds: lb[{i}] = {self.lb[i]:.6g} > ub[{i}] = {self.ub[i]:.6g}",
                              name="lb", value=(float(self.lb[i]), float(self.ub[i])))

    def kkt_residual(self, x: np.ndarray) -> float:
        """Stationarity residual of the box-constrained QP at x, with the multipliers that the
        bounds can supply (inf-norm) [same units as q]."""
        g = self.P @ x + self.q
        r = g.copy()
        tol = 1e-9 * (1 + np.abs(x))
        at_lb = (x <= self.lb + tol) if self.lb is not None else np.zeros(self.n, bool)
        at_ub = (x >= self.ub - tol) if self.ub is not None else np.zeros(self.n, bool)
        # at a lower bound optimality needs g >= 0, at an upper bound g <= 0; both: any g
        r[at_lb] = np.minimum(g[at_lb], 0.0)
        r[at_ub] = np.maximum(g[at_ub], 0.0)
        r[at_lb & at_ub] = 0.0
        return float(np.max(np.abs(r)))

    def to_qpsolvers(self) -> Any:
        """The same problem as a ``qpsolvers.Problem`` (infinite bounds kept; qpsolvers sanitises)."""
        import qpsolvers

        return qpsolvers.Problem(self.P, self.q, lb=self.lb, ub=self.ub)


def _independent_columns(M: np.ndarray, rtol: float = 1e-10) -> bool:
    """Whether the columns of M are linearly independent (Gram determinant test, no SVD)."""
    G = M.T @ M
    scale = float(np.prod(np.diag(G)))
    return scale > 0.0 and float(np.linalg.det(G)) > rtol * scale


def wdcmm_qp_matrices(J: np.ndarray, xi: np.ndarray, r_prime: np.ndarray, *, nu: float, eta: float,
                      Lambda: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """H and f of the module docstring (paper eq. (4) as a QP).

    Args:
        J: (m, 2+n) integrated Jacobian [m/rad]; full row rank (w > 0).
        xi: (2+n,) manipulability gradient dw/dq.
        r_prime: (m,) commanded task velocity [m/s].
        nu: null-space gain [-]. eta: damping coefficient [-]. Lambda: (2+n,) diag of Lambda.
    """
    nq = J.shape[1]
    JJt = J @ J.T
    # N_J = I - J^T (J J^T)^{-1} J (J has full row rank away from singularities)
    JtJJti = np.linalg.solve(JJt, J).T
    N_J = np.eye(nq) - JtJJti @ J
    H = J.T @ J
    if eta > 0.0:
        H = H + np.diag((eta * Lambda) ** 2)
        free = Lambda == 0.0
        if np.any(free) and not _independent_columns(J[:, free]):
            A = np.vstack([J, eta * np.diag(Lambda)])
            H = H + (np.eye(nq) - np.linalg.pinv(A) @ A)
    else:
        H = H + N_J
    H = 0.5 * (H + H.T)
    f = -(J.T @ r_prime) - nu * (H @ (N_J @ xi))
    return H, f


def build_wdcmm_qp(J: np.ndarray, xi: np.ndarray, r_prime: np.ndarray, *, nu: float, eta: float,
                   Lambda: np.ndarray, lb: np.ndarray | None = None, ub: np.ndarray | None = None,
                   with_reference: bool = False, meta: dict[str, Any] | None = None) -> QPProblem:
    """Build the (optionally bounded) QP of paper eq. (4); see :func:`wdcmm_qp_matrices`.

    Args:
        lb, ub: bounds on qdot [rad/s] (None: unbounded).
        with_reference: also store the unconstrained minimizer H^{-1}(-f) (= eq. (4)).
    """
    H, f = wdcmm_qp_matrices(J, xi, r_prime, nu=nu, eta=eta, Lambda=Lambda)
    prob = QPProblem(H, f, lb, ub, meta=dict(meta or {}))
    if with_reference:
        prob.reference = np.linalg.solve(H, -f)
    return prob
