"""A certificate of paper eq. (4) itself, computed from (J, Lambda, eta, xi, r') and the step x alone.

Eq. (4) (with limits: its box-constrained weighted least squares) is the least-squares problem

    min ||A x - b||^2 over lb <= x <= ub,   A = [J; B],   b = [r'; nu B N_J xi],

with ``B = eta Lambda`` for eta > 0 and ``B = N_J = I - J^+ J`` for eta = 0 (Scheme 1); its normal
equations are ``A^T A x = A^T b``, i.e. ``(J^T J + eta^2 Lambda^2) x = J^T r' + nu eta^2 Lambda^2 N_J xi``,
the unfloored metric ``A^T A`` being eq. (4)'s own (no ``eta_floor``, no eigenvalue floor). Without
an active bound its solution is eq. (4), ``x* = A^+ [r'; 0] + nu N_J xi``. Nothing here uses the
law's ``x4``, its metric or its solver: one SVD of J (``N_J``, ``J^+``) and one of A, masked to the
free coordinates F (not at a bound), give (derivations: docs/certificates.md)

* ``error``: the forward error of the free coordinates, ``||A_F^+ (b - A x) - N_{A_F} x1|| / ||x||``
  with ``x1 = x - nu N_J xi`` (exactly ``x* - x`` on F when the active set is right), with the
  rounding bound ``noise`` of its own computation (the residual's rounding carried through
  ``|A_F^+|``, and ``c eps (cond + cond^2 ||b - A x|| / (||A|| ||x||))`` of the solve, cond =
  cond(A_F), c = 64); where that cannot decide against ``ERROR_TOL`` in double, the solve is
  repeated by a Householder QR in numpy's extended precision (longdouble, c = 4);
* ``dual``: the largest wrong-signed multiplier at a bound, as the move the coordinate would make if
  released alone, ``max(-+A_i^T (b - A x), 0) / ||A_i||^2``, relative to ``||x||``;
* ``sensitivity``: the first-order relative change of x under a relative rounding ``u = 2^-53`` of
  every entry of J, ``u || sum_ij |J_ij| |dx/dJ_ij| || / ||x||`` on F, with
  ``dx/dJ_ij = r_i H^+ e_j - x1_j G e_i + z_i P e_j - nu ((N_J xi)_j J^+ e_i + (J^+T xi)_i N_J e_j)``,
  ``G = A_F^+ [I; 0]``, ``H^+ = A_F^+ A_F^+T``, ``r = r' - J x``, ``z = G^T x1``, ``P = N_J`` (eta = 0)
  or ``N_{A_F}`` (eta > 0); plus ``(u cond(A_F))^2``, the size of the neglected second order.

Outcomes (:attr:`Eq4Certificate.outcome`): ``"ill-conditioned"`` when ``sensitivity > SENSITIVITY_TOL``
or the error cannot be bounded to ``ERROR_TOL`` (eq. (4) is not determined to 1e-6 by a J known to
rounding, or not checkable in this arithmetic; not certified, not a solver failure); ``"wrong"``
when ``error`` or ``dual`` exceeds ``ERROR_TOL`` by more than its rounding bound (a solver or
closed-form failure); ``"regularised"`` instead of that when a bound is active and the QP's metric
was not eq. (4)'s (the floors of :func:`~wdcmm_qp.qp.eq4.metric`), i.e. the floor changed the step:
``distance`` is then ``||x - x_H||_inf`` [rad/s] to the unfloored box optimum ``x_H`` (bounded
least squares, :func:`scipy.optimize.lsq_linear`; measured whenever the metric was floored under
an active bound); not certified, not a failure; else ``"certified"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..resolution import RCOND

#: Relative rounding of an entry of J [-].
UNIT_ROUNDOFF = 2.0**-53
#: Largest first-order relative change of x under rounding of J for a certified step [-].
SENSITIVITY_TOL = 1e-6
#: Largest relative forward error (free coordinates) or released-bound move of a certified step [-].
ERROR_TOL = 1e-6
#: Rounding bound of a computed residual entry, in units of (|b| + |A| |x|) [-].
RESIDUAL_GAMMA = 12 * UNIT_ROUNDOFF
#: Unit roundoff of the extended precision the forward error is solved in (numpy's longdouble:
#: 2^-64 on x86-64; where longdouble is double the bound is simply larger).
EXT_ROUNDOFF = float(np.finfo(np.longdouble).eps) / 2
#: Error constant of the forward-error solve in double, in units of its roundoff * condition [-].
SOLVE_GAMMA = 64.0
#: The same for the extended-precision solve (the worst-case constant of the perturbation theory is
#: O(m n); what the solves show is below 1, docs/certificates.md) [-].
EXT_GAMMA = 4.0
#: Relative slack at which a coordinate counts as at its bound.
ACTIVE_TOL = 1e-9
#: Relative difference of the QP's metric from eq. (4)'s above which the step is regularised.
METRIC_TOL = 1e-12


@dataclass(frozen=True)
class Eq4Certificate:
    """Outcome of :func:`check_eq4` (module docstring). ``distance`` [rad/s] NaN unless regularised."""

    outcome: str
    sensitivity: float
    error: float
    dual: float
    distance: float = math.nan
    holds: bool = False

    @property
    def certified(self) -> bool:
        """The step is eq. (4)'s answer to ``ERROR_TOL``, and eq. (4) is well determined."""
        return self.outcome == "certified"

    @property
    def reason(self) -> str:
        if self.outcome == "ill-conditioned":
            return f"ill-conditioned: sensitivity to rounding of J {self.sensitivity:.3g} > {SENSITIVITY_TOL:g}"
        if self.outcome == "wrong":
            return (f"eq. (4) residual: forward error {self.error:.3g}, released-bound move {self.dual:.3g} "
                    f"> {ERROR_TOL:g}")
        if self.outcome == "regularised":
            return f"regularised: {self.distance:.3g} rad/s from the unfloored optimum"
        return ""

    def info(self) -> dict[str, float]:
        """The per-step facts recorded by the laws (``cert_*``)."""
        return {"cert_sensitivity": self.sensitivity, "cert_eq4_error": max(self.error, self.dual),
                "cert_ill_conditioned": float(self.outcome == "ill-conditioned"),
                "cert_regularised": float(self.outcome == "regularised"), "cert_regularised_distance": self.distance}


@dataclass(frozen=True)
class Measures:
    """The raw measures (module docstring): relative sensitivity, forward error and released-bound
    move, and the rounding bounds of the last two (what a correct x may show) [-]."""

    sensitivity: float
    error: float
    dual: float
    noise: float
    dual_noise: float


def classify(mz: Measures, *, regularised: bool = False, distance: float = math.nan) -> Eq4Certificate:
    """The outcome of the measures (module docstring)."""
    holds = bool(mz.error + mz.noise <= ERROR_TOL and mz.dual + mz.dual_noise <= ERROR_TOL)
    if not mz.sensitivity <= SENSITIVITY_TOL:
        outcome = "ill-conditioned"
    elif holds:
        outcome = "certified"
    elif regularised:
        outcome = "regularised"
    elif mz.error - mz.noise > ERROR_TOL or mz.dual - mz.dual_noise > ERROR_TOL:
        outcome = "wrong"
    else:
        outcome = "ill-conditioned"  # x cannot be checked to ERROR_TOL in this arithmetic here
    return Eq4Certificate(outcome, max(mz.sensitivity, mz.noise), mz.error, mz.dual, distance, holds)


def _rank(s: np.ndarray) -> int:
    return int(np.sum(s > RCOND * s[0])) if s.size and s[0] > 0.0 else 0


def _pinv(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A^+, V_k) of A by its SVD with numpy's cut-off, and the kept singular values."""
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    k = _rank(s)
    V = Vt[:k].T
    return (V / s[:k]) @ U[:, :k].T, V, s[:k]


def system(J: np.ndarray, xi: np.ndarray, r_prime: np.ndarray, *, nu: float, eta: float, Lambda: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, b, N_J, J^+, N_J xi) of the module docstring."""
    Jp, V, _ = _pinv(J)
    N = np.eye(J.shape[1]) - V @ V.T
    nxi = N @ xi
    B = eta * np.diag(Lambda) if eta > 0.0 else N
    return np.vstack([J, B]), np.r_[r_prime, nu * (B @ nxi)], N, Jp, nxi


def _residual_ext(A: np.ndarray, b: np.ndarray, x: np.ndarray) -> np.ndarray:
    """b - A x in extended precision (the products of doubles are exact in it to its rounding)."""
    Ae = A.astype(np.longdouble)
    return b.astype(np.longdouble) - Ae @ x.astype(np.longdouble)


def _lstsq_ext(A: np.ndarray, r: np.ndarray) -> np.ndarray:
    """argmin ||A e - r|| by Householder QR in extended precision (A of full column rank; a zero
    pivot gives inf, which the caller's noise bound has already judged)."""
    R = A.astype(np.longdouble).copy()
    y = r.astype(np.longdouble).copy()
    m, n = R.shape
    for k in range(n):
        v = R[k:, k].copy()
        nv = np.sqrt(np.sum(v * v))
        if nv == 0:
            continue
        v[0] += nv if v[0] >= 0 else -nv
        v /= np.sqrt(np.sum(v * v))
        R[k:, k:] -= 2 * np.outer(v, v @ R[k:, k:])
        y[k:] -= 2 * v * (v @ y[k:])
    e = np.zeros(n, dtype=np.longdouble)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(n - 1, -1, -1):
            e[k] = (y[k] - R[k, k + 1:] @ e[k + 1:]) / R[k, k]
    return e.astype(np.float64)


def sides(x: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None) -> np.ndarray:
    """Per coordinate: 0 free, -1 at its lower, +1 at its upper bound, 2 fixed (lb = ub); a side
    counts within ``ACTIVE_TOL (1 + |x_i|)``."""
    out = np.zeros(x.shape[0])
    if lb is None or ub is None:
        return out
    tol = ACTIVE_TOL * (1.0 + np.abs(x))
    out[x - lb <= tol] = -1.0
    out[ub - x <= tol] = 1.0
    out[lb == ub] = 2.0
    return out


def measures(J: np.ndarray, xi: np.ndarray, r_prime: np.ndarray, x: np.ndarray, side: np.ndarray, *, nu: float,
             eta: float, Lambda: np.ndarray) -> Measures:
    """The measures of the module docstring; ``side`` from :func:`sides`."""
    A, b, N, Jp, nxi = system(J, xi, r_prime, nu=nu, eta=eta, Lambda=Lambda)
    m = (side == 0.0).astype(float)
    U, s, Vt = np.linalg.svd(A * m, full_matrices=False)
    k = _rank(s)
    V = Vt[:k].T
    Ap = (V / s[:k]) @ U[:, :k].T
    NA = np.diag(m) - V @ V.T
    x1 = x - nu * nxi
    xn = max(float(np.linalg.norm(x)), 1e-300)
    nf = int(m.sum())
    cond = s[0] / s[nf - 1] if nf and s[nf - 1] > 0.0 else (math.inf if nf else 1.0)
    # the forward error from the residual (module docstring); what a correct x may show: rounding of
    # b and x in the residual, and the solve's own error, eps (cond + cond^2 ||rf|| / (||A|| ||x||))
    # (least-squares perturbation theory): in double, or where that cannot decide, in extended precision
    aA = np.abs(A)
    rnoise = RESIDUAL_GAMMA * (np.abs(b) + aA @ np.abs(x))
    resid = float(np.linalg.norm(m * (np.abs(Ap) @ rnoise))) / xn
    rf = b - A @ x
    rn = float(np.linalg.norm(rf))
    # no free coordinate: nothing is solved (the step is judged by its multipliers alone)
    noise = resid + (SOLVE_GAMMA * UNIT_ROUNDOFF * (cond + cond**2 * rn / (s[0] * xn)) if nf else 0.0)
    err = float(np.linalg.norm(m * (Ap @ rf - NA @ x1))) / xn
    if nf and not (err + noise <= ERROR_TOL or err - noise > ERROR_TOL):
        rf_ext = _residual_ext(A, b, x)
        fr = side == 0.0
        e = np.zeros(A.shape[1])
        e[fr] = _lstsq_ext(A[:, fr], rf_ext)
        err = float(np.linalg.norm(e - m * (NA @ x1))) / xn
        noise = resid + EXT_GAMMA * EXT_ROUNDOFF * (cond + cond**2 * rn / (s[0] * xn))
    # at a bound: the move the coordinate would make if released alone, when it points inside
    g = A.T @ rf
    col2 = np.sum(A * A, axis=0)
    one = (np.abs(side) == 1.0) & (col2 > 0.0)
    wrong = np.where(one, np.maximum(-side * g, 0.0) / np.where(one, col2, 1.0), 0.0)
    dual = float(wrong.max()) / xn
    dual_noise = float(np.max(np.where(one, (aA.T @ rnoise) / np.where(one, col2, 1.0), 0.0))) / xn
    # d x / d J_ij (module docstring), summed over the entries with weights |J_ij|
    G, Hp = Ap[:, :3], Ap @ Ap.T
    P = N if eta == 0.0 else NA
    rJ, z, jx = r_prime - J @ x, G.T @ x1, Jp.T @ xi
    D = (rJ[:, None, None] * Hp.T[None, :, :] - x1[None, :, None] * G.T[:, None, :] + z[:, None, None] * P.T[None]
         - nu * (nxi[None, :, None] * Jp.T[:, None, :] + jx[:, None, None] * N.T[None]))  # (i, j, :)
    first = np.linalg.norm(m * np.einsum("ij,ijk->k", np.abs(J), np.abs(D))) / xn
    sens = UNIT_ROUNDOFF * first + (UNIT_ROUNDOFF * cond) ** 2
    return Measures(float(sens), err, dual, noise, dual_noise)


def unfloored_metric(J: np.ndarray, xi: np.ndarray, *, eta: float, Lambda: np.ndarray) -> np.ndarray:
    """Eq. (4)'s own metric ``A^T A`` (module docstring), no floor."""
    A, *_ = system(J, xi, np.zeros(J.shape[0]), nu=0.0, eta=eta, Lambda=Lambda)
    return A.T @ A


def unfloored_optimum(J: np.ndarray, xi: np.ndarray, r_prime: np.ndarray, lb: np.ndarray, ub: np.ndarray, *,
                      nu: float, eta: float, Lambda: np.ndarray) -> np.ndarray:
    """The box optimum of eq. (4) in its own metric: bounded least squares ``min ||A x - b||`` over
    ``lb <= x <= ub`` (:func:`scipy.optimize.lsq_linear`, active-set BVLS) [rad/s]."""
    from scipy.optimize import lsq_linear

    A, b, *_ = system(J, xi, r_prime, nu=nu, eta=eta, Lambda=Lambda)
    return np.clip(lsq_linear(A, b, bounds=(lb, ub), method="bvls", tol=1e-14).x, lb, ub)


def check_eq4(J: np.ndarray, xi: np.ndarray, r_prime: np.ndarray, x: np.ndarray, *, nu: float, eta: float,
              Lambda: np.ndarray, lb: np.ndarray | None = None, ub: np.ndarray | None = None,
              M: np.ndarray | None = None) -> Eq4Certificate:
    """The certificate of the step x [rad/s] as eq. (4)'s answer over the box (module docstring).

    Args:
        J: (3, 2+n) [m/rad].
        xi: (2+n,) dw/dq.
        r_prime: (3,) [m/s].
        x: (2+n,) the step [rad/s].
        nu: eq. (4)'s null-space gain [-].
        eta: eq. (4)'s damping coefficient [-].
        Lambda: (2+n,) diag of Lambda.
        lb: lower bound of the box x was solved in [rad/s] (None: none).
        ub: upper bound of that box [rad/s] (None: none).
        M: the metric the step's QP used; a bound active and M not eq. (4)'s own make the step
            ``regularised`` (its distance to the unfloored optimum measured).
    """
    side = sides(x, lb, ub)
    mz = measures(J, xi, r_prime, x, side, nu=nu, eta=eta, Lambda=Lambda)
    regularised = False
    distance = math.nan
    if M is not None and lb is not None and ub is not None and bool(np.any(side != 0.0)):
        H = unfloored_metric(J, xi, eta=eta, Lambda=Lambda)
        if float(np.max(np.abs(M - H))) > METRIC_TOL * float(np.max(np.abs(H))):
            regularised = True
            xh = unfloored_optimum(J, xi, r_prime, lb, ub, nu=nu, eta=eta, Lambda=Lambda)
            distance = float(np.max(np.abs(x - xh)))
    return classify(mz, regularised=regularised, distance=distance)
