"""Paper eq. (4) (and eq. (2), J^+ r') as CasADi SX expressions, numerically stable.

``x4 = A^+ b + nu (I - J^+ J) xi`` with ``A = [J; eta Lambda]``, ``b = [r'; 0]`` (paper eq. (4)):

* ``J^+ r'`` and ``N_J xi = xi - J^+ J xi`` from a one-sided Jacobi SVD of J with numpy's
  pseudo-inverse cut-off (:mod:`.linalg`), so they stay exact at singular states (w = 0).
* eta = 0: ``A^+ b = J^+ r'`` (eq. (4) is discontinuous at eta = 0 and this is its value there).
* eta > 0, partitioned form: F = {i : Lambda_i = 0} (undamped, the wheels), D the rest;
  ``Jw = J[:, F]``, ``Jd = J[:, D] diag(1 / Lambda_D)``. With P the orthogonal projector onto
  ``range(Jw)^perp``, the damped coordinates solve the ridge problem
  ``y = M^T (M M^T + eta^2 I)^{-1} P r'``, ``M = P Jd``, then ``x_D = y / Lambda_D`` and
  ``x_F = Jw^+ (r' - Jd y)``. For |F| = 2 (the differential-drive platform) ``P = u u^T`` with the
  unit normal ``u = (j1 x j2) / |j1 x j2|`` and ``y = B^T (u . r') / (|B|^2 + eta^2)``,
  ``B = u^T Jd``; ``x_F`` by a 2 x 2 QR of the wheel columns (``q2 = u x q1``). This is exact
  (A has full column rank) and continuous as eta -> 0+, with no 1/eta^2 conditioning.

The partitioned form needs Jw of full column rank. When the wheel columns are (numerically)
parallel, ``|j1 x j2| <= PARALLEL_TOL |j1| |j2|`` (the end-effector on the axle line), the
expression raises a flag and the caller falls back to the SVD law of :mod:`wdcmm_qp.laws`.
Supported: |F| in {0, 1, 2} (a position task has m = 3 rows).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import ConfigError
from ..formulation import Formulation
from .linalg import pinv_apply, ridge_apply, row_svd

#: sine of the angle between the two wheel columns below which the kernel flags a degenerate state.
PARALLEL_TOL = 1e-8


def structure(formulation: Formulation, n_q: int) -> tuple[tuple[int, ...], np.ndarray]:
    """(F, params) of a closed-form (or QP, or clipped: its eq. (4)) formulation: the undamped coordinates
    (Lambda_i = 0) and the runtime parameter vector ``[nu, eta, Lambda_D...]`` (mvn: nu = eta = 0;
    eq. (2): eta = 0).

    Raises:
        ConfigError: not a closed-form or QP law, or |F| > 2.
    """
    law = formulation.law
    if law not in ("mvn", "gradient_projection", "wdcmm", "qp", "clipped"):
        raise ConfigError(f"law {law!r} has no closed-form kernel", name="law", value=law)
    lam = formulation.Lambda_diag(n_q)
    free = tuple(int(i) for i in np.flatnonzero(lam == 0.0))
    if len(free) > 2:
        raise ConfigError(f"the compiled kernel supports at most 2 undamped coordinates (Lambda_i = 0), "
                          f"got {len(free)}: {list(lam)}", name="Lambda", value=list(lam))
    nu = formulation.nu if law != "mvn" else 0.0
    eta = formulation.eta if law in ("wdcmm", "qp", "clipped") else 0.0
    return free, np.r_[nu, eta, lam[lam != 0.0]]


def _damped(J: ca.SX, rp: ca.SX, eta: ca.SX, lam_d: ca.SX, free: tuple[int, ...]) -> tuple[ca.SX, ca.SX]:
    """A^+ b of eq. (4) for eta > 0 by the partitioned form (see module docstring); and the flag."""
    nq = J.shape[1]
    dmp = [i for i in range(nq) if i not in free]
    Jd = ca.horzcat(*[J[:, i] / lam_d[k] for k, i in enumerate(dmp)])
    if len(free) == 2:
        j1, j2 = J[:, free[0]], J[:, free[1]]
        n = ca.cross(j1, j2)
        nn, n1, n2 = ca.norm_2(n), ca.norm_2(j1), ca.norm_2(j2)
        flag = ca.if_else(nn <= PARALLEL_TOL * n1 * n2, 1.0, 0.0)
        u = n / nn
        B = Jd.T @ u
        y = B * (ca.dot(u, rp) / (ca.dot(B, B) + eta * eta))
        s = rp - Jd @ y
        q1 = j1 / n1
        q2 = ca.cross(u, q1)
        r11, r12, r22 = n1, ca.dot(q1, j2), nn / n1
        xf2 = ca.dot(q2, s) / r22
        xf = ca.vertcat((ca.dot(q1, s) - r12 * xf2) / r11, xf2)
    else:
        P = ca.SX.eye(3)
        flag = ca.SX(0.0)
        if len(free) == 1:
            j = J[:, free[0]]
            jj = ca.dot(j, j)
            flag = ca.if_else(jj <= (PARALLEL_TOL * ca.norm_fro(J)) ** 2, 1.0, 0.0)
            P = P - (j @ j.T) / jj
        M = P @ Jd
        V, rows = row_svd(M)
        y = ridge_apply(V, rows, P @ rp, eta)
        s = rp - Jd @ y
        xf = ca.vertcat(ca.dot(j, s) / jj) if len(free) == 1 else ca.SX.zeros(0, 1)
    x = ca.SX.zeros(nq, 1)
    for k, i in enumerate(dmp):
        x[i] = y[k] / lam_d[k]
    for k, i in enumerate(free):
        x[i] = xf[k]
    return x, flag


def law_expr(J: ca.SX, xi: ca.SX, rp: ca.SX, prm: ca.SX, free: tuple[int, ...]) -> tuple[ca.SX, ca.SX]:
    """qdot of paper eq. (4) [rad/s] and the degenerate-state flag (1.0 / 0.0).

    Args:
        J: (3, 2+n) integrated Jacobian [m/rad]. xi: (2+n,) dw/dq. rp: (3,) r' [m/s].
        prm: ``[nu, eta, Lambda_D...]`` (see :func:`structure`). free: F.
    """
    nu, eta, lam_d = prm[0], prm[1], prm[2:]
    V, rows = row_svd(J)
    jp_r, jpj_xi = pinv_apply(V, rows, rp, xi)
    x_damped, flag = _damped(J, rp, eta, lam_d, free)
    damped = eta > 0
    x = ca.if_else(damped, x_damped, jp_r) + nu * (xi - jpj_xi)
    return x, ca.if_else(damped, flag, 0.0)
