"""The eq. (4) certificate of :mod:`wdcmm_qp.qp.eq4_certificate` as CasADi expressions, for the
compiled QP step (:mod:`.qp_kernel`).

``(J, xi, rp, x, lb, ub, M, prm) -> [sensitivity, error, noise, dual, dual_noise, regularised]``:
the measures of :func:`~wdcmm_qp.qp.eq4_certificate.measures` at the step x in double precision,
with the SVD of ``A_F^T`` (A = [J; B] masked to the free coordinates) by the one-sided Jacobi of
:mod:`.linalg` (sweeps as one generated routine, as :func:`.qp_data.floored_metric_function`
does), and ``regularised`` 1.0 when a bound is active and the step's metric M is not eq. (4)'s
own ``A^T A`` (reported; a floored metric that did not change the step passes the error bounds).
The compiled step vouches for a step only when :func:`settled` holds (sensitivity and both error
bounds within the tolerances: the outcome ``"certified"``); anything else it hands to the QP law
in Python, which decides with the numpy certificate (extended precision where double cannot
decide, the distance of a regularised step).

``prm = [nu, eta, Lambda_D..., eta_floor]`` as :mod:`.qp_data`; ``free``: the undamped coordinates.
"""

from __future__ import annotations

import math

import casadi as ca

from ..qp.eq4_certificate import (
    ACTIVE_TOL,
    ERROR_TOL,
    METRIC_TOL,
    RESIDUAL_GAMMA,
    SENSITIVITY_TOL,
    SOLVE_GAMMA,
    UNIT_ROUNDOFF,
)
from .linalg import RCOND, row_svd

#: Jacobi sweeps of the SVD of A_F^T (nq rows; as the floored metric's).
SWEEPS = 6
#: Entries of the certificate's output.
N_EQ4 = 6


def _sweep(m: int, k: int, name: str) -> ca.Function:
    W, V = ca.SX.sym("W", m, k), ca.SX.sym("V", m, m)
    Vn, rows = row_svd(W, sweeps=1, start=V)
    return ca.Function(name, [W, V], [ca.vertcat(*rows), Vn])


def _measures(nq: int, free: tuple[int, ...], name: str) -> tuple[ca.Function, ca.Function]:
    """(``start``: the masked A^T and the box sides, ``end``: the measures from the SVD of A_F^T)."""
    J, xi, rp, x = ca.SX.sym("J", 3, nq), ca.SX.sym("xi", nq), ca.SX.sym("rp", 3), ca.SX.sym("x", nq)
    lb, ub, M = ca.SX.sym("lb", nq), ca.SX.sym("ub", nq), ca.SX.sym("M", nq, nq)
    n_d = nq - len(free)
    prm = ca.SX.sym("prm", 3 + n_d)
    nu, eta = prm[0], prm[1]
    lam = ca.SX.zeros(nq, 1)
    for k, i in enumerate(i for i in range(nq) if i not in free):
        lam[i] = prm[2 + k]
    # N_J and J^+ from the SVD of J, numpy's cut-off
    VJ, rows = row_svd(J)
    s2 = [ca.dot(w, w) for w in rows]
    smax2 = s2[0]
    for v in s2[1:]:
        smax2 = ca.fmax(smax2, v)
    Jp = ca.SX.zeros(nq, 3)
    N = ca.SX.eye(nq)
    for i, w in enumerate(rows):
        inv = ca.if_else(s2[i] > RCOND * RCOND * smax2, 1 / s2[i], 0.0)
        Jp += inv * (w.T @ VJ[:, i].T)
        N -= inv * (w.T @ w)
    nxi = N @ xi
    B = ca.if_else(eta > 0, ca.diag(eta * lam), N)
    A = ca.vertcat(J, B)
    b = ca.vertcat(rp, nu * (B @ nxi))
    tol = ACTIVE_TOL * (1.0 + ca.fabs(x))
    lo = ca.if_else(x - lb <= tol, 1.0, 0.0)
    up = ca.if_else(ub - x <= tol, 1.0, 0.0)
    fixed = ca.if_else(lb == ub, 1.0, 0.0)
    side = ca.if_else(fixed > 0, 2.0, up - lo * (1.0 - up))  # -1 lower, +1 upper, 2 fixed, 0 free
    m = ca.if_else(side == 0, 1.0, 0.0)
    start = ca.Function(f"{name}_a", [J, xi, rp, x, lb, ub, prm],
                        [(A @ ca.diag(m)).T, A, b, side, Jp, N, nxi])
    # the measures from the SVD A_F^T = V W (rows w_i: singular values |w_i|, A_F^+ = V diag(|w|^-2) W)
    W, V = ca.SX.sym("W", nq, 3 + nq), ca.SX.sym("V", nq, nq)
    A, b = ca.SX.sym("A", 3 + nq, nq), ca.SX.sym("b", 3 + nq)
    side, Jp, N, nxi = ca.SX.sym("side", nq), ca.SX.sym("Jp", nq, 3), ca.SX.sym("N", nq, nq), ca.SX.sym("nxi", nq)
    nu, eta = prm[0], prm[1]
    m = ca.if_else(side == 0, 1.0, 0.0)
    nf = ca.sum1(m)
    sw = [ca.norm_2(W[i, :]) for i in range(nq)]
    smax = sw[0]
    for v in sw[1:]:
        smax = ca.fmax(smax, v)
    keep = [v > RCOND * smax for v in sw]
    Ap = ca.SX.zeros(nq, 3 + nq)
    NA = ca.diag(m)
    smin, nk = ca.SX(math.inf), ca.SX(0.0)
    for i in range(nq):
        Ap += ca.if_else(keep[i], 1 / (sw[i] * sw[i]), 0.0) * (V[:, i] @ W[i, :])
        NA -= ca.if_else(keep[i], 1.0, 0.0) * (V[:, i] @ V[:, i].T)
        smin = ca.fmin(smin, ca.if_else(keep[i], sw[i], math.inf))
        nk += ca.if_else(keep[i], 1.0, 0.0)
    cond = ca.if_else(nf == 0, 1.0, ca.if_else(nk < nf, math.inf, smax / smin))
    x1 = x - nu * nxi
    xn = ca.fmax(ca.norm_2(x), 1e-300)
    rf = b - A @ x
    aA = ca.fabs(A)
    rnoise = RESIDUAL_GAMMA * (ca.fabs(b) + aA @ ca.fabs(x))
    resid = ca.norm_2(m * (ca.fabs(Ap) @ rnoise)) / xn
    noise = resid + SOLVE_GAMMA * UNIT_ROUNDOFF * (cond + cond * cond * ca.norm_2(rf) / (smax * xn))
    err = ca.norm_2(m * (Ap @ rf - NA @ x1)) / xn
    g = A.T @ rf
    dual, dual_noise = ca.SX(0.0), ca.SX(0.0)
    for i in range(nq):
        c2 = ca.sumsqr(A[:, i])
        one = ca.logic_and(ca.fabs(side[i]) == 1, c2 > 0)
        dual = ca.fmax(dual, ca.if_else(one, ca.fmax(-side[i] * g[i], 0.0) / c2, 0.0))
        dual_noise = ca.fmax(dual_noise, ca.if_else(one, ca.dot(aA[:, i], rnoise) / c2, 0.0))
    # the first-order change under rounding of J: sum_ij |J_ij| |dx/dJ_ij| (eq4_certificate docstring)
    G, Hp = Ap[:, :3], Ap @ Ap.T
    P = ca.if_else(eta > 0, NA, N)
    rJ, z, jx = rp - J @ x, G.T @ x1, Jp.T @ xi
    acc = ca.SX.zeros(nq, 1)
    for i in range(3):
        for j in range(nq):
            D = rJ[i] * Hp[:, j] - x1[j] * G[:, i] + z[i] * P[:, j] - nu * (nxi[j] * Jp[:, i] + jx[i] * N[:, j])
            acc += ca.fabs(J[i, j]) * ca.fabs(D)
    sens = UNIT_ROUNDOFF * ca.norm_2(m * acc) / xn + (UNIT_ROUNDOFF * cond) ** 2
    H = A.T @ A
    changed = ca.mmax(ca.fabs(M - H)) > METRIC_TOL * ca.mmax(ca.fabs(H))
    reg = ca.if_else(ca.logic_and(changed, ca.mmax(ca.fabs(side)) > 0), 1.0, 0.0)
    end = ca.Function(f"{name}_m", [W, V, A, b, side, Jp, N, nxi, J, xi, rp, x, M, prm],
                      [ca.vertcat(sens, err, noise, dual / xn, dual_noise / xn, reg)])
    return start, end


def eq4_certificate_function(nq: int, free: tuple[int, ...], name: str, *, sweeps: int = SWEEPS) -> ca.Function:
    """``(J, xi, rp, x, lb, ub, M, prm) -> [sensitivity, error, noise, dual, dual_noise, regularised]``
    (module docstring); J 3 x nq, M nq x nq."""
    start, end = _measures(nq, free, name)
    sweep = _sweep(nq, 3 + nq, f"{name}_sweep")
    n_d = nq - len(free)
    J, xi, rp, x = ca.MX.sym("J", 3, nq), ca.MX.sym("xi", nq), ca.MX.sym("rp", 3), ca.MX.sym("x", nq)
    lb, ub, M, prm = ca.MX.sym("lb", nq), ca.MX.sym("ub", nq), ca.MX.sym("M", nq, nq), ca.MX.sym("prm", 3 + n_d)
    W, A, b, side, Jp, N, nxi = start(J, xi, rp, x, lb, ub, prm)
    V = ca.MX.eye(nq)
    for _ in range(sweeps):
        W, V = sweep(W, V)
    out = end(W, V, A, b, side, Jp, N, nxi, J, xi, rp, x, M, prm)
    return ca.Function(name, [J, xi, rp, x, lb, ub, M, prm], [out], ["J", "xi", "rp", "x", "lb", "ub", "M", "prm"],
                       ["out"])


def settled(out: ca.MX) -> ca.MX:
    """True where the compiled step may vouch for the step (module docstring)."""
    sens, err, noise, dual, dual_noise, _ = ca.vertsplit(out)
    return ca.logic_and(ca.logic_and(sens <= SENSITIVITY_TOL, err + noise <= ERROR_TOL), dual + dual_noise <= ERROR_TOL)
