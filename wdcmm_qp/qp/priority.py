"""Lexicographic stages: tracking first, and path-preserving time scaling (derivation:
``formulations/qp_derivation.md``, "Tracking first" and "Time scaling").

All stages are QPs in the deviation ``d = x - x4`` from eq. (4), with the limits' box and the
optional damper row ``a^T x >= lower`` (:mod:`.damper`):

* **tracking stage**: ``min 1/2 ||J d||^2 + mu/2 ||d||^2``: the task velocity closest to eq. (4)'s
  own, ``t4 = J x4``, that the limits allow (the tiny ``mu = MU_TRACK`` makes the Hessian positive
  definite, cond ~ 1/mu; it moves the achieved task velocity by O(mu)). Its result is
  ``delta = J d1``; only delta is used, so its certificate is checked at ``STAGE1_STATIONARITY``.
* **WDCMM stage**: ``min 1/2 d^T M d`` with ``|J d - delta| <= tau`` (the tracking of stage 1 kept
  to ``tau = TAU_REL max(1, |t4|)`` [m/s], 1e-8: stage 1's own point is feasible, and the slab gives
  the feasible set an interior where stage 1's optimum lies on a face of the box, which keeps
  active-set solvers off degenerate working sets): the eq. (4) objective, i.e. the point closest to
  eq. (4) in its own metric among the best-tracking velocities.
* **tracking tolerance** kappa >= 0 (``[qp] tracking_tolerance``): the WDCMM stage may give up
  tracking down to ``|J d| <= (1 + kappa) |delta|``, a relative degradation of the best achievable
  tracking (lexicographic optimisation with a tolerance). The ball is replaced by the largest cube
  centred at delta, with one axis along delta, that it contains (:func:`tolerance_rows`), so the
  stage stays a QP and the bound holds exactly; kappa = 0 is the strict slab above.
* **progress stage** (time scaling): eq. (4) is linear in the progress rate sigma,
  ``x4(sigma) = sigma p + q0`` with ``p = A^+ [v; 0]`` for the path tangent v. In ``d0 = x - x4(1)``
  and the lag rate ``s = 1 - sigma`` it is the LP ``min s`` s.t. the box, the damper,
  ``J d0 + s J p = 0`` (the path's tracking, exactly) and ``0 <= s <= 1``, solved as the QP
  ``min s + mu/2 (d0^T M d0 + s^2)`` (``mu = MU_LP``; a small enough proximal term leaves the LP's
  solution exact, Mangasarian and Meyer 1979). Then the WDCMM stage runs at ``sigma* = 1 - s*``.

When x4 already satisfies every limit, every stage's solution is d = 0, and no solver is called.
"""

from __future__ import annotations

import numpy as np

from .problem import QPProblem

#: Regularisation of the tracking stage (relative to J^T J ~ 1) [-].
MU_TRACK = 1e-10
#: Relative KKT stationarity the tracking stage must meet (it is regularised at MU_TRACK) [-].
STAGE1_STATIONARITY = 1e-6
#: Width of the kept tracking, relative to max(1, |t4|) [-].
TAU_REL = 1e-8
#: Proximal weight of the progress stage's LP [-].
MU_LP = 1e-6
Row = tuple[np.ndarray, float]


def feasible(x: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None, row: Row | None) -> bool:
    """Whether x satisfies the box and the damper row exactly."""
    if lb is not None and np.any(x < lb):
        return False
    if ub is not None and np.any(x > ub):
        return False
    return row is None or float(row[0] @ x) >= row[1]


def _shift(x0: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None) -> tuple[np.ndarray | None, ...]:
    return None if lb is None else lb - x0, None if ub is None else ub - x0


def tracking_stage(J: np.ndarray, x4: np.ndarray, lb: np.ndarray | None,
                   ub: np.ndarray | None, row: Row | None, *, meta: dict | None = None) -> QPProblem:
    """Stage 1 of the tracking-first step (module docstring), in d = x - x4."""
    dlb, dub = _shift(x4, lb, ub)
    kw = {}
    if row is not None:
        kw = {"C": row[0][None, :], "lc": np.array([row[1] - row[0] @ x4]), "uc": np.array([np.inf])}
    H = J.T @ J + MU_TRACK * np.eye(x4.size)
    return QPProblem(H, np.zeros_like(x4), dlb, dub, meta={"stage": "tracking", **(meta or {})}, **kw)


def tolerance_rows(J: np.ndarray, delta: np.ndarray, kappa: float, tau: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows ``lc <= C d <= uc`` that keep ``|J d| <= (1 + kappa) |delta|`` [m/s] (and contain
    ``J d = delta`` with a margin of at least tau).

    With ``rho = |delta|``, ``R = (1 + kappa) rho`` and Q an orthonormal basis whose first column
    is ``delta / rho``, the rows are ``Q^T (J d - delta) in [-w, w]^3``: a cube centred at delta
    whose farthest corners ``(rho + w, w, w)`` lie on the ball of radius R, i.e.
    ``(rho + w)^2 + 2 w^2 = R^2``, ``w = (sqrt(3 R^2 - 2 rho^2) - rho) / 3``, and at least
    ``sqrt(3) tau``, so that the cube contains the strict slab (the bound is then
    ``max(R, rho + 3 tau)``). kappa = 0 (or ``rho = 0``) gives the strict slab ``|J d - delta| <= tau``.
    """
    rho = float(np.linalg.norm(delta))
    if kappa <= 0.0 or rho == 0.0:
        return J, delta - tau, delta + tau
    R = (1.0 + kappa) * rho
    w = max(np.sqrt(3.0) * tau, (np.sqrt(3.0 * R * R - 2.0 * rho * rho) - rho) / 3.0)
    Q = _basis_along(delta / rho)
    C = Q.T @ J
    c0 = Q.T @ delta
    return C, c0 - w, c0 + w


def _basis_along(u: np.ndarray) -> np.ndarray:
    """An orthonormal basis (columns) whose first column is the unit vector u (a Householder
    reflection of the identity)."""
    e = np.zeros_like(u)
    e[0] = 1.0
    v = u - e if u[0] <= 0.0 else u + e
    H = np.eye(u.size) - 2.0 * np.outer(v, v) / float(v @ v)
    return H * (1.0 if u[0] <= 0.0 else -1.0)


def wdcmm_stage(J: np.ndarray, M: np.ndarray, x4: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None,
                row: Row | None, delta: np.ndarray, *, tolerance: float = 0.0, meta: dict | None = None) -> QPProblem:
    """Stage 2 (module docstring): the eq. (4) metric, the tracking ``J d = delta`` kept to tau, or
    with ``tolerance`` kappa > 0 to ``|J d| <= (1 + kappa) |delta|``."""
    dlb, dub = _shift(x4, lb, ub)
    tau = TAU_REL * max(1.0, float(np.max(np.abs(J @ x4))))
    C, lc, uc = tolerance_rows(J, delta, tolerance, tau)
    if row is not None:
        C = np.vstack([C, row[0]])
        lc = np.r_[lc, row[1] - row[0] @ x4]
        uc = np.r_[uc, np.inf]
    return QPProblem(M, np.zeros_like(x4), dlb, dub, meta={"stage": "wdcmm", **(meta or {})}, C=C, lc=lc, uc=uc)


def progress_stage(J: np.ndarray, M: np.ndarray, x4_nominal: np.ndarray, p: np.ndarray,
                   lb: np.ndarray | None, ub: np.ndarray | None, row: Row | None, *,
                   meta: dict | None = None) -> QPProblem:
    """The progress stage (module docstring) in z = (d0, s), d0 = x - x4(1), s = 1 - sigma."""
    n = x4_nominal.size
    dlb, dub = _shift(x4_nominal, lb, ub)
    lo = np.r_[np.full(n, -np.inf) if dlb is None else dlb, 0.0]
    hi = np.r_[np.full(n, np.inf) if dub is None else dub, 1.0]
    H = np.zeros((n + 1, n + 1))
    H[:n, :n] = MU_LP * M
    H[n, n] = MU_LP
    f = np.zeros(n + 1)
    f[n] = 1.0
    C = np.hstack([J, (J @ p)[:, None]])
    lc = uc = np.zeros(J.shape[0])
    if row is not None:
        C = np.vstack([C, np.r_[row[0], 0.0]])  # a^T (x4(1) + d0) >= lower
        lc = np.r_[lc, row[1] - row[0] @ x4_nominal]
        uc = np.r_[uc, np.inf]
    return QPProblem(H, f, lo, hi, meta={"stage": "progress", **(meta or {})}, C=C, lc=lc, uc=uc)
