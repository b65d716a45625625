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


def _full(v: np.ndarray | None, k: int, fill: float) -> np.ndarray:
    return np.full(k, fill) if v is None else v


def certificate(p: QPProblem, x: np.ndarray, *, active_tol: float = 1e-9) -> Certificate:
    """The certificate of x for p; see the module docstring.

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
    ax = np.abs(x)
    x_norm = max(1.0, float(ax.max()))
    scale = max(1.0, float(np.abs(H).sum(axis=1).max()) * x_norm, float(np.abs(f).max()))
    # every constraint at once: values v = (x, C x) against lo = (lb, lc) and up = (ub, uc)
    if m:
        v = np.concatenate([x, C @ x])  # type: ignore[operator]
        lo = np.concatenate([_full(p.lb, n, -np.inf), _full(p.lc, m, -np.inf)])
        up = np.concatenate([_full(p.ub, n, np.inf), _full(p.uc, m, np.inf)])
        av = np.abs(v)
    else:
        v, lo, up, av = x, _full(p.lb, n, -np.inf), _full(p.ub, n, np.inf), ax
    s_lo, s_up = v - lo, up - v
    tol = (av + 1.0) * active_tol
    eq = lo == up
    a_lo = (s_lo <= tol) | eq
    a_up = (s_up <= tol) | eq
    primal = max(0.0, -float(s_lo.min()), -float(s_up.min()))
    # the slack complementarity charges: 0 on an equality, clipped to [0, tol] otherwise (a
    # candidate side has slack <= tol; the clip keeps 0 * inf out for absent sides)
    tol[eq] = 0.0
    u_lo = np.minimum(np.maximum(s_lo, 0.0), tol)
    u_up = np.minimum(np.maximum(s_up, 0.0), tol)
    if not m or not (a_lo[n:].any() or a_up[n:].any()):
        # bounds only: separable, mu_lo = max(g, 0) on a lower candidate, mu_up = max(-g, 0) on an upper
        mu_lo, mu_up = np.maximum(g, 0.0) * a_lo[:n], np.maximum(-g, 0.0) * a_up[:n]
        y_box = mu_up - mu_lo
        stat = float(np.abs(g + y_box).max())
        comp = max(float((mu_lo * u_lo[:n]).max()), float((mu_up * u_up[:n]).max()))
        return Certificate(primal, stat, comp, scale, x_norm, y_box, np.zeros(m))
    # the general case: nonnegative least squares over the candidate sides (columns -a, then +a)
    A = np.concatenate([np.eye(n), C.T], axis=1)  # type: ignore[union-attr]
    act = np.concatenate([a_lo, a_up])
    idx = np.flatnonzero(act)
    cols = np.concatenate([-A, A], axis=1)[:, idx]
    try:
        mu, _ = nnls(cols, -g, maxiter=50 * idx.size + 10)
    except RuntimeError:  # no convergence: certify nothing rather than guess
        mu = np.zeros(idx.size)
    k = n + m
    mu_all = np.zeros(2 * k)
    mu_all[idx] = mu
    y = mu_all[k:] - mu_all[:k]
    stat = float(np.abs(g + cols @ mu).max())
    comp = float((mu_all * np.concatenate([u_lo, u_up])).max())
    return Certificate(primal, stat, comp, scale, x_norm, y[:n], y[n:])
