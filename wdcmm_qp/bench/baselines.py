"""Closed-form baselines of paper eq. (4), timed exactly like the QP solvers (unconstrained sets only).

Each takes the step's raw data (J, xi, r') and returns qdot; "build" is what it computes before the
solve proper, "solve" the rest:

* ``closed_form_pinv``: eq. (4) as the law computes it (:func:`wdcmm_qp.laws.wdcmm_velocity`, two
  SVD pseudo-inverses); no build.
* ``closed_form_lstsq``: ``lstsq([J; eta Lambda], [r'; 0]) + nu (xi - J^T (J J^T)^{-1} J xi)``
  (minimum-norm least squares on the stacked system, LAPACK gelsd).
* ``closed_form_cholesky``: build H, f of the QP (:func:`wdcmm_qp.qp.eq4.wdcmm_qp_matrices`),
  then ``x = -H^{-1} f`` by Cholesky (scipy cho_factor / cho_solve).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..laws import wdcmm_velocity
from ..qp.eq4 import wdcmm_qp_matrices

Step = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, float, float]]


def make_baseline(name: str, *, nu: float, eta: float, Lambda: np.ndarray) -> Step:
    """A function ``(J, xi, r') -> (x, build_time [s], solve_time [s])``."""
    if name == "closed_form_pinv":
        def pinv_step(J: np.ndarray, xi: np.ndarray, rp: np.ndarray) -> tuple[np.ndarray, float, float]:
            t0 = time.perf_counter()
            x = wdcmm_velocity(J, xi, rp, nu=nu, eta=eta, Lambda=Lambda)
            return x, 0.0, time.perf_counter() - t0
        return pinv_step
    if name == "closed_form_lstsq":
        D = eta * np.diag(Lambda)

        def lstsq_step(J: np.ndarray, xi: np.ndarray, rp: np.ndarray) -> tuple[np.ndarray, float, float]:
            t0 = time.perf_counter()
            A = np.vstack([J, D])
            b = np.concatenate([rp, np.zeros(J.shape[1])])
            t1 = time.perf_counter()
            x = np.linalg.lstsq(A, b, rcond=None)[0]
            x = x + nu * (xi - J.T @ np.linalg.solve(J @ J.T, J @ xi))
            return x, t1 - t0, time.perf_counter() - t1
        return lstsq_step
    if name == "closed_form_cholesky":
        from scipy.linalg import cho_factor, cho_solve

        def chol_step(J: np.ndarray, xi: np.ndarray, rp: np.ndarray) -> tuple[np.ndarray, float, float]:
            t0 = time.perf_counter()
            H, f = wdcmm_qp_matrices(J, xi, rp, nu=nu, eta=eta, Lambda=Lambda)
            t1 = time.perf_counter()
            x = cho_solve(cho_factor(H), -f)
            return x, t1 - t0, time.perf_counter() - t1
        return chol_step
    raise KeyError(name)
