"""The eq. (4) certificate of :mod:`wdcmm_qp.qp.eq4_certificate` as cheap upper bounds, for the
compiled QP step (:mod:`.qp_kernel`).

``(J, W, xi, rp, x, lb, ub, prm) -> [sensitivity, error, noise, dual, dual_noise]``
at the step x in double precision. Each of ``sensitivity``, ``error + noise`` and
``dual + dual_noise`` is an upper bound of what :func:`~wdcmm_qp.qp.eq4_certificate.measures`
computes (numpy: an SVD of A_F), so that :func:`settled` (all three within the tolerances) holds
only where the numpy certificate says ``"certified"``; where it does not hold the compiled step
hands the step to the QP law in Python, which decides with the numpy certificate (extended
precision, the distance of a regularised step). The bounds (derivations: docs/certificates.md),
all from one Cholesky factorization ``H_F = L L^T`` of the free block of eq. (4)'s metric
``H_F = D A^T A D + (I - D)`` (D = diag of the free coordinates F; the fixed coordinates
decouple with unit rows), about nq^3 / 2 flops:

* ``cond = sqrt(||H_F||_F) ||L^{-1}||_F >= cond(A_F)`` and
  ``sigma_max(A_F) / sigma_min(A_F)^2 <= sqrt(||H_F||_F) ||L^{-1}||_F^2``;
* the forward error ``e = H_F^{-1} A_F^T (b - A x)`` by the normal equations; ``noise`` is twice
  numpy's rounding bound taken with these cond bounds (numpy's own error may use its noise once,
  a correct x shows it once more; the residual's rounding carried through
  ``||A_F^+||_F <= ||L^{-1}||_F``), plus the normal equations' own rounding
  ``(rel ||e|| + GAMMA_G u ||L^{-1}||_F^2 || |A_F|^T |b - A x| ||) / (1 - rel)``, where
  ``rel = GAMMA_INV u cond^2`` bounds the relative error of the computed ``H_F^{-1}``
  (``GAMMA_INV = 4 nq``, ``GAMMA_G = 2 (4 + nq)``: the dot products of forming ``A_F^T r`` and
  ``H_F^{-1} g``);
* the sensitivity sum ``s = sum_ij |J_ij| |dx/dJ_ij|`` bounded through the triangle inequality:
  its ``H^+`` term entrywise, ``|H^+| (|J|^T |r|) <= |L^{-1}|^T |L^{-1}| (|J|^T |r|)``, the
  others by norms (``|| |X| v || <= ||X||_F ||v||``, ``||G||_F <= ||L^{-1}||_F``,
  ``||J^+||_F^2 = sum 1 / sigma_i^2``): ``||s|| <= || |L^{-1}|^T |L^{-1}| |J|^T |r| ||
  + ||J||_F (||L^{-1}||_F ||x1|| (1 + [eta = 0] ||N_J||_F) + |nu| ||J^+||_F (||N_J xi||
  + ||N_J||_F ||xi||))`` (a few vectors and norms instead of the 3 nq sums of nq-vectors), times
  ``1 / (1 - rel)^2`` (the rounding of the computed H^+ and G), plus ``(u cond)^2``;
* ``dual`` as numpy computes it, ``dual_noise`` twice numpy's.

For eta > 0, N_J is never formed: it enters only through ``N_J xi = xi - sum_i w_i (w_i . xi) /
sigma_i^2`` over the kept rows w_i of J's Jacobi SVD (as the QP data forms it) and through
``||N_J||_F = sqrt(nq - rank J)`` (an orthogonal projector's norm); for eta = 0 it is formed (it
is the block P of A).

A step is not settled (``sensitivity`` infinite) where the Cholesky factorization meets a pivot
<= 0 or where ``rel > CHOL_LIMIT`` (cond(A_F) > 1.2e7 for nq = 8). With every coordinate at a bound
nothing is solved (e = 0) and the multipliers decide. For eta > 0, P =
N_{A_F} = 0 (A_F of full column rank); for eta = 0, P = N_J. The bounds are taken with eq. (4)'s
own metric ``A^T A``, not the step's (possibly floored) QP metric: a floored metric that did not
change the step passes them, one that moved it beyond the tolerances fails them.

``prm = [nu, eta, Lambda_D..., eta_floor]`` as :mod:`.qp_data`; ``free``: the undamped coordinates.
"""

from __future__ import annotations

import math

import casadi as ca

from ..qp.eq4_certificate import (
    ACTIVE_TOL,
    ERROR_TOL,
    RESIDUAL_GAMMA,
    SENSITIVITY_TOL,
    SOLVE_GAMMA,
    UNIT_ROUNDOFF,
)
from .linalg import RCOND, congruence_diag, gram, pinv_apply

#: Entries of the certificate's output.
N_EQ4 = 5
#: Largest relative rounding ``GAMMA_INV u cond^2`` of the Cholesky inverse at which the normal
#: equations settle a step (cond(A_F) <= 1.2e7 for nq = 8) [-].
CHOL_LIMIT = 0.5


def _gammas(nq: int) -> tuple[float, float]:
    """(GAMMA_G, GAMMA_INV): the rounding constants of forming ``A_F^T r`` (m = 3 + nq terms a
    dot product, twice for safety) and of the Cholesky inverse of H_F (c n with c = 4), in units of u."""
    return 2.0 * (4 + nq), 4.0 * nq


def _cholesky_inverse(H: ca.SX) -> tuple[ca.SX, ca.SX]:
    """L^{-1} of the Cholesky factor of a symmetric H (n x n) and 1.0 where a pivot is <= 0
    (then L^{-1} is not used)."""
    n = H.shape[0]
    L = [[ca.SX(0.0)] * n for _ in range(n)]
    bad = ca.SX(0.0)
    for k in range(n):
        d = H[k, k] - sum((L[k][j] * L[k][j] for j in range(k)), ca.SX(0.0))
        ok = d > 0
        bad = ca.fmax(bad, ca.if_else(ok, 0.0, 1.0))
        lkk = ca.sqrt(ca.if_else(ok, d, 1.0))
        L[k][k] = lkk
        for i in range(k + 1, n):
            L[i][k] = (H[i, k] - sum((L[i][j] * L[k][j] for j in range(k)), ca.SX(0.0))) / lkk
    X = ca.SX.zeros(n, n)  # L X = I, X lower triangular
    for j in range(n):
        for i in range(j, n):
            acc = (1.0 if i == j else 0.0) - sum((L[i][k] * X[k, j] for k in range(j, i)), ca.SX(0.0))
            X[i, j] = acc / L[i][i]
    return X, bad


def eq4_certificate_function(nq: int, free: tuple[int, ...], name: str) -> ca.Function:
    """``(J, W, xi, rp, x, lb, ub, prm) -> [sensitivity, error, noise, dual, dual_noise]``
    (module docstring); J 3 x nq, W 3 x nq the rows of J's Jacobi SVD (:func:`~.linalg.row_svd`,
    as the QP data computes them). A switch on eta > 0 between the two cases of P (a conditional:
    only one runs), so that for eta > 0 the rows of eta Lambda carry no zero N_J block."""
    fs = [_certificate_function(nq, free, f"{name}_{case}", damped=case == "damped") for case in ("plain", "damped")]
    cond = ca.Function.conditional(f"{name}_switch", [fs[0]], fs[1])
    ins = [ca.MX.sym(fs[1].name_in(i), fs[1].sparsity_in(i)) for i in range(fs[1].n_in())]
    out = cond(ca.if_else(ins[-1][1] > 0, 1.0, 0.0), *ins)
    return ca.Function(name, ins, [out], fs[1].name_in(), ["out"])


def _certificate_function(nq: int, free: tuple[int, ...], name: str, *, damped: bool) -> ca.Function:
    """:func:`eq4_certificate_function` for eta > 0 (``damped``: P = 0) or eta = 0 (P = N_J)."""
    J, xi, rp, x = ca.SX.sym("J", 3, nq), ca.SX.sym("xi", nq), ca.SX.sym("rp", 3), ca.SX.sym("x", nq)
    W = ca.SX.sym("W", 3, nq)
    lb, ub = ca.SX.sym("lb", nq), ca.SX.sym("ub", nq)
    n_d = nq - len(free)
    prm = ca.SX.sym("prm", 3 + n_d)
    nu, eta = prm[0], prm[1]
    u = UNIT_ROUNDOFF
    g_g, g_inv = _gammas(nq)
    lam = ca.SX.zeros(nq, 1)
    for k, i in enumerate(i for i in range(nq) if i not in free):
        lam[i] = prm[2 + k]
    # N_J and J^+ from the SVD of J, numpy's cut-off
    rows = [W[i, :] for i in range(3)]
    s2 = [ca.dot(w, w) for w in rows]
    smax2 = s2[0]
    for v in s2[1:]:
        smax2 = ca.fmax(smax2, v)
    jp2 = ca.SX(0.0)  # ||J^+||_F^2, the sum of 1 / sigma_i^2 over the kept singular values
    invs = []
    for i in range(3):
        invs.append(ca.if_else(s2[i] > RCOND * RCOND * smax2, 1 / s2[i], 0.0))
        jp2 += invs[-1]
    # P: N_J for eta = 0; for eta > 0, N_{A_F} = 0 (A_F of full column rank, else not settled)
    if damped:  # N_J only through N_J xi and ||N_J||_F = sqrt(nq - rank J): no nq x nq matrix
        nxi = xi - pinv_apply(ca.SX.zeros(3, 3), rows, ca.SX.zeros(3, 1), xi)[1]  # J^+ J xi as the QP data forms it
        nN = ca.sqrt(nq - sum((ca.if_else(inv > 0, 1.0, 0.0) for inv in invs), ca.SX(0.0)))
        P = ca.SX(nq, nq)
    else:
        P = ca.SX.eye(nq)
        for w, inv in zip(rows, invs, strict=True):
            P -= inv * (w.T @ w)
        nxi = P @ xi
        nN = ca.norm_fro(P)
    iz = 0.0 if damped else 1.0
    B = ca.diag(eta * lam) + P  # eta Lambda (eta > 0) or N_J
    A = ca.vertcat(J, B)
    b = ca.vertcat(rp, nu * (B @ nxi))
    tol = ACTIVE_TOL * (1.0 + ca.fabs(x))
    lo = ca.if_else(x - lb <= tol, 1.0, 0.0)
    up = ca.if_else(ub - x <= tol, 1.0, 0.0)
    side = ca.if_else(lb == ub, 2.0, up - lo * (1.0 - up))  # -1 lower, +1 upper, 2 fixed, 0 free
    m = ca.if_else(side == 0, 1.0, 0.0)
    # H_F = D A^T A D + (I - D): the metric of [A_F; I_fixed], eq. (4)'s own (unfloored)
    H = gram(J) + ca.diag(eta * eta * lam * lam) + P  # A^T A (N_J^T N_J = N_J)
    HF = congruence_diag(m, H) + ca.diag(1.0 - m)
    Li, bad = _cholesky_inverse(HF)
    li2 = ca.sumsqr(Li)  # trace(H_F^{-1}) = ||L^{-1}||_F^2 >= 1 / sigma_min(A_F)^2
    hs = ca.sqrt(ca.norm_fro(HF))  # >= sigma_max(A_F)
    cond = hs * ca.sqrt(li2)
    rel = g_inv * u * cond * cond  # relative rounding of H_F^{-1}, to first order
    usable = ca.logic_and(bad == 0, rel <= CHOL_LIMIT)
    amp = 1.0 / (1.0 - ca.fmin(rel, CHOL_LIMIT))  # 1 / (1 - rel): H^+ and G to within amp times
    rf = b - A @ x
    g = A.T @ rf
    e = m * (Li.T @ (Li @ (m * g)))  # H^+ A_F^T (b - A x)
    x1 = x - nu * nxi
    xn = ca.fmax(ca.norm_2(x), 1e-300)
    aA = ca.fabs(A)
    rnoise = RESIDUAL_GAMMA * (ca.fabs(b) + aA @ ca.fabs(x))
    rn = ca.norm_2(rf)
    en = ca.norm_2(e)
    # numpy's rounding bound (residual through |A_F^+|, the solve), with cond >= cond(A_F) and
    # sigma_max / sigma_min^2 <= hs li2; twice, and the normal equations' own rounding
    resid = ca.sqrt(li2) * ca.norm_2(rnoise) / xn
    numpy_noise = resid + SOLVE_GAMMA * u * (cond + hs * li2 * rn / xn)
    chol = (amp * rel * en + amp * g_g * u * li2 * ca.norm_2(m * (aA.T @ ca.fabs(rf)))) / xn
    noise = ca.if_else(usable, 2.0 * numpy_noise + chol, math.inf)
    err = en / xn
    dual, dual_noise = ca.SX(0.0), ca.SX(0.0)
    for i in range(nq):
        c2 = ca.sumsqr(A[:, i])
        one = ca.logic_and(ca.fabs(side[i]) == 1, c2 > 0)
        dual = ca.fmax(dual, ca.if_else(one, ca.fmax(-side[i] * g[i], 0.0) / c2, 0.0))
        dual_noise = ca.fmax(dual_noise, ca.if_else(one, ca.dot(aA[:, i], rnoise) / c2, 0.0))
    # ||sum_ij |J_ij| |dx/dJ_ij| || <= the norms' bound (module docstring)
    nJ, li = ca.norm_fro(J), ca.sqrt(li2)
    x1n = ca.norm_2(x1)
    aLi = ca.fabs(Li)
    hr = m * (aLi.T @ (aLi @ (m * (ca.fabs(J).T @ ca.fabs(rp - J @ x)))))  # >= |H^+| |J|^T |r|
    S = (ca.norm_2(hr) + nJ * li * x1n * (1.0 + iz * nN)
         + ca.fabs(nu) * nJ * ca.sqrt(jp2) * (ca.norm_2(nxi) + nN * ca.norm_2(xi)))
    first = amp * amp * u * S / xn  # S is quadratic in H^+ (the term in z = G^T x1)
    sens = ca.if_else(usable, first + (u * cond) ** 2, math.inf)
    return ca.Function(name, [J, W, xi, rp, x, lb, ub, prm],
                       [ca.vertcat(sens, err, noise, dual / xn, 2.0 * dual_noise / xn)],
                       ["J", "W", "xi", "rp", "x", "lb", "ub", "prm"], ["out"], {"cse": True})


def settled(out: ca.MX) -> ca.MX:
    """True where the compiled step may vouch for the step (module docstring)."""
    sens, err, noise, dual, dual_noise = ca.vertsplit(out)
    return ca.logic_and(ca.logic_and(sens <= SENSITIVITY_TOL, err + noise <= ERROR_TOL), dual + dual_noise <= ERROR_TOL)
