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
  :class:`CertificateKernel` is the same certificate as generated C (one buffer call, about 7x
  cheaper than the Python loop); its measures agree with it up to the summation order of
  ``M d`` and ``||M||_inf`` (relative 1e-12, tested), its verdict and reasons are formed the same way.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..qp.limits import LimitSet
from ..qp.step_certificate import EQ4_TOL, PRIMAL_TOL, StepCertificate, judge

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
    touched = bool(lo.max() >= -TOUCH_TOL or hi.min() <= TOUCH_TOL)  # lo, hi hold no NaN here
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
    return _verdict(primal, stat, scale, dmax, float(np.abs(x4).max()), touched, stationarity_tol)


def _verdict(primal: float, stat: float, scale: float, dmax: float, xmax: float, touched: bool,
             stationarity_tol: float) -> StepCertificate:
    """The certificate from its raw measures (stat: the absolute residual, scale: ||M||_inf)."""
    scale *= max(1.0, xmax, dmax)
    stat = stat / scale if scale > 0 else math.inf
    dist = math.nan if touched else dmax / max(1.0, xmax)
    return judge(primal, stat, dist, stationarity_tol=stationarity_tol)


def verdict_expr(raw: ca.MX, stationarity_tol: ca.MX) -> tuple[ca.MX, ca.MX, ca.MX, ca.MX]:
    """(primal, stat, dist, ok) from the outputs of :func:`certificate_function`: :func:`_verdict`
    and its judgement as CasADi expressions (``dist`` NaN where a bound is touched)."""
    primal, stat, scale, dmax, xmax, touched = ca.vertsplit(raw)
    scale = scale * ca.fmax(ca.fmax(1.0, xmax), dmax)
    stat = ca.if_else(scale > 0, stat / scale, math.inf)
    dist = ca.if_else(touched != 0, math.nan, dmax / ca.fmax(1.0, xmax))
    ok = ca.logic_and(ca.logic_and(primal <= PRIMAL_TOL, stat <= stationarity_tol),
                      ca.logic_or(touched != 0, dist <= EQ4_TOL))
    return primal, stat, dist, ok


def certificate_function(n: int, name: str) -> ca.Function:
    """``(M, d, lo, hi, x4) -> [primal, stat, ||M||_inf, max|d|, max|x4|, touched]``: the raw
    measures of :func:`box_certificate` as one CasADi function (M column-major)."""
    M, d, lo, hi, x4 = (ca.SX.sym(s, *sh) for s, sh in (("M", (n, n)), ("d", (n, 1)), ("lo", (n, 1)),
                                                         ("hi", (n, 1)), ("x4", (n, 1))))
    g = M @ d
    primal = stat = dmax = touched = ca.SX(0.0)
    for k in range(n):
        v, lk, uk = d[k], lo[k], hi[k]
        av = ca.fabs(v)
        primal = ca.fmax(primal, ca.fmax(lk - v, v - uk))
        dmax = ca.fmax(dmax, av)
        tol = ACTIVE_TOL * (1.0 + av)
        eq = lk == uk
        y = (ca.if_else(ca.logic_or(eq, v - lk <= tol), -ca.fmax(g[k], 0.0), 0.0)
             + ca.if_else(ca.logic_or(eq, uk - v <= tol), ca.fmax(-g[k], 0.0), 0.0))
        stat = ca.fmax(stat, ca.fabs(g[k] + y))
        touch = TOUCH_TOL * (1.0 + av)
        touched = ca.fmax(touched, ca.if_else(ca.logic_or(v <= lk + touch, v >= uk - touch), 1.0, 0.0))
    out = ca.vertcat(primal, stat, ca.mmax(ca.sum2(ca.fabs(M))), dmax, ca.mmax(ca.fabs(x4)), touched)
    return ca.Function(name, [M, d, lo, hi, x4], [out], ["M", "d", "lo", "hi", "x4"], ["out"])


class CertificateKernel:
    """:func:`box_certificate` as one call of a compiled kernel (cached like every kernel)."""

    def __init__(self, n: int, *, cache: str | Path | None = None) -> None:
        from .buffer import Buffered
        from .cache import load_kernel

        self.kernel = load_kernel("wdcmm_box_cert", {"kind": "box_certificate", "n": n},
                                  lambda name: certificate_function(n, name), cache=cache)
        self._call: Any = Buffered(self.kernel.function)
        M, self._d, self._lo, self._hi, self._x4 = self._call.inputs
        self._M = M.reshape((n, n), order="F")
        self._out = self._call.outputs[0]
        self._eval = self._call.eval

    def __call__(self, M: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray, x4: np.ndarray, *,
                 stationarity_tol: float) -> StepCertificate:
        self._M[...] = M
        self._d[:] = d
        self._lo[:] = lo
        self._hi[:] = hi
        self._x4[:] = x4
        self._eval()
        primal, stat, scale, dmax, xmax, touched = self._out.tolist()
        return _verdict(primal, stat, scale, dmax, xmax, touched != 0.0, stationarity_tol)
