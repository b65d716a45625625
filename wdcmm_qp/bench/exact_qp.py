"""Exact solution of a general QP in rational arithmetic, certified by its KKT conditions.

For ``min 1/2 x^T H x + f^T x  s.t.  lb <= x <= ub,  lc <= C x <= uc`` (H positive semidefinite,
float data taken as the exact rationals they are), :func:`exact_qp` solves the equality-
constrained KKT system of a working set W with ``fractions.Fraction``::

    H x + f + sum_{k in W} y_k a_k = 0,   a_k^T x = b_k (k in W)

(a_k = e_i for a bound, C_i^T for a row; the bounds in W fix their coordinates, so only the free
coordinates and the row multipliers are unknowns) and accepts W only when the KKT conditions hold
exactly: every constraint satisfied, ``y_k >= 0`` at an upper side, ``<= 0`` at a lower side
(free on an equality). For a convex QP that is a proof of optimality; the point is unique when
H is positive definite on the null space of the active constraints (else the optimal value
still is). W starts from a float guess (quadprog, on H slightly regularised if H is singular)
and is corrected one constraint at a time (drop the worst wrong-signed multiplier, else add the
most violated side) until it is accepted. The result is rounded once, to float64.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ..qp.problem import QPProblem

F = Fraction


@dataclass
class ExactQP:
    """An exact, KKT-certified solution (rounded to float64 at the end).

    Attributes:
        x: (n,) the minimizer. objective: the optimal value.
        dual_box, dual_rows: multipliers in the sign convention of :mod:`wdcmm_qp.qp.certificate`.
        active: the accepted working set, ``{k: side}`` with k < n a bound, k >= n row k - n,
            side "lo", "up" or "eq".
        iterations: working-set corrections after the guess.
    """

    x: np.ndarray
    objective: float
    dual_box: np.ndarray
    dual_rows: np.ndarray
    active: dict[int, str]
    iterations: int


def _solve(A: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    """Gaussian elimination with exact pivots; ValueError if A is singular."""
    m = len(b)
    M = [list(A[i]) + [b[i]] for i in range(m)]
    for c in range(m):
        piv = next((r for r in range(c, m) if M[r][c] != 0), None)
        if piv is None:
            raise ValueError("singular KKT system (dependent active constraints, or H singular on their null space)")
        M[c], M[piv] = M[piv], M[c]
        for r in range(c + 1, m):
            if M[r][c]:
                t = M[r][c] / M[c][c]
                M[r] = [a - t * p for a, p in zip(M[r], M[c], strict=True)]
    x = [F(0)] * m
    for r in range(m - 1, -1, -1):
        x[r] = (M[r][m] - sum(M[r][j] * x[j] for j in range(r + 1, m))) / M[r][r]
    return x


class _Exact:
    """The problem's data as Fractions (None for an infinite bound)."""

    def __init__(self, p: QPProblem) -> None:
        n, m = p.n, p.m
        self.n, self.m = n, m
        self.H = [[F(float(v)) for v in row] for row in p.H]
        self.f = [F(float(v)) for v in p.f]
        self.C = [[F(float(v)) for v in row] for row in p.C] if m else []  # type: ignore[union-attr]
        lb = p.lb if p.lb is not None else np.full(n, -np.inf)
        ub = p.ub if p.ub is not None else np.full(n, np.inf)
        lc, uc = p.row_bounds()
        self.lo = [F(float(v)) if math.isfinite(v) else None for v in np.concatenate([lb, lc])]
        self.up = [F(float(v)) if math.isfinite(v) else None for v in np.concatenate([ub, uc])]

    def value(self, k: int, x: list[Fraction]) -> Fraction:
        return x[k] if k < self.n else sum((c * v for c, v in zip(self.C[k - self.n], x, strict=True)), F(0))

    def kkt(self, W: dict[int, str]) -> tuple[list[Fraction], dict[int, Fraction]]:
        """x and the multipliers of the working set W."""
        n = self.n
        xB: dict[int, Fraction] = {}
        for k, s in W.items():
            if k < n:
                v = self.up[k] if s == "up" else self.lo[k]
                assert v is not None  # a side in the working set is a finite bound
                xB[k] = v
        rows = [k for k in W if k >= n]
        free = [i for i in range(n) if i not in xB]
        H, f, C = self.H, self.f, self.C
        size = len(free) + len(rows)
        A = [[F(0)] * size for _ in range(size)]
        rhs = [F(0)] * size
        for a, i in enumerate(free):  # stationarity of the free coordinates
            for b, j in enumerate(free):
                A[a][b] = H[i][j]
            for b, k in enumerate(rows):
                A[a][len(free) + b] = C[k - n][i]
            rhs[a] = -(f[i] + sum((H[i][j] * v for j, v in xB.items()), F(0)))
        for a, k in enumerate(rows):  # the active rows hold with equality
            r = len(free) + a
            for b, i in enumerate(free):
                A[r][b] = C[k - n][i]
            bound = self.up[k] if W[k] == "up" else self.lo[k]
            rhs[r] = bound - sum((C[k - n][j] * v for j, v in xB.items()), F(0))  # type: ignore[operator]
        sol = _solve(A, rhs) if size else []
        x = [F(0)] * n
        for i, v in xB.items():
            x[i] = v
        for a, i in enumerate(free):
            x[i] = sol[a]
        y = {k: sol[len(free) + b] for b, k in enumerate(rows)}
        g = [f[i] + sum((H[i][j] * x[j] for j in range(n)), F(0)) + sum((C[k - n][i] * y[k] for k in rows), F(0))
             for i in range(n)]
        for i in xB:
            y[i] = -g[i]
        return x, y


def _guess(p: QPProblem) -> np.ndarray:
    """A float solution for the first working set (quadprog; H + delta I if H is singular)."""
    import quadprog

    n = p.n
    lc, uc = p.row_bounds()
    lb = p.lb if p.lb is not None else np.full(n, -np.inf)
    ub = p.ub if p.ub is not None else np.full(n, np.inf)
    eq = lc == uc
    G = np.eye(n)
    A = np.vstack([G, p.C]) if p.m else G  # type: ignore[list-item]
    lo, up = np.concatenate([lb, lc]), np.concatenate([ub, uc])
    eq_all = np.concatenate([lb == ub, eq])
    rows_eq = A[eq_all]
    keep_lo = ~eq_all & np.isfinite(lo)
    keep_up = ~eq_all & np.isfinite(up)
    Cq = np.vstack([rows_eq, A[keep_lo], -A[keep_up]]).T  # quadprog: Cq^T x >= bq, first meq equalities
    bq = np.concatenate([lo[eq_all], lo[keep_lo], -up[keep_up]])
    H = 0.5 * (p.H + p.H.T)
    for delta in (0.0, 1e-10, 1e-7):
        try:
            Hd = H + delta * max(1.0, float(np.max(np.abs(H)))) * np.eye(n)
            return np.asarray(quadprog.solve_qp(Hd, -p.f, Cq, bq, int(rows_eq.shape[0]))[0], dtype=float)
        except ValueError:
            continue
    return np.zeros(n)


def exact_qp(p: QPProblem, *, guess: np.ndarray | None = None, max_iter: int = 60, tol: float = 1e-7) -> ExactQP:
    """The exact minimizer of p (see the module docstring).

    Args:
        guess: a float point to take the first working set from (default: :func:`_guess`).
        tol: relative activity tolerance for that first working set.

    Raises:
        ValueError: no working set was accepted within max_iter corrections (e.g. an infeasible
            problem), or a KKT system was singular.
    """
    e = _Exact(p)
    n, m = e.n, e.m
    x0 = _guess(p) if guess is None else np.asarray(guess, dtype=float)
    v0 = np.concatenate([x0, p.C @ x0]) if m else x0  # type: ignore[operator]
    W: dict[int, str] = {}
    for k in range(n + m):
        lo, up = e.lo[k], e.up[k]
        t = tol * (1.0 + abs(v0[k]))
        if lo is not None and lo == up:
            W[k] = "eq"
        elif lo is not None and v0[k] <= float(lo) + t:
            W[k] = "lo"
        elif up is not None and v0[k] >= float(up) - t:
            W[k] = "up"
    for it in range(max_iter + 1):
        x, y = e.kkt(W)
        wrong = [(abs(y[k]), k) for k, s in W.items() if (s == "lo" and y[k] > 0) or (s == "up" and y[k] < 0)]
        if wrong:
            del W[max(wrong)[1]]
            continue
        worst: tuple[Fraction, int, str] | None = None
        for k in range(n + m):
            if k in W:
                continue
            v = e.value(k, x)
            for side, gap in (("lo", None if e.lo[k] is None else e.lo[k] - v),  # type: ignore[operator]
                              ("up", None if e.up[k] is None else v - e.up[k])):  # type: ignore[operator]
                if gap is not None and gap > 0 and (worst is None or gap > worst[0]):
                    worst = (gap, k, side)
        if worst is None:
            obj = sum((F(1, 2) * x[i] * e.H[i][j] * x[j] for i in range(n) for j in range(n)), F(0))
            obj += sum((e.f[i] * x[i] for i in range(n)), F(0))
            dual = [float(y.get(k, 0)) for k in range(n + m)]
            return ExactQP(np.array([float(v) for v in x]), float(obj), np.array(dual[:n]), np.array(dual[n:]),
                           dict(W), it)
        W[worst[1]] = worst[2]
    raise ValueError(f"exact QP reference: no KKT working set accepted after {max_iter} corrections")
