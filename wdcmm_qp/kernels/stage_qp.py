"""One lexicographic stage QP as a CasADi function: DAQP with a box and general rows, the
clipped result and its KKT certificate (generated C, as :mod:`.qp_kernel`).

``stage = stage_function(n, m, settings, name)`` is the function

    ``(H, f, lb, ub, A, lba, uba, x0, xs) -> [x, d, y_box, y_rows, primal, rows, stat, scale]``

of the QP in the deviation d from a point x0: ``min 1/2 d^T H d + f^T d`` s.t.
``lb <= x0 + d <= ub``, ``lba <= A d <= uba`` (H n x n, A m x n, both dense, column-major;
m = 0 allowed; x0 = 0 for a QP in x itself). Infinite bounds may be given as they are: they are
capped at ``+-DAQP_INF`` before DAQP sees them (as the backend does), and measured uncapped.

* ``x = clip(x0 + d_DAQP, lb, ub)`` and ``d = x - x0``: DAQP's solution (CasADi's ``conic``
  plugin ``daqp``), polished, projected into the box, as the law projects a solved stage
  (:meth:`wdcmm_qp.qp.law.QPLaw._solve`, with ``box`` for x0 = x4, without for x0 = 0).
  The certificate below is of this d, in the box ``[lb - x0, ub - x0]``.
* ``y_box``, ``y_rows``: the multipliers the certificate uses (sign convention of
  :mod:`wdcmm_qp.qp.certificate`: > 0 at an upper side, < 0 at a lower side): DAQP's duals kept
  only on the sides active at d within ``ACTIVE_TOL (1 + |value|)`` (an equality side always),
  with the sign that side allows, zero elsewhere.
* ``primal``: the largest box violation of d (0 unless the box is empty); ``rows``: the largest
  row violation of d [the rows' unit].
* ``stat``: ``||H d + f + y_box + A^T y_rows||_inf / scale``, the relative KKT stationarity of
  :func:`wdcmm_qp.qp.step_certificate.certify` (inf when scale is 0), with
  ``scale = max(||H||_inf max(xs, ||d||_inf), ||f||_inf)``; ``xs`` is the caller's
  ``max(1, ||x4||_inf)`` (the x4 that certify is given).

Polish: CasADi's bundled DAQP can stop with the right working set but a point that is not
optimal to rounding (measured: relative stationarity 1e-2 on a progress stage, Hessian 1e-6 M, a
bound violated by 7e-8 at ``primal_tol`` 1e-12), so the point and the multipliers are recomputed
from DAQP's working set (the constraints with a nonzero multiplier, at the side of its sign, and every
equality) by an exact solve of its KKT system (QR, ``n + n + m`` unknowns), then once more with the
constraints that point violates added at their violated side (measured: DAQP "optimal" with a
bound violated by 3e-4 outside its working set); of DAQP's point and the two polished ones the
one that certifies best is taken (a singular system keeps the previous point).
A wrong working set is not repaired: the certificate then fails and the caller hands the step on.

The certificate's multipliers are DAQP's (polished), restricted to the sides the project's certificate
(:func:`wdcmm_qp.qp.certificate.certificate`) would take as candidates, with their signs
enforced; that certificate minimises the same residual over all nonnegative multipliers of those
sides (NNLS), so a stage this function certifies (``stat <= tol``) is certified there too: the
compiled check is never weaker, only possibly stricter (then the caller hands the step to
Python). The caller judges ``primal <= PRIMAL_TOL``, ``rows <= row_tol``, ``stat <= tol``.

A DAQP exit status other than optimal makes the generated function return nonzero
(``error_on_fail`` false has no status output in generated C; through :class:`.buffer.Buffered`
``call._buf.ret()`` is that value, and ``eval`` does not raise): the outputs are then not to be
used, and the caller treats the whole call as a step it cannot settle. DAQP settings: the keys
of :func:`.qp_kernel.daqp_options`. :func:`certificate_function` is the certificate alone (at a
given point with given duals).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca

#: DAQP's infinity (as :data:`wdcmm_qp.qp.backends.daqp_backend.DAQP_INF`).
DAQP_INF = 1e30
#: Activity tolerance of the certificate's multipliers (as :meth:`QPProblem.kkt_residual`).
ACTIVE_TOL = 1e-9
#: Outputs of the stage function, in order.
OUTPUTS = ("x", "d", "y_box", "y_rows", "primal", "rows", "stat", "scale")


def _cap(v: ca.MX) -> ca.MX:
    return ca.fmin(ca.fmax(v, -DAQP_INF), DAQP_INF)


def _kept(lam: Any, v: Any, lo: Any, hi: Any) -> Any:
    """DAQP's multiplier lam of a constraint with value v in [lo, hi], kept where the side of its
    sign is active within ACTIVE_TOL (an equality: either sign), else 0 (module docstring)."""
    tol = ACTIVE_TOL * (1.0 + ca.fabs(v))
    eq = lo == hi
    at_lo = ca.logic_or(eq, v - lo <= tol)
    at_hi = ca.logic_or(eq, hi - v <= tol)
    return ca.if_else(ca.logic_and(lam < 0, at_lo), lam, 0.0) + ca.if_else(ca.logic_and(lam > 0, at_hi), lam, 0.0)


def certificate_function(n: int, m: int, name: str) -> ca.Function:
    """``(H, f, lbx, ubx, A, lba, uba, xs, x, lam_x, lam_a) -> [y_box, y_rows, primal, rows, stat,
    scale]``: the certificate part of :func:`stage_function` at a given point x with DAQP's duals
    (SX, so that it is one flat generated routine)."""
    H, f, lbx, ubx = ca.SX.sym("H", n, n), ca.SX.sym("f", n), ca.SX.sym("lbx", n), ca.SX.sym("ubx", n)
    A, lba, uba, xs = ca.SX.sym("A", m, n), ca.SX.sym("lba", m), ca.SX.sym("uba", m), ca.SX.sym("xs")
    x, lam_x, lam_a = ca.SX.sym("x", n), ca.SX.sym("lam_x", n), ca.SX.sym("lam_a", m)
    ax = A @ x
    y_box = ca.vertcat(*[_kept(lam_x[i], x[i], lbx[i], ubx[i]) for i in range(n)])
    y_rows = ca.vertcat(*[_kept(lam_a[i], ax[i], lba[i], uba[i]) for i in range(m)]) if m else ca.SX(0, 1)
    primal = ca.fmax(0.0, ca.fmax(ca.mmax(lbx - x), ca.mmax(x - ubx)))
    rows = ca.fmax(0.0, ca.fmax(ca.mmax(lba - ax), ca.mmax(ax - uba))) if m else ca.SX(0.0)
    g = H @ x + f + y_box + (A.T @ y_rows if m else 0.0)
    scale = ca.fmax(ca.mmax(ca.sum2(ca.fabs(H))) * ca.fmax(xs, ca.mmax(ca.fabs(x))), ca.mmax(ca.fabs(f)))
    stat = ca.if_else(scale > 0, ca.mmax(ca.fabs(g)) / scale, math.inf)
    ins = [H, f, lbx, ubx, A, lba, uba, xs, x, lam_x, lam_a]
    return ca.Function(name, ins, [y_box, y_rows, primal, rows, stat, scale],
                       ["H", "f", "lbx", "ubx", "A", "lba", "uba", "xs", "x", "lam_x", "lam_a"], list(OUTPUTS[2:]))


def _kkt(H: ca.MX, f: ca.MX, rows: ca.MX, act: ca.MX, side: ca.MX, x: ca.MX, lam: ca.MX) -> tuple[ca.MX, ca.MX]:
    """(x, lam) of the KKT system with the working set ``act`` (its constraints at ``side``) solved
    exactly (module docstring); (x, lam) themselves where that system is singular."""
    n = H.shape[0]
    K = ca.vertcat(ca.horzcat(H, rows.T @ ca.diag(act)),
                   ca.horzcat(ca.diag(act) @ rows, ca.diag(1 - act)))
    sol = ca.solve(K, ca.vertcat(-f, ca.if_else(act, side, 0.0)), "qr")
    ok = ca.logic_not(ca.logic_or(ca.fabs(ca.sum1(sol)) == ca.inf, ca.sum1(sol) != ca.sum1(sol)))
    return ca.if_else(ok, sol[:n], x), ca.if_else(ok, sol[n:], lam)


def _polished(H: ca.MX, f: ca.MX, A: ca.MX, lo: ca.MX, hi: ca.MX, x: ca.MX, lam: ca.MX
              ) -> list[tuple[ca.MX, ca.MX]]:
    """The polished candidates (module docstring): DAQP's working set (and every equality), then
    that set with the constraints the first point violates added at their violated side."""
    rows = ca.vertcat(ca.MX.eye(H.shape[0]), A)
    act = ca.logic_or(lam != 0, lo == hi)
    side = ca.if_else(lam > 0, hi, lo)
    x1, lam1 = _kkt(H, f, rows, act, side, x, lam)
    v = rows @ x1
    tol = ACTIVE_TOL * (1.0 + ca.fabs(v))
    over, under = v > hi + tol, v < lo - tol
    act2 = ca.logic_or(act, ca.logic_or(over, under))
    side2 = ca.if_else(over, hi, ca.if_else(under, lo, side))
    return [(x1, lam1), _kkt(H, f, rows, act2, side2, x1, lam1)]


def stage_function(n: int, m: int, settings: dict[str, Any], name: str) -> ca.Function:
    """The stage function of the module docstring (n unknowns, m rows; ``settings``: DAQP's, as
    :func:`.qp_kernel.daqp_options` gives them)."""
    solver = ca.conic(f"{name}_daqp", "daqp", {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)},
                      {"daqp": dict(settings), "error_on_fail": False})
    cert = certificate_function(n, m, f"{name}_cert")
    H, f, lb, ub = ca.MX.sym("H", n, n), ca.MX.sym("f", n), ca.MX.sym("lb", n), ca.MX.sym("ub", n)
    A, lba, uba = ca.MX.sym("A", m, n), ca.MX.sym("lba", m), ca.MX.sym("uba", m)
    x0, xs = ca.MX.sym("x0", n), ca.MX.sym("xs")
    lo, hi = lb - x0, ub - x0
    sol = solver(h=H, g=f, a=A, lbx=_cap(lo), ubx=_cap(hi), lba=_cap(lba), uba=_cap(uba))
    lam0 = ca.vertcat(sol["lam_x"], sol["lam_a"])

    def measured(z: ca.MX, y: ca.MX) -> list[ca.MX]:
        x = ca.fmin(ca.fmax(x0 + z, lb), ub)
        return [x, x - x0, *cert(H, f, lo, hi, A, lba, uba, xs, x - x0, y[:n], y[n:])]

    # the best certified of DAQP's own point and the polished ones (by the worse of row violation
    # and stationarity; a nearly singular working set can make a polished point worse)
    best = measured(sol["x"], lam0)
    for z, y in _polished(H, f, A, ca.vertcat(lo, lba), ca.vertcat(hi, uba), sol["x"], lam0):
        cand = measured(z, y)
        better = ca.fmax(cand[5], cand[6]) <= ca.fmax(best[5], best[6])
        best = [ca.if_else(better, a, b) for a, b in zip(cand, best, strict=True)]
    x, d, y_box, y_rows, primal, rows, stat, scale = best
    return ca.Function(name, [H, f, lb, ub, A, lba, uba, x0, xs], [x, d, y_box, y_rows, primal, rows, stat, scale],
                       ["H", "f", "lb", "ub", "A", "lba", "uba", "x0", "xs"], list(OUTPUTS))
