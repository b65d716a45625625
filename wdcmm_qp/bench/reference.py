"""Reference solutions the benchmark measures every solver against.

* Unconstrained sets: paper eq. (4) in closed form, ``[J; eta Lambda]^+ [r'; 0] + nu (I - J^+ J) xi``
  (:func:`wdcmm_qp.laws.wdcmm_velocity`, SVD-based pseudo-inverses), i.e. the law itself.
* Box-constrained sets: an exact active-set solve. quadprog (Goldfarb-Idnani dual active set)
  gives a first active set; a primal-dual active-set iteration (Hintermueller, Ito and Kunisch
  2002) then re-solves the reduced linear system ``H_FF x_F = -(f_F + H_FA x_A)`` with the active
  coordinates at their bounds until the active set no longer changes and every multiplier has
  the right sign. The result is exact to rounding; its KKT residual and bound violation are
  stored with the set (and stated in the report).
"""

from __future__ import annotations

import numpy as np

from ..qp.problem import QPProblem


def _reduced_solve(P: np.ndarray, q: np.ndarray, lb: np.ndarray, ub: np.ndarray, at_lb: np.ndarray,
                   at_ub: np.ndarray) -> np.ndarray:
    x = np.zeros_like(q)
    act = at_lb | at_ub
    x[at_lb] = lb[at_lb]
    x[at_ub] = ub[at_ub]
    free = ~act
    if np.any(free):
        rhs = -(q[free] + P[np.ix_(free, act)] @ x[act])
        x[free] = np.linalg.solve(P[np.ix_(free, free)], rhs)
    return x


def exact_box_qp(prob: QPProblem, *, max_iter: int = 50) -> tuple[np.ndarray, str]:
    """Exact minimizer of ``1/2 x^T P x + q^T x`` s.t. ``lb <= x <= ub`` (P positive definite).

    Returns:
        (x, method): method is ``"active-set"`` when the primal-dual active-set iteration
        converged and verified, ``"quadprog"`` when quadprog's answer is kept as is.
    """
    P, q = prob.H, prob.f
    n = prob.n
    lb = prob.lb if prob.lb is not None else np.full(n, -np.inf)
    ub = prob.ub if prob.ub is not None else np.full(n, np.inf)
    x0 = _quadprog(P, q, lb, ub)
    scale = 1.0 + np.abs(x0)
    at_lb = x0 <= lb + 1e-9 * scale
    at_ub = (x0 >= ub - 1e-9 * scale) & ~at_lb
    for _ in range(max_iter):
        x = _reduced_solve(P, q, lb, ub, at_lb, at_ub)
        g = P @ x + q  # multiplier of x >= lb is g (>= 0), of x <= ub is -g (>= 0)
        new_lb = (x < lb) | (at_lb & (g > 0))
        new_ub = ((x > ub) | (at_ub & (g < 0))) & ~new_lb
        if np.array_equal(new_lb, at_lb) and np.array_equal(new_ub, at_ub):
            return x, "active-set"
        at_lb, at_ub = new_lb, new_ub
    return x0, "quadprog"  # pragma: no cover - not reached on the shipped sets


def _quadprog(P: np.ndarray, q: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    import quadprog

    n = len(q)
    rows, rhs = [], []
    for i in range(n):  # quadprog: C^T x >= b
        if np.isfinite(lb[i]):
            e = np.zeros(n)
            e[i] = 1.0
            rows.append(e)
            rhs.append(lb[i])
        if np.isfinite(ub[i]):
            e = np.zeros(n)
            e[i] = -1.0
            rows.append(e)
            rhs.append(-ub[i])
    if not rows:
        return np.linalg.solve(P, -q)
    C = np.array(rows).T
    return np.asarray(quadprog.solve_qp(P, -q, C, np.array(rhs), 0)[0], dtype=float)


def active_count(prob: QPProblem, x: np.ndarray) -> int:
    """Number of coordinates of x at a bound (within 1e-9 relative)."""
    if not prob.has_bounds:
        return 0
    tol = 1e-9 * (1 + np.abs(x))
    n = 0
    if prob.lb is not None:
        n += int(np.count_nonzero(x <= prob.lb + tol))
    if prob.ub is not None:
        n += int(np.count_nonzero(x >= prob.ub - tol))
    return n
