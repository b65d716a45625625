"""The compiled closed-form kernel against an independent eq. (4) in 40-digit arithmetic.

Reference (mpmath, no code shared with the kernel): paper eq. (4)
``x4 = A^+ b + nu (I - J^+ J) xi``, ``A = [J; eta Lambda]``, ``b = [r'; 0]``, evaluated on the same
J, xi (float64, from :class:`Kinematics`) and r' with 40 significant digits: A^+ b by the normal
equations when A has full column rank (eta > 0), J^+ by ``J^T (J J^T)^{-1}`` when J has full row
rank, and by an SVD with numpy's cut-off (sigma_i > 1e-15 sigma_max) at rank-deficient states.
At 40 digits the normal equations lose cond^2 * 1e-40, far below the 1e-9 asked.

States: 520 seeded random configurations (all angles uniform in [-pi, pi], random r', nu) for
each eta in {0, 1e-6, 1e-2, 1}, plus singular states: theta = 0 (J of rank 2), theta_3 = 0,
theta_5 = 0 and theta_3 = theta_5 = 0 (arm singular). Then the general partitioned forms
(|F| = 0, 1: explicit Lambda) on fewer states, and the degenerate state with parallel wheel
columns, where the kernel must flag and fall back.
"""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest

from wdcmm_qp import Kinematics, load_formulation, load_robot
from wdcmm_qp.kernels.buffer import Buffered
from wdcmm_qp.kernels.closed_form import structure
from wdcmm_qp.kernels.functions import law_kernel
from wdcmm_qp.kernels.law import CompiledClosedForm

ETAS = (0.0, 1e-6, 1e-2, 1.0)
TOL = 1e-9
DPS = 40


def _mp_pinv_svd(M: mp.matrix, vec: mp.matrix) -> mp.matrix:
    U, S, V = mp.svd_r(M)  # M = U diag(S) V
    smax = max(S)
    c = U.T * vec
    y = mp.matrix(len(S), 1)
    for i in range(len(S)):
        if S[i] > mp.mpf("1e-15") * smax:
            y[i] = c[i] / S[i]
    return V.T * y


def _mp_jpinv(Jm: mp.matrix, vec: mp.matrix, full_rank: bool) -> mp.matrix:
    """J^+ vec."""
    if full_rank:
        return Jm.T * mp.lu_solve(Jm * Jm.T, vec)
    return _mp_pinv_svd(Jm, vec)


def eq4_reference(J: np.ndarray, xi: np.ndarray, rp: np.ndarray, nu: float, eta: float,
                  lam: np.ndarray, *, svd: bool = False) -> np.ndarray:
    """Paper eq. (4) in 40-digit arithmetic (see module docstring); ``svd``: A^+ b by an SVD with
    numpy's cut-off (for an A without full column rank)."""
    sv = np.linalg.svd(J, compute_uv=False)
    full_rank = bool(sv[-1] > 1e-10 * sv[0])
    with mp.workdps(DPS):
        m, nq = J.shape
        Jm, xim, rpm = mp.matrix(J.tolist()), mp.matrix(xi.tolist()), mp.matrix(rp.tolist())
        if eta > 0 and svd:
            A = mp.matrix(m + nq, nq)
            b = mp.matrix(m + nq, 1)
            for i in range(m):
                b[i] = rpm[i]
                for j in range(nq):
                    A[i, j] = Jm[i, j]
            for j in range(nq):
                A[m + j, j] = mp.mpf(eta) * mp.mpf(lam[j])
            x0 = _mp_pinv_svd(A, b)
        elif eta > 0:
            D = mp.diag([mp.mpf(eta) * mp.mpf(v) for v in lam])
            AtA = Jm.T * Jm + D.T * D
            x0 = mp.lu_solve(AtA, Jm.T * rpm)
        else:
            x0 = _mp_jpinv(Jm, rpm, full_rank)
        x = x0 + mp.mpf(nu) * (xim - _mp_jpinv(Jm, Jm * xim, full_rank))
        return np.array([float(v) for v in x])


@pytest.fixture(scope="module")
def setup():
    robot = load_robot("wmsdm")
    return robot, Kinematics(robot)


class _Kernel:
    """The kernel called at an explicit r' (lambda_p = 0, rdot_d = r')."""

    def __init__(self, robot, free):
        self.call = Buffered(law_kernel(robot, free).function)
        self.n_q = robot.n_q

    def __call__(self, p, rp, nu, eta, lam_d):
        out = self.call(p, np.r_[np.zeros(3), rp], np.r_[0.0, nu, eta, lam_d])[0]
        return out[5:5 + self.n_q].copy(), float(out[-1])


def _random_states(rng, n, n_arm):
    return [np.r_[rng.normal(size=2), rng.uniform(-math.pi, math.pi, 1 + n_arm)] for _ in range(n)]


def _singular_states(rng, n_arm):
    out = []
    for _ in range(8):
        th = rng.uniform(-math.pi, math.pi, n_arm)
        phi = rng.uniform(-math.pi, math.pi)
        out.append(np.r_[0.0, 0.0, phi, np.zeros(n_arm)])  # theta = 0
        for zero in ((2,), (4,), (2, 4)):
            t = th.copy()
            t[list(zero)] = 0.0
            out.append(np.r_[0.0, 0.0, phi, t])
    return out


def _rel(a, ref):
    return float(np.linalg.norm(a - ref) / np.linalg.norm(ref))


@pytest.mark.parametrize("eta", ETAS)
def test_kernel_matches_independent_eq4(setup, eta):
    robot, kin = setup
    kernel = _Kernel(robot, (0, 1))
    lam = np.r_[0.0, 0.0, np.ones(robot.n_arm)]
    rng = np.random.default_rng(int(1e6 * eta) + 11)
    states = _random_states(rng, 520, robot.n_arm) + _singular_states(rng, robot.n_arm)
    worst = 0.0
    n_rank_deficient = 0
    for p in states:
        ks = kin.evaluate(p)
        rp = rng.normal(size=3)
        nu = float(rng.uniform(0.0, 10.0))
        x, flag = kernel(p, rp, nu, eta, lam[2:])
        assert flag == 0.0
        ref = eq4_reference(ks.J, ks.xi, rp, nu, eta, lam)
        worst = max(worst, _rel(x, ref))
        n_rank_deficient += int(ks.w == 0.0)
    assert n_rank_deficient >= 8  # the theta = 0 states are exactly singular
    assert worst <= TOL, f"eta = {eta}: worst relative error {worst:.3g}"


@pytest.mark.parametrize("lam", [(1.0,) * 8, (0.0,) + (1.0,) * 7, (0.0, 0.0, 0.5, 2.0, 1.0, 3.0, 1.0, 0.25)])
@pytest.mark.parametrize("eta", ETAS)
def test_general_partitions(setup, lam, eta):
    """|F| = 0 and 1 (projector + Jacobi ridge) and non-unit Lambda_D for |F| = 2."""
    robot, kin = setup
    lam = np.array(lam)
    free = tuple(int(i) for i in np.flatnonzero(lam == 0.0))
    kernel = _Kernel(robot, free)
    rng = np.random.default_rng(len(free) * 7 + int(1e6 * eta))
    worst = 0.0
    for p in _random_states(rng, 40, robot.n_arm) + _singular_states(rng, robot.n_arm)[:8]:
        ks = kin.evaluate(p)
        rp = rng.normal(size=3)
        x, flag = kernel(p, rp, 6.0, eta, lam[lam != 0.0])
        assert flag == 0.0
        worst = max(worst, _rel(x, eq4_reference(ks.J, ks.xi, rp, 6.0, eta, lam)))
    assert worst <= TOL, f"Lambda {lam.tolist()}, eta = {eta}: worst relative error {worst:.3g}"


def test_structure_of_the_shipped_formulations(setup):
    robot, _ = setup
    assert structure(load_formulation("wdcmm"), robot.n_q)[0] == (0, 1)
    free, prm = structure(load_formulation("mvn").with_params(nu=5.0, eta=0.3), robot.n_q)
    assert prm[0] == 0.0 and prm[1] == 0.0  # J^+ r': neither nu nor eta
    assert structure(load_formulation("gradient_projection").with_params(eta=0.3), robot.n_q)[1][1] == 0.0


def _wheel_columns_parallel(kin):
    """A state where the two wheel columns of J are parallel (end-effector on the axle line):
    the root in theta_1 of the sine of their angle, by bisection."""
    def sine(th1):
        J = kin.evaluate(np.r_[0.0, 0.0, 0.3, th1, 0.4, 0.5, 0.2, 0.3, 0.1]).J
        return np.cross(J[:, 0], J[:, 1])[2] / (np.linalg.norm(J[:, 0]) * np.linalg.norm(J[:, 1]))
    a, b = -2.0, -1.5
    assert sine(a) * sine(b) < 0
    for _ in range(80):
        m = 0.5 * (a + b)
        a, b = (a, m) if sine(a) * sine(m) <= 0 else (m, b)
    return np.r_[0.0, 0.0, 0.3, 0.5 * (a + b), 0.4, 0.5, 0.2, 0.3, 0.1]


def test_parallel_wheel_columns_flag_and_fall_back(setup):
    robot, kin = setup
    p = _wheel_columns_parallel(kin)
    ks = kin.evaluate(p)
    rp = np.array([0.1, -0.2, 0.05])
    _, flag = _Kernel(robot, (0, 1))(p, rp, 6.0, 0.01, np.ones(6))
    assert flag == 1.0
    law = CompiledClosedForm(robot, "wdcmm")
    x = law.step(p, np.zeros(3), rp)  # lambda_p (r_d - g) added below
    rp_fb = rp + 20.0 * (np.zeros(3) - ks.position)
    ref = eq4_reference(ks.J, ks.xi, rp_fb, 6.0, 0.01, np.r_[0.0, 0.0, np.ones(6)], svd=True)
    assert law.fallbacks == 1
    assert _rel(x, ref) <= TOL
