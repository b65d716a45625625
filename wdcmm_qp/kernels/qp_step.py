"""The lean QP step of the compiled law: the box, the solve and the certificate in few numpy calls.

The deviation-form QP of a control step (paper eq. (4) as a QP, :mod:`wdcmm_qp.qp.eq4`) is
``min 1/2 d^T M d`` over ``lo = lb - x4 <= d <= ub - x4``, M symmetric positive definite. The
generic law builds a :class:`~wdcmm_qp.qp.problem.QPProblem` and certifies through the general
certificate; here the same numbers come from a handful of fixed-size numpy operations:

* :class:`FastBox`: the limits' box at (q, qdot_{k-1}), equal bit for bit to
  :meth:`~wdcmm_qp.qp.limits.LimitSet.box` (the velocity box is computed once).
* Eq. (4) inside the box (``lb <= x4 <= ub``, i.e. ``lo <= 0 <= hi``): d = 0 is feasible and the
  unconstrained minimiser, so it is the exact solution; no solver is called and the certificate
  is exact: no violation, zero stationarity residual (``M 0 = 0``), distance to eq. (4) 0 (NaN
  when a bound is touched within 1e-12, as :func:`~wdcmm_qp.qp.step_certificate.certify` reports).
* Otherwise the solver's d is certified by :func:`box_certificate`: the certificate of
  :func:`~wdcmm_qp.qp.step_certificate.certify` for a problem with a box and no rows, where the
  multipliers have the closed form of :func:`~wdcmm_qp.qp.certificate.certificate` (a side within
  ``1e-9 (1 + |d_i|)`` of d_i supplies ``max(-+g_i, 0)``, an equality ``lo_i = hi_i`` any value).
  The same operations in the same order give the same floats (tests/test_kernel_qp.py).
"""

from __future__ import annotations

import math

import numpy as np

from ..qp.limits import LimitSet
from ..qp.step_certificate import EQ4_TOL, PRIMAL_TOL, StepCertificate

#: Activity tolerance of the certificate's multipliers (as :meth:`QPProblem.kkt_residual`).
ACTIVE_TOL = 1e-9
#: Relative tolerance at which a bound counts as touched for the distance to eq. (4).
TOUCH_TOL = 1e-12


class FastBox:
    """:meth:`LimitSet.box` at a fixed step dt [s], its velocity part precomputed."""

    def __init__(self, limits: LimitSet, dt: float | None) -> None:
        self.limits, self.dt = limits, dt
        self.vlb, self.vub = limits.velocity_box()
        #: every box is finite (then so are lb - x4, ub - x4 for a finite x4): a finite velocity box
        self.finite = bool(np.isfinite(self.vlb).all() and np.isfinite(self.vub).all())
        self._pos = limits.pos_gain is not None
        if self._pos:
            self._plo = (self.vlb[2:], self.vub[2:])
        acc = limits.acc_max is not None and dt is not None
        self._step = limits.acc_max * dt if acc else None  # type: ignore[operator]
        self._zero_prev = limits.initial_velocity == "zero"

    def __call__(self, q: np.ndarray, qdot_prev: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub) [rad/s], possibly empty (lb > ub) as :meth:`LimitSet.box`."""
        lb, ub = self.vlb, self.vub
        if self._pos:
            L = self.limits
            th = q[2:]
            plb, pub = self._plo
            lo = np.clip(L.pos_gain * (L.pos_lower - th), plb, pub)  # type: ignore[operator]
            hi = np.clip(L.pos_gain * (L.pos_upper - th), plb, pub)  # type: ignore[operator]
            lb, ub = lb.copy(), ub.copy()
            lb[2:] = np.maximum(lb[2:], lo)
            ub[2:] = np.minimum(ub[2:], hi)
        if self._step is not None:
            prev = qdot_prev
            if prev is None and self._zero_prev:
                prev = np.zeros(lb.shape[0])
            if prev is not None:
                lb, ub = np.maximum(lb, prev - self._step), np.minimum(ub, prev + self._step)
        return lb, ub


#: The certificate of d = 0 without any bound.
NO_BOUNDS = StepCertificate(0.0, 0.0, 0.0, True, "", 0.0)


def inside_certificate(lo: np.ndarray, hi: np.ndarray) -> StepCertificate:
    """The certificate of d = 0 when ``lo <= 0 <= hi`` (module docstring)."""
    touched = bool((lo >= -TOUCH_TOL).any() or (hi <= TOUCH_TOL).any())
    return StepCertificate(0.0, 0.0, math.nan if touched else 0.0, True, "", 0.0)


def box_certificate(M: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray, x4: np.ndarray, *,
                    stationarity_tol: float) -> StepCertificate:
    """:func:`~wdcmm_qp.qp.step_certificate.certify` of d for ``min 1/2 d^T M d``,
    ``lo <= d <= hi`` (no rows), see the module docstring. A loop over Python floats: at n = 9
    about 3x faster than the ~20 numpy calls of the vectorised form."""
    scale = float(np.sum(np.abs(M), axis=1).max())
    primal = stat = dmax = 0.0
    touched = False
    for gk, v, lk, uk in zip((M @ d).tolist(), d.tolist(), lo.tolist(), hi.tolist(), strict=True):
        primal = max(primal, lk - v, v - uk)
        av = abs(v)
        dmax = max(dmax, av)
        tol = ACTIVE_TOL * (1.0 + av)
        y = 0.0
        if lk == uk or v - lk <= tol:  # a lower side (an equality: both) supplies max(g, 0)
            y -= max(gk, 0.0)
        if lk == uk or uk - v <= tol:
            y += max(-gk, 0.0)
        stat = max(stat, abs(gk + y))
        touch = TOUCH_TOL * (1.0 + av)
        touched = touched or v <= lk + touch or v >= uk - touch
    xmax = float(np.abs(x4).max())
    scale *= max(1.0, xmax, dmax)
    stat = stat / scale if scale > 0 else math.inf
    dist = math.nan if touched else dmax / max(1.0, xmax)
    reasons = []
    if not primal <= PRIMAL_TOL:
        reasons.append(f"bound violation {primal:.3g} > {PRIMAL_TOL:g}")
    if not stat <= stationarity_tol:
        reasons.append(f"KKT stationarity {stat:.3g} > {stationarity_tol:g}")
    if not (math.isnan(dist) or dist <= EQ4_TOL):
        reasons.append(f"distance to eq. (4) {dist:.3g} > {EQ4_TOL:g}")
    return StepCertificate(primal, stat, dist, not reasons, "; ".join(reasons), 0.0)
