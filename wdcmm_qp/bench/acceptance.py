"""The QP law's acceptance test applied to a benchmark answer: would the law integrate it?

The law (:class:`wdcmm_qp.qp.law.QPLaw`) never trusts a solver's status alone. For every answer it

1. projects the velocity into the limits' box (:meth:`wdcmm_qp.qp.eq4.WdcmmQP.qdot`), then
2. certifies the projected velocity with the project's step certificate
   (:func:`wdcmm_qp.qp.step_certificate.certify`): bound violation <= 1e-9 rad/s, relative KKT
   stationarity <= the formulation's ``[certificate] stationarity``, and with no bound active the
   distance to eq. (4) <= 1e-9,
3. and, for the weighted velocity QP, checks it against eq. (4) itself
   (:func:`wdcmm_qp.qp.eq4_certificate.check_eq4`, from J, xi, r' alone): an ill-conditioned,
   regularised or wrong answer is not certified.

The benchmark applies exactly these functions to each solver's answer, whichever form the solver
was given: the textbook form in x (``build_wdcmm_qp``) and the deviation form in d = x - x4
(``build_wdcmm_step``) have the same metric M and the same minimizer, so an answer x of either is
certified as the deviation ``d = x - x4`` of the step's deviation-form QP, as the law does. An
answer the law would not integrate (solver failure or failed certificate) is counted as failed;
a certified answer is the *accepted* one, projected, whose bound violation must be <= 1e-9.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..qp.eq4 import WdcmmQP
from ..qp.eq4_certificate import ERROR_TOL, SENSITIVITY_TOL, check_eq4
from ..qp.problem import bound_violation
from ..qp.step_certificate import PRIMAL_TOL, certify

#: ``[certificate] stationarity`` when a formulation does not set it (the law's default) [-].
DEFAULT_STATIONARITY = 1e-8


def stationarity_tolerance(tables: dict[str, Any]) -> float:
    """The relative KKT stationarity a step must meet under a formulation with these tables."""
    cert = tables.get("certificate", {})
    return float(cert.get("stationarity", DEFAULT_STATIONARITY)) if isinstance(cert, dict) else DEFAULT_STATIONARITY


@dataclass(frozen=True)
class Acceptance:
    """Outcome of :func:`accept` for one answer.

    Attributes:
        certified: the law would integrate the answer (solver success and certificate met).
        x: the accepted (projected) velocity [rad/s], None when the solver gave none.
        accepted_violation: bound violation of ``x`` against the box [rad/s] (NaN without x).
        stationarity: the certificate's relative KKT stationarity [-] (NaN without x).
        eq4_distance: the certificate's relative distance to eq. (4), NaN when a bound is active.
        reason: why it was not certified ("" when certified).
    """

    certified: bool
    x: np.ndarray | None
    accepted_violation: float
    stationarity: float
    eq4_distance: float
    reason: str


def accept(step: WdcmmQP, x: np.ndarray | None, *, success: bool, stationarity_tol: float,
           row_tol: float = PRIMAL_TOL, eq4: dict[str, Any] | None = None) -> Acceptance:
    """Apply the law's acceptance (module docstring) to a solver's answer ``x`` (in x = qdot).

    Args:
        step: the step's deviation-form QP with the limits' box (``build_wdcmm_step``).
        x: the solver's answer [rad/s] (None: no answer).
        success: the solver reported success.
        stationarity_tol: the formulation's ``[certificate] stationarity``.
        row_tol: tolerance on constraint rows (the backend's stated tolerance; no rows here).
        eq4: ``{J, xi, r_prime, nu, eta, Lambda}`` of the step for the eq. (4) check (None: not eq. (4)).
    """
    if x is None or not np.all(np.isfinite(x)):
        return Acceptance(False, None, math.nan, math.nan, math.nan, "no solution")
    xa = step.qdot(np.asarray(x, dtype=float) - step.x4)
    cert = certify(step.problem, xa - step.x4, x4=step.x4, stationarity_tol=stationarity_tol, row_tol=row_tol)
    viol = bound_violation(xa, step.lb, step.ub)
    if not success:
        return Acceptance(False, xa, viol, cert.stationarity, cert.eq4_distance, "solver failure")
    if cert.ok and eq4 is not None:
        e4 = check_eq4(eq4["J"], eq4["xi"], eq4["r_prime"], xa, nu=eq4["nu"], eta=eq4["eta"], Lambda=eq4["Lambda"],
                       lb=step.lb, ub=step.ub, M=step.M)
        if not e4.certified:
            v, tol = ((e4.sensitivity, SENSITIVITY_TOL) if e4.outcome == "ill-conditioned"
                      else (max(e4.error, e4.dual), ERROR_TOL))
            return Acceptance(False, xa, viol, cert.stationarity, cert.eq4_distance,
                              f"eq. (4) {e4.outcome} {v:.3g} > {tol:g}")
    return Acceptance(cert.ok, xa, viol, cert.stationarity, cert.eq4_distance, cert.reason)


_NUMBERS = re.compile(r" \S+ > \S+$")


def reason_kinds(reason: str) -> list[str]:
    """The kinds of failure in a certificate reason, numbers stripped ("KKT stationarity", ...)."""
    return [_NUMBERS.sub("", part) for part in reason.split("; ") if part]
