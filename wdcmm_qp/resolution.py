"""Numerically stable pieces of paper eq. (2) and eq. (4), by orthogonal factorisations only.

Eq. (4) is ``x4 = A^+ b + nu N_J xi`` with ``A = [J; eta Lambda]``, ``b = [r'; 0]`` and
``N_J = I - J^+ J``. Forming ``(J^T J + eta^2 Lambda^2)^{-1}`` squares the condition number
(cond ~ 1/eta^2) and ``(J J^T)^{-1}`` fails at singular J; neither is done here
(derivation and conditioning: ``formulations/qp_derivation.md``, "Stable closed form").

* :func:`pinv_solve`, :func:`null_space_term`: ``J^+ r'`` and ``(I - J^+ J) xi`` from the SVD of J,
  with numpy's ``pinv`` cut-off (singular values <= ``RCOND`` sigma_max are zero), so an exactly
  singular J gives the minimum-norm answer.
* :func:`damped_term`: ``A^+ [r'; 0]``. For eta > 0 the coordinates that Lambda leaves undamped
  (F, the wheels) are eliminated first: with ``J_F = U_F S V^T`` and ``U_perp`` the orthonormal
  complement of range(J_F), the damped coordinates ``y = Lambda_D x_D`` solve the ridge problem
  ``min ||U_perp^T (r' - J_D Lambda_D^{-1} y)||^2 + eta^2 ||y||^2`` through the SVD of
  ``B = U_perp^T J_D Lambda_D^{-1}`` (``y = V_B diag(s / (s^2 + eta^2)) U_B^T c``), and
  ``x_F = J_F^+ (r' - J_D x_D)``. Every factor is O(1)-conditioned for every eta > 0; the limit
  eta -> 0+ is the Lambda-weighted solution, reached continuously.
"""

from __future__ import annotations

import numpy as np

#: Relative singular-value cut-off, numpy's ``pinv`` default (``1e-15 * sigma_max``).
RCOND = 1e-15


def _svd_rank(s: np.ndarray) -> int:
    return int(np.sum(s > RCOND * s[0])) if s.size and s[0] > 0.0 else 0


def pinv_solve(M: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``M^+ r`` (minimum-norm least squares) from the SVD of M, numpy's cut-off."""
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    k = _svd_rank(s)
    return Vt[:k].T @ ((U[:, :k].T @ r) / s[:k])


def null_space_term(J: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """``(I - J^+ J) xi``: xi projected onto null(J), from the SVD of J (paper eq. (2)/(4))."""
    _, s, Vt = np.linalg.svd(J, full_matrices=False)
    V = Vt[:_svd_rank(s)]
    return xi - V.T @ (V @ xi)


def null_space_projector(J: np.ndarray) -> np.ndarray:
    """``N_J = I - J^+ J``, the orthogonal projector onto null(J), from the SVD of J."""
    _, s, Vt = np.linalg.svd(J, full_matrices=False)
    V = Vt[:_svd_rank(s)]
    return np.eye(J.shape[1]) - V.T @ V


def ridge_solve(B: np.ndarray, c: np.ndarray, eta: float) -> np.ndarray:
    """``argmin ||B y - c||^2 + eta^2 ||y||^2`` (minimum norm if eta = 0), from the SVD of B."""
    if B.shape[0] == 0:
        return np.zeros(B.shape[1])
    U, s, Vt = np.linalg.svd(B, full_matrices=False)
    if eta == 0.0:
        k = _svd_rank(s)
        return Vt[:k].T @ ((U[:, :k].T @ c) / s[:k])
    return Vt.T @ (s / (s * s + eta * eta) * (U.T @ c))


def damped_term(J: np.ndarray, r: np.ndarray, *, eta: float, Lambda: np.ndarray) -> np.ndarray:
    """``A^+ [r; 0]`` with ``A = [J; eta diag(Lambda)]``: the first term of paper eq. (4) [rad/s].

    Args:
        J: (m, 2+n) integrated Jacobian [m/rad]; any rank.
        r: (m,) task velocity [m/s].
        eta: damping coefficient [-], >= 0 (eta = 0 gives ``J^+ r``, Scheme 1).
        Lambda: (2+n,) diagonal of Lambda, >= 0.
    """
    nq = J.shape[1]
    damped = Lambda > 0.0
    if eta == 0.0 or not np.any(damped):
        return pinv_solve(J, r)
    free = ~damped
    lam = Lambda[damped]
    Jd = J[:, damped] / lam
    x = np.zeros(nq)
    if not np.any(free):
        x[damped] = ridge_solve(Jd, r, eta) / lam
        return x
    Jf = J[:, free]
    kf = Jf.shape[1]
    U, s, Vt = np.linalg.svd(Jf, full_matrices=True)
    if kf > J.shape[0] or _svd_rank(s) < kf or s[kf - 1] < 1e-8 * max(s[0], 1.0):
        # the undamped columns are (nearly) dependent: A is rank deficient, A^+ b is the minimum
        # norm solution of the stacked problem (SVD of A; accuracy ~ eps * cond(A) = eps / eta)
        return pinv_solve(np.vstack([J, eta * np.diag(Lambda)]), np.r_[r, np.zeros(nq)])
    Uf, Up = U[:, :kf], U[:, kf:]
    y = ridge_solve(Up.T @ Jd, Up.T @ r, eta)
    x[damped] = y / lam
    x[free] = Vt.T @ ((Uf.T @ (r - Jd @ y)) / s)
    return x


def wdcmm_velocity(J: np.ndarray, xi: np.ndarray, r_prime: np.ndarray, *, nu: float, eta: float,
                   Lambda: np.ndarray) -> np.ndarray:
    """Paper eq. (4): ``[J; eta Lambda]^+ [r'; 0] + nu (I - J^+ J) xi`` [rad/s].

    Args:
        J: integrated Jacobian (m, 2+n) [m/rad], any rank.
        xi: manipulability gradient dw/dq (2+n,).
        r_prime: commanded task velocity (m,) [m/s], feedback included.
        nu: null-space gain [-]. eta: damping coefficient [-]. Lambda: diag of Lambda (2+n,).
    """
    return damped_term(J, r_prime, eta=eta, Lambda=Lambda) + nu * null_space_term(J, xi)
