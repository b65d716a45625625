"""The QP problem type every backend takes.

:class:`QPProblem` is ``min 1/2 x^T H x + f^T x  s.t.  lb <= x <= ub,  lc <= C x <= uc`` (rows with
``lc == uc`` are equalities); :meth:`QPProblem.check` validates it and :meth:`QPProblem.certificate`
measures how optimal a point is, independently of any solver (:mod:`.certificate`). The QPs of
paper eq. (4) are built in :mod:`.eq4` and :mod:`.priority`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError

if TYPE_CHECKING:
    from .certificate import Certificate


def bound_violation(x: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None) -> float:
    """max(lb - x, x - ub, 0) over all entries (a side that is None is absent) [rad/s]."""
    v = 0.0
    if lb is not None:
        v = max(v, float(np.max(lb - x)))
    if ub is not None:
        v = max(v, float(np.max(x - ub)))
    return v


def _vector(v: Any) -> np.ndarray | None:
    return None if v is None else np.asarray(v, dtype=np.float64)


@dataclass
class QPProblem:
    """``min 1/2 x^T H x + f^T x  s.t.  lb <= x <= ub,  lc <= C x <= uc``.

    Attributes:
        H: (n, n) symmetric positive (semi-)definite cost matrix. A semidefinite H is only for
            the backends whose ``supports_semidefinite`` is True.
        f: (n,) cost vector.
        lb, ub: (n,) bounds on x [rad/s]; +-inf (or None for a whole side) where absent
            (sanitised per backend).
        reference: the unconstrained minimizer (paper eq. (4)), if computed.
        meta: what built it (which limits were active, ...).
        C: (m, n) matrix of general constraint rows (keyword only; None: no rows).
        lc, uc: (m,) bounds on ``C x``; row i is an equality where ``lc[i] == uc[i]``; +-inf (or
            None for a whole side) where absent.

    ``P`` and ``q`` are deprecated read-only aliases of ``H`` and ``f``.
    """

    H: np.ndarray
    f: np.ndarray
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    reference: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    C: np.ndarray | None = field(default=None, kw_only=True)
    lc: np.ndarray | None = field(default=None, kw_only=True)
    uc: np.ndarray | None = field(default=None, kw_only=True)

    def __post_init__(self) -> None:
        self.H = np.asarray(self.H, dtype=np.float64)
        self.f = np.asarray(self.f, dtype=np.float64)
        self.lb, self.ub = _vector(self.lb), _vector(self.ub)
        self.C, self.lc, self.uc = _vector(self.C), _vector(self.lc), _vector(self.uc)

    @property
    def P(self) -> np.ndarray:
        """Deprecated alias of :attr:`H`."""
        warnings.warn("QPProblem.P is deprecated, use QPProblem.H", DeprecationWarning, stacklevel=2)
        return self.H

    @property
    def q(self) -> np.ndarray:
        """Deprecated alias of :attr:`f`."""
        warnings.warn("QPProblem.q is deprecated, use QPProblem.f", DeprecationWarning, stacklevel=2)
        return self.f

    @property
    def n(self) -> int:
        return int(self.f.shape[0])

    @property
    def m(self) -> int:
        """Number of general constraint rows."""
        return 0 if self.C is None else int(self.C.shape[0])

    @property
    def has_bounds(self) -> bool:
        return self.lb is not None or self.ub is not None

    def row_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lc, uc) as full (m,) arrays, -inf / +inf for an absent side."""
        m = self.m
        lc = np.full(m, -np.inf) if self.lc is None else self.lc
        uc = np.full(m, np.inf) if self.uc is None else self.uc
        return lc, uc

    def equality_rows(self) -> np.ndarray:
        """(m,) bool: the rows with ``lc == uc``."""
        lc, uc = self.row_bounds()
        return np.asarray(lc == uc)

    def objective(self, x: np.ndarray) -> float:
        return float(0.5 * x @ self.H @ x + self.f @ x)

    def bound_violation(self, x: np.ndarray) -> float:
        """Largest violation of a bound or of a C row at x, absolute (0 when feasible) [rad/s,
        resp. the unit of C x]."""
        v = bound_violation(x, self.lb, self.ub)
        if self.m:
            r = self.C @ x  # type: ignore[operator]
            v = max(v, bound_violation(r, self.lc, self.uc))
        return v

    def check(self) -> None:
        """Raise ConfigError naming the first bad value: a wrong shape, a NaN or inf in H, f or
        C, an asymmetric H, a NaN bound, lb = +inf or ub = -inf (likewise lc, uc), lb > ub or
        lc > uc. Call it before handing the problem to a backend."""
        from .validate import problem_defect

        bad = problem_defect(self)
        if bad is not None:
            raise ConfigError(bad[0], name=bad[1], value=bad[2])

    def check_bounds(self) -> None:
        """Alias of :meth:`check` (kept for callers of the box-only version)."""
        self.check()

    def certificate(self, x: np.ndarray, *, active_tol: float = 1e-9) -> Certificate:
        """Solver-independent optimality measures of x (:func:`.certificate.certificate`)."""
        from .certificate import certificate

        return certificate(self, x, active_tol=active_tol)

    def kkt_residual(self, x: np.ndarray) -> float:
        """Stationarity residual at x, inf-norm, with the multipliers that the bounds and rows
        active at x (within 1e-9 relative) can supply [unit of f]."""
        return self.certificate(x).stationarity

    def qpsolvers_rows(self, *, big: float = np.inf) -> tuple[np.ndarray | None, np.ndarray | None,
                                                             np.ndarray | None, np.ndarray | None]:
        """The C rows in qpsolvers' form ``(G, h, A, b)``: ``G x <= h`` holds every present side
        of the inequality rows (``C_i x <= uc_i`` and ``-C_i x <= -lc_i``; a side counts as
        absent when ``|bound| >= big``), ``A x = b`` the equality rows; None where empty."""
        if not self.m:
            return None, None, None, None
        C = self.C
        lc, uc = self.row_bounds()
        eq = lc == uc
        up = ~eq & (np.abs(uc) < big)
        lo = ~eq & (np.abs(lc) < big)
        h = np.concatenate([uc[up], -lc[lo]])
        G = np.vstack([C[up], -C[lo]]) if h.size else None  # type: ignore[index]
        b = lc[eq]
        A = C[eq] if b.size else None  # type: ignore[index]
        return G, (h if h.size else None), A, (b if b.size else None)

    def to_qpsolvers(self) -> Any:
        """The same problem as a ``qpsolvers.Problem`` (infinite box bounds kept, qpsolvers
        sanitises them; the rows as in :meth:`qpsolvers_rows`)."""
        import qpsolvers

        G, h, A, b = self.qpsolvers_rows()
        return qpsolvers.Problem(self.H, self.f, G, h, A, b, lb=self.lb, ub=self.ub)
