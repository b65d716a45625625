"""A solver-independent optimality certificate of a point x for a :class:`~.problem.QPProblem`.

The project never trusts the duals a solver reports. For the QP
``min 1/2 x^T H x + f^T x  s.t.  lb <= x <= ub,  lc <= C x <= uc`` the KKT conditions are

    H x + f + y_box + C^T y_rows = 0,   y >= 0 at an active upper side, y <= 0 at an active lower
    side, y free on an equality (lb = ub, lc = uc), y = 0 on an inactive constraint,

and the certificate computes its own multipliers from x alone: every constraint side whose slack
is at most ``active_tol * (1 + |value|)`` (value: x_i, resp. (C x)_i) is a candidate, an equality
always is, and the nonnegative multipliers of the candidate sides minimise
``||H x + f + sum_s mu_s a_s||_2`` (``scipy.optimize.nnls``; a_s = +-e_i, +-C_i^T; a free
multiplier is a pair of sides). Without candidate rows the problem separates per coordinate and
is solved in closed form. Reported:

* ``primal``: the largest violation of a bound or row, absolute;
* ``stationarity``: ``||H x + f + y_box + C^T y_rows||_inf`` with those multipliers [unit of f];
* ``complementarity``: the largest ``mu_s * slack_s`` over the inequality sides used;
* ``scale``: ``max(1, ||H||_inf ||x||_inf, ||f||_inf)``, for relative tests.

A point that is optimal to within delta gives ``stationarity ~ ||H|| delta`` only if its nearly
active sides are candidates, so pass an ``active_tol`` at least the solver's tolerance; a
constraint wrongly taken as active shows up in ``complementarity``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import nnls

if TYPE_CHECKING:
    from .problem import QPProblem


@dataclass(slots=True)
class Certificate:
    """Optimality measures of a point (see the module docstring).

    Attributes:
        primal: max violation of the bounds and C rows, absolute (0 if feasible).
        stationarity: inf-norm of the Lagrangian gradient with the project's multipliers [unit of f].
        complementarity: max multiplier * slack over the inequality sides used [unit of f * x].
        scale: max(1, ||H||_inf ||x||_inf, ||f||_inf) [unit of f].
        x_norm: max(1, ||x||_inf).
        dual_box: (n,) multipliers of the bounds (> 0 at an upper, < 0 at a lower bound).
        dual_rows: (m,) multipliers of the C rows (same sign convention).
    """

    primal: float
    stationarity: float
    complementarity: float
    scale: float
    x_norm: float
    dual_box: np.ndarray
    dual_rows: np.ndarray

    @property
    def rel_stationarity(self) -> float:
        return self.stationarity / self.scale

    @property
    def rel_complementarity(self) -> float:
        return self.complementarity / (self.scale * self.x_norm)

    def optimal(self, *, rtol: float = 1e-9, primal_tol: float = 1e-9) -> bool:
        """primal <= primal_tol and the relative stationarity and complementarity <= rtol."""
        return bool(self.primal <= primal_tol and self.rel_stationarity <= rtol and self.rel_complementarity <= rtol)


def _bounds(v: np.ndarray | None, k: int, fill: float) -> list[float]:
    return [fill] * k if v is None else v.tolist()


def certificate(p: QPProblem, x: np.ndarray, *, active_tol: float = 1e-9) -> Certificate:
    """The certificate of x for p; see the module docstring.

    The per-constraint work is a loop over Python floats: for n + m ~ 10..20 constraints that is
    ~3x faster than the ~40 small numpy calls of the vectorised form (benchmarks/qp_rows.py).

    Args:
        x: (n,) the point.
        active_tol: relative activity tolerance (a side is a candidate when its slack is at
            most ``active_tol * (1 + |value|)``); use at least the solver's tolerance.
    """
    x = np.asarray(x, dtype=np.float64)
    H, f, C = p.H, p.f, p.C
    n = f.shape[0]
    m = 0 if C is None else C.shape[0]
    g = H @ x + f
    xs = x.tolist()
    vals = xs + (C @ x).tolist() if m else xs  # type: ignore[operator]
    lo = _bounds(p.lb, n, -math.inf) + (_bounds(p.lc, m, -math.inf) if m else [])
    up = _bounds(p.ub, n, math.inf) + (_bounds(p.uc, m, math.inf) if m else [])
    primal = 0.0
    # candidate sides: (constraint k, sign -1 lower / +1 upper, slack charged by complementarity)
    cand: list[tuple[int, float, float]] = []
    for k in range(n + m):
        v, lk, uk = vals[k], lo[k], up[k]
        s_lo, s_up = v - lk, uk - v
        primal = max(primal, -s_lo, -s_up)
        tol = active_tol * (1.0 + abs(v))
        if lk == uk:  # an equality: both sides, free sign, nothing charged
            cand += [(k, -1.0, 0.0), (k, 1.0, 0.0)]
            continue
        if s_lo <= tol:
            cand.append((k, -1.0, max(s_lo, 0.0)))
        if s_up <= tol:
            cand.append((k, 1.0, max(s_up, 0.0)))
    x_norm = max(1.0, max(map(abs, xs))) if n else 1.0
    h_inf = float(np.abs(H).sum(axis=1).max()) if n else 0.0
    scale = max(1.0, h_inf * x_norm, max(map(abs, f.tolist()), default=0.0))
    y = [0.0] * (n + m)
    comp = 0.0
    if all(k < n for k, _, _ in cand):
        # bounds only: separable, mu = max(-sign g_k, 0) (mu_lo = max(g, 0), mu_up = max(-g, 0))
        gl = g.tolist()
        for k, sign, charged in cand:
            mu = max(-sign * gl[k], 0.0)
            y[k] += sign * mu
            comp = max(comp, mu * charged)
        stat = max(abs(gk + yk) for gk, yk in zip(gl, y, strict=False)) if n else 0.0
        return Certificate(primal, stat, comp, scale, x_norm, np.array(y), np.zeros(m))
    # the general case: nonnegative least squares over the candidate sides
    colsT = np.zeros((len(cand), n))  # row j: the column a_s of side j, times its sign
    assert C is not None  # a row side is a candidate
    rowsC = (C, -C)
    for j, (k, sign, _) in enumerate(cand):
        if k < n:
            colsT[j, k] = sign
        else:
            colsT[j] = rowsC[sign < 0][k - n]
    cols = colsT.T
    try:
        mu, _ = nnls(cols, -g, maxiter=50 * len(cand) + 10)
    except RuntimeError:  # no convergence: certify nothing rather than guess
        mu = np.zeros(len(cand))
    stat = float(np.abs(g + cols @ mu).max())
    for (k, sign, charged), mk in zip(cand, mu.tolist(), strict=True):
        y[k] += sign * mk
        comp = max(comp, mk * charged)
    return Certificate(primal, stat, comp, scale, x_norm, np.array(y[:n]), np.array(y[n:]))
