"""Closed-form laws: paper eq. (2) and eq. (4), recomputed independently with numpy.

Eq. (4): qdot = [J; eta Lambda]^+ [r'; 0] + nu (I - J^+ J) xi, r' = rdot_d + lambda_p (r_d - g(p)).
The reference below uses ``numpy.linalg.lstsq`` (SVD, minimum-norm least squares) for the first
term, not the library's ``pinv`` of the stacked matrix.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from wdcmm_qp import ClosedFormLaw, Formulation, VTask, load_formulation, simulate
from wdcmm_qp.laws import null_space_projector, wdcmm_velocity


def eq4(J, xi, r_prime, *, nu, eta, Lambda):
    """Paper eq. (4), independent of wdcmm_qp.laws."""
    nq = J.shape[1]
    A = np.vstack([J, eta * np.diag(Lambda)])
    b = np.r_[r_prime, np.zeros(nq)]
    first = np.linalg.lstsq(A, b, rcond=None)[0]
    Jp = np.linalg.lstsq(J, np.eye(J.shape[0]), rcond=None)[0]  # J^+ (J full row rank)
    return first + nu * (np.eye(nq) - Jp @ J) @ xi


def eq2(J, xi, r_prime, *, nu):
    """Paper eq. (2): J^+ r' + nu (I - J^+ J) xi, with J^+ = J^T (J J^T)^{-1} (J full row rank)."""
    Jp = J.T @ np.linalg.inv(J @ J.T)
    return Jp @ r_prime + nu * (np.eye(J.shape[1]) - Jp @ J) @ xi


@pytest.fixture(scope="module")
def cases(kin, tools):
    """(KinematicState, r') at 40 random non-singular states, r' ~ N(0, 0.3^2) m/s."""
    rng = np.random.default_rng(4242)
    return [(kin.evaluate(p), rng.normal(scale=0.3, size=3)) for p in tools.sample_states(kin, 40, seed=99)]


def check_recorded_qdot_satisfies_eq4(res, task, kin, form, tools) -> float:
    """Max over every recorded state of ||qdot_recorded - eq4|| (absolute, rad/s); also checks the
    state reconstruction (p from pose and q; r, w, w_arm as recorded)."""
    robot = kin.robot
    Lambda = form.Lambda_diag(robot.n_q)
    ref = task.reference(res.r[0])
    c = tools.wheel_factor(robot)
    worst = 0.0
    for k in range(len(res.t)):
        p = np.r_[res.pose[k], res.q[k, 2:]]
        ks = kin.evaluate(p)
        np.testing.assert_allclose(ks.position, res.r[k], rtol=0, atol=1e-14)
        assert ks.w == pytest.approx(res.w[k], rel=1e-12) and ks.w_arm == pytest.approx(res.w_arm[k], rel=1e-12)
        # the wheels are consistent with the heading: phi - phi0 = r/(2b) (phi_r - phi_l)
        assert res.pose[k, 2] - task.phi0 == pytest.approx(c * (res.q[k, 1] - res.q[k, 0]), abs=1e-10)
        r_d, rdot_d = ref(float(res.t[k]))
        np.testing.assert_allclose(res.r_d[k], r_d, rtol=0, atol=1e-14)
        r_prime = rdot_d + form.lambda_p * (r_d - ks.position)
        expected = eq4(ks.J, ks.xi, r_prime, nu=form.nu, eta=form.eta, Lambda=Lambda)
        worst = max(worst, float(np.linalg.norm(res.qdot[k] - expected)))
    return worst


def test_recorded_qdot_satisfies_eq4_scheme2_circle(circle_scheme2, kin, tools, record_property):
    task, res = circle_scheme2
    form = load_formulation("wdcmm")
    assert (form.nu, form.eta, form.lambda_p) == (6.0, 0.01, 20.0)
    worst = check_recorded_qdot_satisfies_eq4(res, task, kin, form, tools)
    record_property("max_abs_dev_recorded_qdot_vs_eq4", worst)
    assert len(res.t) == 3001
    assert worst <= 1e-9, worst
    assert np.abs(res.qdot).max() > 1e-2  # the run moved: the comparison is not vacuous


def test_recorded_qdot_satisfies_eq4_other_parameters(robot, kin, tools):
    """A short V path with other gains and an explicit Lambda (wheels damped a little too)."""
    form = Formulation(name="custom", law="wdcmm", nu=3.0, eta=0.05, lambda_p=10.0,
                       Lambda=(0.1, 0.1, 1, 2, 1, 1, 1, 1))
    task = VTask(duration=2.0, length=0.3)
    res = simulate(robot, form, task, kinematics=kin, dt=0.01)
    worst = check_recorded_qdot_satisfies_eq4(res, task, kin, form, tools)
    assert worst <= 1e-9, worst
    # eq. (4) with the default parameters would give a different qdot: the check discriminates
    other = check_recorded_qdot_satisfies_eq4(res, task, kin, load_formulation("wdcmm"), tools)
    assert other > 1e-4


def test_scheme1_equals_eq2(cases, robot):
    form = load_formulation("scheme1")
    assert (form.nu, form.eta) == (6.0, 0.0)
    law = ClosedFormLaw(form, robot.n_q)
    gp = ClosedFormLaw(load_formulation("gradient_projection"), robot.n_q)
    for ks, rp in cases:
        expected = eq2(ks.J, ks.xi, rp, nu=6.0)
        got = law(ks, rp)
        assert np.linalg.norm(got - expected) <= 1e-10 * max(1.0, np.linalg.norm(expected))
        assert np.linalg.norm(gp(ks, rp) - expected) <= 1e-10 * max(1.0, np.linalg.norm(expected))
        # and it is eq. (4) with eta = 0
        e4 = eq4(ks.J, ks.xi, rp, nu=6.0, eta=0.0, Lambda=form.Lambda_diag(robot.n_q))
        assert np.linalg.norm(got - e4) <= 1e-10 * max(1.0, np.linalg.norm(expected))


def test_mvn_exact_and_minimal_norm(cases, robot):
    law = ClosedFormLaw(load_formulation("mvn"), robot.n_q)
    rng = np.random.default_rng(5)
    for ks, rp in cases:
        qd = law(ks, rp)
        np.testing.assert_allclose(ks.J @ qd, rp, rtol=0, atol=1e-12 * max(1.0, np.linalg.norm(rp)))
        N = scipy.linalg.null_space(ks.J)  # (8, 5) orthonormal basis of ker J
        assert N.shape == (8, 5)
        # minimal norm <=> orthogonal to ker J
        assert np.linalg.norm(N.T @ qd) <= 1e-12 * np.linalg.norm(qd)
        for _ in range(5):
            other = qd + N @ rng.normal(scale=0.1, size=5)  # another exact solution
            np.testing.assert_allclose(ks.J @ other, rp, atol=1e-12)
            assert np.linalg.norm(other) > np.linalg.norm(qd)
        np.testing.assert_allclose(qd, np.linalg.lstsq(ks.J, rp, rcond=None)[0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("eta", [0.01, 0.1, 1.0])
@pytest.mark.parametrize("Lambda", ["arm", (0.5, 0.5, 1.0, 2.0, 3.0, 1.0, 1.0, 0.25)])
def test_wdcmm_first_term_is_damped_least_squares(cases, robot, eta, Lambda):
    """For eta > 0, [J; eta Lambda]^+ [r'; 0] = (J^T J + eta^2 Lambda^2)^{-1} J^T r'."""
    form = Formulation(name="t", law="wdcmm", nu=0.0, eta=eta, Lambda=Lambda)
    L = form.Lambda_diag(robot.n_q)
    law = ClosedFormLaw(form, robot.n_q)
    for ks, rp in cases:
        J = ks.J
        expected = np.linalg.solve(J.T @ J + eta**2 * np.diag(L) ** 2, J.T @ rp)
        got = law(ks, rp)  # nu = 0: the first term only
        assert np.linalg.norm(got - expected) <= 1e-10 * np.linalg.norm(expected)
        # the damping costs tracking accuracy (J qdot != r'), more for larger eta
        assert np.linalg.norm(J @ got - rp) > 0


def test_wdcmm_null_space_term(cases, robot):
    """eq. (4) - first term = nu (I - J^+ J) xi, which does not move the end-effector."""
    nu, eta = 6.0, 0.01
    L = np.r_[0.0, 0.0, np.ones(6)]
    for ks, rp in cases:
        full = wdcmm_velocity(ks.J, ks.xi, rp, nu=nu, eta=eta, Lambda=L)
        first = wdcmm_velocity(ks.J, ks.xi, rp, nu=0.0, eta=eta, Lambda=L)
        hom = full - first
        N = scipy.linalg.null_space(ks.J)
        np.testing.assert_allclose(hom, nu * N @ (N.T @ ks.xi), rtol=0, atol=1e-10 * max(1, np.linalg.norm(hom)))
        np.testing.assert_allclose(ks.J @ hom, 0.0, atol=1e-10 * max(1, np.linalg.norm(hom)))
        P = null_space_projector(ks.J)
        np.testing.assert_allclose(P, N @ N.T, atol=1e-12)


def test_small_eta_limit_is_the_lambda_weighted_solution(cases, robot):
    """As eta -> 0+, the first term of eq. (4) tends to argmin ||Lambda qdot|| s.t. J qdot = r' (KKT
    solve below), NOT to J^+ r': with Lambda = diag(0, 0, 1, ..., 1) the wheels are undamped, so the
    limit moves the platform as much as it can and eq. (4) is discontinuous at eta = 0 (where it is
    eq. (2), test_scheme1_equals_eq2)."""
    L = np.r_[0.0, 0.0, np.ones(6)]
    for ks, rp in cases[:10]:
        J = ks.J
        K = np.block([[np.diag(L) ** 2, J.T], [J, np.zeros((3, 3))]])
        limit = np.linalg.solve(K, np.r_[np.zeros(8), rp])[:8]
        np.testing.assert_allclose(J @ limit, rp, atol=1e-12)
        diffs = [np.linalg.norm(wdcmm_velocity(J, ks.xi, rp, nu=0.0, eta=eta, Lambda=L) - limit)
                 for eta in (1e-2, 1e-3, 1e-4)]
        assert diffs[0] > diffs[1] > diffs[2]
        assert diffs[2] < 1e-6 * np.linalg.norm(limit)
        # the limit differs from the minimum-norm solution of eq. (2)/mvn
        assert np.linalg.norm(limit - np.linalg.pinv(J) @ rp) > 1e-3 * np.linalg.norm(limit)


def test_shipped_formulations_match_table_I(robot):
    s1, s2 = load_formulation("scheme1"), load_formulation("scheme2")
    assert (s1.law, s1.nu, s1.eta, s1.lambda_p) == ("wdcmm", 6.0, 0.0, 20.0)
    assert (s2.law, s2.nu, s2.eta, s2.lambda_p) == ("wdcmm", 6.0, 0.01, 20.0)
    np.testing.assert_array_equal(s2.Lambda_diag(8), [0, 0, 1, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(s2.Lambda_diag(9), [0, 0, 1, 1, 1, 1, 1, 1, 1])
    assert load_formulation("wdcmm").to_dict()["eta"] == s2.eta
    assert math.isclose(load_formulation("mvn").lambda_p, 20.0)


def test_clipped_law_refuses_an_eq4_that_overflows() -> None:
    """A finite r' too large for double precision makes eq. (4) non-finite; the clipped law says so
    (a ConfigError naming r_prime) instead of clipping a NaN into the box (np.maximum keeps NaN)."""
    import wdcmm_qp as w
    from wdcmm_qp.errors import ConfigError

    robot = w.load_robot("wmsdm")
    law = w.make_law(w.load_formulation("wdcmm_clipped"), robot.n_q, robot=robot)
    p = w.CircleTrajectory().initial_p(robot.n_arm)
    ks = w.Kinematics(robot).evaluate(p)
    q = np.r_[0.0, 0.0, p[3:]]
    with pytest.raises(ConfigError) as err:
        law(ks, np.array([1.7e308, 1.6, -1.2]), q=q, qdot_prev=None)
    assert err.value.name == "r_prime"
    x = law(ks, np.array([0.1, 0.0, 0.0]), q=q, qdot_prev=None)
    assert np.all(np.isfinite(x))
