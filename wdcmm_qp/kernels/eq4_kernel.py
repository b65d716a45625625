"""The eq. (4) certificate of :mod:`wdcmm_qp.qp.eq4_certificate` as CasADi expressions, for the
compiled QP step (:mod:`.qp_kernel`).

``(J, xi, rp, x, lb, ub, M, prm) -> [sensitivity, error, noise, dual, dual_noise, regularised]``:
the measures of :func:`~wdcmm_qp.qp.eq4_certificate.measures` at the step x in double precision,
from a Householder QR of ``[A_F; I_fixed]`` (A = [J; B] with the fixed coordinates' columns
zeroed, stacked on unit rows for them: full column rank when A_F has it on F, and the fixed
coordinates decouple), about 2k flops where an SVD by Jacobi sweeps would take 30k:
``A_F^+ = R^{-1} Q^T``, ``H^+ = R^{-1} R^{-T}``, and ``cond = ||R||_F ||R^{-1}||_F`` (no smaller
than cond(A_F) on F, so the bounds built on it are no smaller than numpy's), infinite at a pivot
below ``RCOND`` times the largest; ``regularised`` is 1.0 when a bound is active and the step's
metric M is not eq. (4)'s own ``A^T A`` (reported only: a floored metric that did not change the
step passes the error bounds). The compiled step vouches for a step only when :func:`settled`
holds (sensitivity and both error bounds within the tolerances: the outcome ``"certified"``);
anything else it hands to the QP law in Python, which decides with the numpy certificate
(extended precision where double cannot decide, the distance of a regularised step).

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

#: Entries of the certificate's output.
N_EQ4 = 6


def _qr_solve(A: ca.SX, Y: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Householder QR of A (m x n, m >= n): R (n x n upper) and the first n rows of Q^T Y."""
    m, n = A.shape
    R = [[A[i, j] for j in range(n)] for i in range(m)]
    Yl = [[Y[i, j] for j in range(Y.shape[1])] for i in range(m)]
    for k in range(n):
        x = [R[i][k] for i in range(k, m)]
        nrm = ca.sqrt(sum((v * v for v in x), ca.SX(0.0)))
        alpha = -ca.if_else(x[0] >= 0, 1.0, -1.0) * nrm
        v = [x[0] - alpha] + x[1:]
        vv = sum((t * t for t in v), ca.SX(0.0))
        inv = ca.if_else(vv > 0, 2.0 / vv, 0.0)
        for cols in (R, Yl):
            for j in range(k if cols is R else 0, len(cols[0])):
                f = inv * sum((v[i - k] * cols[i][j] for i in range(k, m)), ca.SX(0.0))
                for i in range(k, m):
                    cols[i][j] = cols[i][j] - f * v[i - k]
    Rm = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            Rm[i, j] = R[i][j]
    return Rm, ca.vertcat(*[ca.horzcat(*Yl[i]) for i in range(n)])


def _upper_inverse(R: ca.SX) -> tuple[ca.SX, ca.SX]:
    """R^{-1} of an upper triangular R (back substitution; a zero pivot gives zeros there) and
    1.0 where a pivot is below ``RCOND`` times the largest."""
    n = R.shape[0]
    big = ca.mmax(ca.fabs(ca.diag(R)))
    low = ca.SX(0.0)
    X = ca.SX.zeros(n, n)
    for i in range(n - 1, -1, -1):
        ok = ca.fabs(R[i, i]) > RCOND * big
        low = ca.fmax(low, ca.if_else(ok, 0.0, 1.0))
        inv = ca.if_else(ok, 1 / R[i, i], 0.0)
        for j in range(i, n):
            acc = (1.0 if i == j else 0.0) - sum((R[i, k] * X[k, j] for k in range(i + 1, j + 1)), ca.SX(0.0))
            X[i, j] = inv * acc
    return X, low


def eq4_certificate_function(nq: int, free: tuple[int, ...], name: str) -> ca.Function:
    """``(J, xi, rp, x, lb, ub, M, prm) -> [sensitivity, error, noise, dual, dual_noise, regularised]``
    (module docstring); J 3 x nq, M nq x nq."""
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
    side = ca.if_else(lb == ub, 2.0, up - lo * (1.0 - up))  # -1 lower, +1 upper, 2 fixed, 0 free
    m = ca.if_else(side == 0, 1.0, 0.0)
    # A_F (fixed columns zeroed) stacked on unit rows for the fixed coordinates: full column rank
    # whenever A_F has it on F, and the fixed coordinates decouple (their e is 0)
    Aug = ca.vertcat(A @ ca.diag(m), ca.diag(1.0 - m))
    rf = b - A @ x
    E = ca.SX.zeros(3 + 2 * nq, 4)
    E[:, 0] = ca.vertcat(rf, ca.SX.zeros(nq, 1))
    for i in range(3):
        E[i, 1 + i] = 1.0
    R, QtE = _qr_solve(Aug, E)
    Ri, low = _upper_inverse(R)
    cond = ca.if_else(low > 0, math.inf, ca.norm_fro(R) * ca.norm_fro(Ri))
    e = m * (Ri @ QtE[:, 0])
    G = ca.diag(m) @ Ri @ QtE[:, 1:4]
    Hp = ca.diag(m) @ Ri @ Ri.T @ ca.diag(m)
    x1 = x - nu * nxi
    xn = ca.fmax(ca.norm_2(x), 1e-300)
    aA = ca.fabs(A)
    rnoise = RESIDUAL_GAMMA * (ca.fabs(b) + aA @ ca.fabs(x))
    # |A_F^+| rnoise: A_F^+ = [G, Hp B^T] (A_F^+ = H^+ A_F^T)
    Apa = ca.horzcat(G, Hp @ (ca.diag(m) @ B.T))
    smax = ca.norm_fro(R)
    resid = ca.norm_2(m * (ca.fabs(Apa) @ rnoise)) / xn
    noise = resid + SOLVE_GAMMA * UNIT_ROUNDOFF * (cond + cond * cond * ca.norm_2(rf) / (smax * xn))
    err = ca.norm_2(e) / xn
    g = A.T @ rf
    dual, dual_noise = ca.SX(0.0), ca.SX(0.0)
    for i in range(nq):
        c2 = ca.sumsqr(A[:, i])
        one = ca.logic_and(ca.fabs(side[i]) == 1, c2 > 0)
        dual = ca.fmax(dual, ca.if_else(one, ca.fmax(-side[i] * g[i], 0.0) / c2, 0.0))
        dual_noise = ca.fmax(dual_noise, ca.if_else(one, ca.dot(aA[:, i], rnoise) / c2, 0.0))
    # the first-order change under rounding of J: sum_ij |J_ij| |dx/dJ_ij| (eq4_certificate docstring;
    # N_{A_F} = 0 here: A_F of full column rank, else cond is infinite)
    P = ca.if_else(eta > 0, ca.SX.zeros(nq, nq), N)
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
    return ca.Function(name, [J, xi, rp, x, lb, ub, M, prm],
                       [ca.vertcat(sens, err, noise, dual / xn, dual_noise / xn, reg)],
                       ["J", "xi", "rp", "x", "lb", "ub", "M", "prm"], ["out"])


def settled(out: ca.MX) -> ca.MX:
    """True where the compiled step may vouch for the step (module docstring)."""
    sens, err, noise, dual, dual_noise, _ = ca.vertsplit(out)
    return ca.logic_and(ca.logic_and(sens <= SENSITIVITY_TOL, err + noise <= ERROR_TOL), dual + dual_noise <= ERROR_TOL)
