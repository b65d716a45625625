"""The project's own accuracy certificate of a control step (never the solver's status).

At the velocity x = x4 + d that would be integrated (already projected into the box):

* ``primal``: how far x lies outside its bounds [rad/s]; must be <= ``PRIMAL_TOL`` (the law projects
  x into the box, so this holds whatever the solver's tolerance);
* ``row_violation``: how far the constraint rows (damper, kept tracking) are violated [their units];
  must be <= the solver's stated tolerance (rows cannot be projected onto);
* ``stationarity``: the KKT stationarity residual of the step's QP at d, with the multipliers the
  active constraints can supply, relative to ``||H||_inf max(1, ||x4||_inf)``; must be <= the
  formulation's ``[certificate] stationarity``;
* ``eq4_distance``: when no bound is active at x, ``||x - x4||_inf / max(1, ||x4||_inf)``, the
  distance to the unconstrained solution, paper eq. (4); must be <= ``EQ4_TOL`` (NaN otherwise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .problem import QPProblem, bound_violation

#: Largest bound or constraint violation an integrated velocity may have [rad/s].
PRIMAL_TOL = 1e-9
#: Largest relative distance to eq. (4) of a step with no active bound [-].
EQ4_TOL = 1e-9


@dataclass(frozen=True)
class StepCertificate:
    """Outcome of :func:`certify` (see module docstring)."""

    primal: float
    stationarity: float
    eq4_distance: float
    ok: bool
    reason: str = ""
    row_violation: float = 0.0


def _touches(v: np.ndarray, lo: np.ndarray | None, hi: np.ndarray | None) -> bool:
    tol = 1e-12 * (1.0 + np.abs(v))
    return bool((lo is not None and np.any(v <= lo + tol)) or (hi is not None and np.any(v >= hi - tol)))


def _active(problem: QPProblem, d: np.ndarray) -> bool:
    """Whether a bound or a constraint row is active at d."""
    if _touches(d, problem.lb, problem.ub):
        return True
    C = getattr(problem, "C", None)
    return C is not None and _touches(C @ d, problem.lc, problem.uc)


def certify(problem: QPProblem, d: np.ndarray, *, x4: np.ndarray, stationarity_tol: float,
            eq4: bool = True, row_tol: float = PRIMAL_TOL) -> StepCertificate:
    """Certificate of the deviation ``d = x - x4`` as a solution of ``problem`` (module docstring);
    ``eq4=False`` for a stage whose unconstrained solution is not eq. (4) (no distance measured)."""
    primal = bound_violation(d, problem.lb, problem.ub)
    C = getattr(problem, "C", None)
    rows = bound_violation(C @ d, problem.lc, problem.uc) if C is not None else 0.0
    H = problem.H if hasattr(problem, "H") else problem.P
    f = problem.f if hasattr(problem, "f") else problem.q
    xs = max(1.0, float(np.max(np.abs(x4))), float(np.max(np.abs(d))))
    scale = max(float(np.max(np.sum(np.abs(H), axis=1))) * xs, float(np.max(np.abs(f))))
    stat = problem.kkt_residual(d) / scale if scale > 0 else math.inf
    dist = math.nan
    if eq4 and not _active(problem, d):
        dist = float(np.max(np.abs(d))) / max(1.0, float(np.max(np.abs(x4))))
    return judge(primal, stat, dist, rows, stationarity_tol=stationarity_tol, row_tol=row_tol)


def judge(primal: float, stat: float, dist: float, rows: float = 0.0, *, stationarity_tol: float,
          row_tol: float = PRIMAL_TOL) -> StepCertificate:
    """The certificate from its measures (module docstring): ok when each is within its tolerance,
    else the reasons; ``dist`` NaN when a bound is active (not measured)."""
    reasons = []
    if not primal <= PRIMAL_TOL:
        reasons.append(f"bound violation {primal:.3g} > {PRIMAL_TOL:g}")
    if not rows <= row_tol:
        reasons.append(f"constraint row violation {rows:.3g} > {row_tol:g}")
    if not stat <= stationarity_tol:
        reasons.append(f"KKT stationarity {stat:.3g} > {stationarity_tol:g}")
    if not (math.isnan(dist) or dist <= EQ4_TOL):
        reasons.append(f"distance to eq. (4) {dist:.3g} > {EQ4_TOL:g}")
    return StepCertificate(primal, stat, dist, not reasons, "; ".join(reasons), rows)
