"""The stage QP of :mod:`wdcmm_qp.kernels.stage_qp` against the generic backend and certificate."""

from __future__ import annotations

import numpy as np
import pytest

from wdcmm_qp.kernels.stage_qp import certificate_function, stage_function
from wdcmm_qp.qp.backends import make_backend
from wdcmm_qp.qp.problem import QPProblem
from wdcmm_qp.qp.step_certificate import certify

N, M = 5, 4


def _problem(seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    B = rng.standard_normal((N, N))
    H = B @ B.T + 0.1 * np.eye(N)
    f = rng.standard_normal(N)
    A = rng.standard_normal((M, N))
    lba, uba = np.r_[np.zeros(3), -0.1], np.r_[np.zeros(3), np.inf]  # three equalities, one side row
    x0 = 0.1 * rng.standard_normal(N)
    return H, f, np.full(N, -0.3), np.full(N, 0.3), A, lba, uba, x0


@pytest.fixture(scope="module")
def stage():
    return stage_function(N, M, {"primal_tol": 1e-9}, "stage_test")


@pytest.mark.parametrize("seed", range(4))
def test_stage_matches_backend_and_certificate(stage, seed):
    H, f, lb, ub, A, lba, uba, x0 = _problem(seed)
    out = [np.array(v).ravel() for v in stage(H, f, lb, ub, A, lba, uba, x0, max(1.0, np.abs(x0).max()))]
    x, d, y_box, y_rows, primal, rows, stat, _ = out
    prob = QPProblem(H, f, lb - x0, ub - x0, C=A, lc=lba, uc=uba)
    sol = make_backend("daqp", N, settings={"primal_tol": 1e-9}).solve(prob)
    assert sol.success
    xp = np.minimum(np.maximum(x0 + sol.x, lb), ub)
    np.testing.assert_allclose(x, xp, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(d, x - x0)
    ref = certify(prob, xp - x0, x4=x0, stationarity_tol=1e-8, eq4=False)
    assert ref.ok and primal[0] <= 1e-12 and rows[0] <= 1e-9 and stat[0] <= 1e-12
    # the multipliers: signs of their sides, and the KKT residual they leave is the reported one
    assert np.all(y_rows[3:] <= 0.0)  # a lower side only
    g = H @ d + f + y_box + A.T @ y_rows
    scale = max(np.abs(H).sum(axis=1).max() * max(1.0, np.abs(x0).max(), np.abs(d).max()), np.abs(f).max())
    assert np.abs(g).max() / scale == pytest.approx(stat[0], rel=1e-6, abs=1e-15)  # rounding of the sums


def test_certificate_rejects_a_wrong_point():
    """At a feasible point that is not optimal the certificate's stationarity is large; a point off
    the rows shows its violation."""
    H, f, lb, ub, A, lba, uba, _ = _problem(7)
    cert = certificate_function(N, M, "cert_test")
    x = np.linalg.lstsq(A[:3], np.zeros(3), rcond=None)[0]  # zero: feasible for the equalities
    out = [float(np.array(v).ravel()[0]) if np.array(v).size == 1 else np.array(v).ravel()
           for v in cert(H, f, lb, ub, A, lba, uba, 1.0, x, np.zeros(N), np.zeros(M))]
    assert out[4] > 1e-3  # stat: H 0 + f = f, no multiplier
    out2 = cert(H, f, lb, ub, A, lba, uba, 1.0, np.full(N, 0.5), np.zeros(N), np.zeros(M))
    assert float(out2[2]) == pytest.approx(0.2) and float(out2[3]) > 0.0  # box and row violations


def test_an_ill_scaled_progress_stage_is_solved_to_rounding(stage):
    """A progress-stage-like QP (Hessian 1e-6 B B^T, a unit linear cost, three equality rows, a
    far-away box): the polished point certifies at rounding and matches the Python backend."""
    rng = np.random.default_rng(3)
    B = rng.standard_normal((N, N))
    H = 1e-6 * (B @ B.T + 0.1 * np.eye(N))
    f = np.r_[np.zeros(N - 1), 1.0]
    A = rng.standard_normal((M, N))
    lb, ub = np.r_[np.full(N - 1, -300.0), 0.0], np.r_[np.full(N - 1, -290.0), 1.0]
    lb[1], ub[1] = -1.0, 1.0
    feasible = np.r_[np.full(N - 1, -295.0), 0.5]
    feasible[1] = 0.0
    lba, uba = np.r_[A[:3] @ feasible, -1e4], np.r_[A[:3] @ feasible, np.inf]  # a point satisfies all
    out = [np.array(v).ravel() for v in stage(H, f, lb, ub, A, lba, uba, np.zeros(N), 1.0)]
    prob = QPProblem(H, f, lb, ub, C=A, lc=lba, uc=uba)
    sol = make_backend("daqp", N, settings={"primal_tol": 1e-9}).solve(prob)
    assert sol.success
    ref = np.minimum(np.maximum(sol.x, lb), ub)
    assert out[6][0] <= 1e-12 and out[5][0] <= 1e-9  # stationarity (the law asks 1e-8), rows
    assert np.abs(out[0] - ref).max() <= 1e-8 * max(1.0, np.abs(ref).max())
