"""Numerically stable dense linear algebra as CasADi SX expressions (no symbolic inverses).

Everything is built from plane rotations, dot products, square roots and divisions by quantities
that are bounded away from zero by construction or guarded, so the generated code keeps the
accuracy of an SVD-based implementation at singular and near-singular states:

* :func:`row_svd`: one-sided (Hestenes) cyclic Jacobi on the rows of a small wide matrix M
  (m x k): ``M = V W`` with V orthogonal (m x m) and the rows of W mutually orthogonal, so
  ``|w_i|`` are the singular values and ``w_i / |w_i|`` the right singular vectors. Row norms are
  accurate to rounding relative to ``sigma_max`` (no squaring of the condition number, unlike an
  eigen-decomposition of ``M M^T``).
* :func:`pinv_apply`: ``M^+ a`` and ``M^+ M v`` from that factorization with the cut-off of
  ``numpy.linalg.pinv`` (``sigma_i > rcond * sigma_max``, rcond = 1e-15).
* :func:`ridge_apply`: ``M^T (M M^T + eta^2 I)^{-1} c`` (Tikhonov) from the same factorization.

A fixed number of sweeps is unrolled; for m <= 3 cyclic Jacobi converges quadratically, and
:data:`SWEEPS` sweeps bring the rows orthogonal to rounding (checked by the tests).
"""

from __future__ import annotations

import casadi as ca

#: Cyclic Jacobi sweeps unrolled in the generated code.
SWEEPS = 5
#: Relative singular-value cut-off, the default of ``numpy.linalg.pinv``.
RCOND = 1e-15


def _rotation(a: ca.SX, b: ca.SX, g: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(c, s) of the rotation that makes two rows with Gram entries |x|^2 = a, |y|^2 = b,
    x.y = g orthogonal (Rutishauser's stable formula; identity when g = 0)."""
    d = b - a
    sgn = ca.if_else(d >= 0, 1.0, -1.0)
    den = ca.fabs(d) + ca.sqrt(d * d + 4 * g * g)
    t = ca.if_else(den > 0, 2 * g * sgn / den, 0.0)
    c = 1 / ca.sqrt(1 + t * t)
    return c, c * t


def row_svd(M: ca.SX, *, sweeps: int = SWEEPS, start: ca.SX | None = None) -> tuple[ca.SX, list[ca.SX]]:
    """One-sided Jacobi on the rows of M (m x k): returns V (m x m) and the rows w_i (1 x k) of
    ``W = V^T M``; ``M = V W``, the w_i mutually orthogonal. ``start``: the rotations so far
    (sweeps continued from an earlier call, M then being its W), default the identity."""
    m = M.shape[0]
    rows = [M[i, :] for i in range(m)]
    V0 = ca.SX.eye(m) if start is None else start
    V = [V0[:, i] for i in range(m)]
    pairs = [(i, j) for i in range(m) for j in range(i + 1, m)]
    for _ in range(sweeps):
        for i, j in pairs:
            x, y = rows[i], rows[j]
            c, s = _rotation(ca.dot(x, x), ca.dot(y, y), ca.dot(x, y))
            rows[i], rows[j] = c * x - s * y, s * x + c * y
            V[i], V[j] = c * V[i] - s * V[j], s * V[i] + c * V[j]
    return ca.horzcat(*V), rows


def _kept(rows: list[ca.SX], rcond: float) -> tuple[list[ca.SX], list[ca.SX]]:
    """Squared singular values and the keep masks (1.0 / 0.0) of the numpy cut-off."""
    s2 = [ca.dot(w, w) for w in rows]
    smax2 = s2[0]
    for v in s2[1:]:
        smax2 = ca.fmax(smax2, v)
    keep = [ca.if_else(v > rcond * rcond * smax2, 1.0, 0.0) for v in s2]
    return s2, keep


def pinv_apply(V: ca.SX, rows: list[ca.SX], a: ca.SX, v: ca.SX, *, rcond: float = RCOND) -> tuple[ca.SX, ca.SX]:
    """``M^+ a`` (k,) and ``M^+ M v`` (k,) for ``M = V W`` from :func:`row_svd`.

    ``M^+ = W^T diag(1 / sigma_i^2) V^T`` over the kept singular values (sigma_i > rcond sigma_max).
    """
    s2, keep = _kept(rows, rcond)
    pa = ca.SX.zeros(rows[0].shape[1], 1)
    pv = ca.SX.zeros(rows[0].shape[1], 1)
    for i, w in enumerate(rows):
        inv = ca.if_else(keep[i] > 0, 1 / s2[i], 0.0)
        pa += w.T * (ca.dot(V[:, i], a) * inv)
        pv += w.T * (ca.dot(w.T, v) * inv)
    return pa, pv


def ridge_apply(V: ca.SX, rows: list[ca.SX], c: ca.SX, eta: ca.SX) -> ca.SX:
    """``M^T (M M^T + eta^2 I)^{-1} c`` (k,) for ``M = V W``, eta > 0:
    ``sum_i w_i (v_i . c) / (sigma_i^2 + eta^2)``."""
    z = ca.SX.zeros(rows[0].shape[1], 1)
    for i, w in enumerate(rows):
        z += w.T * (ca.dot(V[:, i], c) / (ca.dot(w, w) + eta * eta))
    return z


def gram(M: ca.SX) -> ca.SX:
    """``M^T M`` (k x k) with each entry (i, j), i <= j, formed once and mirrored (the products of
    ``M.T @ M`` in the same order, so the same values to the bit, in about half the operations)."""
    k = M.shape[1]
    G = ca.SX(k, k)
    for i in range(k):
        for j in range(i, k):
            G[i, j] = G[j, i] = ca.dot(M[:, i], M[:, j])
    return G


def congruence_diag(m: ca.SX, H: ca.SX) -> ca.SX:
    """``diag(m) H diag(m)`` of a symmetric H (n x n) as ``ca.diag(m) @ H @ ca.diag(m)`` forms it,
    entry (i, j), i <= j, once: ``(m_i H_ij) m_j``, mirrored (the same values where each m_i is 0 or 1)."""
    n = H.shape[0]
    X = ca.SX(n, n)
    for i in range(n):
        for j in range(i, n):
            X[i, j] = X[j, i] = (m[i] * H[i, j]) * m[j]
    return X

