"""The acceleration-level law (acc_derivation.md eq. (A4)/(A5)) and its QP (A7) at random states,
against references that share no code with the library: eq. (A4) term by term from the normal
equations at 40 digits (mpmath), and a bounded least-squares solve (scipy) for active bounds."""

from __future__ import annotations

import mpmath as mp
import numpy as np
import pytest
from scipy.optimize import lsq_linear

import wdcmm_qp as w
from wdcmm_qp.acceleration.law import commanded_acceleration, wdcmm_acceleration
from wdcmm_qp.acceleration.qp_law import acceleration_box, build_acceleration_qp
from wdcmm_qp.qp.backends import make_backend
from wdcmm_qp.qp.eq4 import metric
from wdcmm_qp.resolution import damped_term, null_space_term

LAMBDA = np.r_[0.0, 0.0, np.ones(6)]
ETAS = (0.0, 1e-8, 1e-4, 1e-2, 1.0)
N_STATES = 500
NU, KN = 6.0, 10.0


def _mp_a4(J, xi, qdot, a_task, *, etas) -> dict[float, np.ndarray]:
    """Eq. (A4), ``P a + k_n (P J q' + nu N_J xi - q')``, with P by the normal equations at 40 digits:
    ``(J^T J + eta^2 Lambda^2)^{-1} J^T`` (eta > 0) or ``J^T (J J^T)^{-1}`` (eta = 0)."""
    with mp.workdps(40):
        Jm, xim, qm, am = (mp.matrix(v.tolist()) for v in (J, xi, qdot, a_task))
        JJt_inv = mp.inverse(Jm * Jm.T)
        null = xim - Jm.T * (JJt_inv * (Jm * xim))
        out = {}
        for eta in etas:
            if eta == 0.0:
                P = Jm.T * JJt_inv
            else:
                e2 = mp.mpf(eta) ** 2
                P = mp.inverse(Jm.T * Jm + mp.diag([e2 * float(v) ** 2 for v in LAMBDA])) * Jm.T
            y = P * am + KN * (P * (Jm * qm) + NU * null - qm)
            out[eta] = np.array([float(v) for v in y])
        return out


@pytest.fixture(scope="module")
def cases(kin):
    """Random configurations (J of full row rank, not filtered for manipulability), velocities and
    task accelerations."""
    rng = np.random.default_rng(77)
    out = []
    while len(out) < N_STATES:
        p = np.r_[rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 7)]
        ks = kin.evaluate(p)
        if np.linalg.svd(ks.J, compute_uv=False)[-1] > 1e-6:
            out.append((ks, rng.uniform(-1, 1, 8), rng.normal(size=3)))
    return out


#: States checked against the 40-digit reference in the default suite (all N_STATES with -m slow).
N_REFERENCE = 100


@pytest.fixture(scope="module")
def references(cases):
    refs = [_mp_a4(ks.J, ks.xi, qd, a, etas=ETAS) for ks, qd, a in cases[:N_REFERENCE]]
    return {eta: [r[eta] for r in refs] for eta in ETAS}


@pytest.fixture(scope="module")
def all_references(cases):
    refs = [_mp_a4(ks.J, ks.xi, qd, a, etas=ETAS) for ks, qd, a in cases]
    return {eta: [r[eta] for r in refs] for eta in ETAS}


def _rel(x, ref) -> float:
    return float(np.linalg.norm(x - ref) / max(1.0, float(np.linalg.norm(ref))))


def _closed_form_errors(cases, refs, eta) -> float:
    return max(_rel(wdcmm_acceleration(ks.J, ks.xi, qd, a, nu=NU, eta=eta, Lambda=LAMBDA, kn=KN), ref)
               for (ks, qd, a), ref in zip(cases, refs, strict=False))


@pytest.mark.parametrize("eta", ETAS)
def test_closed_form_matches_extended_precision(cases, references, eta):
    worst = _closed_form_errors(cases, references[eta], eta)
    assert worst <= 1e-9, worst


@pytest.mark.slow
@pytest.mark.parametrize("eta", ETAS)
def test_closed_form_matches_extended_precision_at_every_state(cases, all_references, eta):
    worst = _closed_form_errors(cases, all_references[eta], eta)
    assert worst <= 1e-9, worst


@pytest.mark.parametrize("solver", ["daqp", "quadprog"])
@pytest.mark.parametrize("eta", ETAS)
def test_qp_matches_closed_form_and_extended_precision(cases, references, solver, eta):
    """No bound active: the deviation-form QP, solved on one kept workspace, is the closed form
    (at every state) and the 40-digit reference (at the first N_REFERENCE)."""
    backend = make_backend(solver, 8)
    worst_cf = worst_mp = 0.0
    for i, (ks, qd, a) in enumerate(cases):
        prob, y = build_acceleration_qp(ks.J, ks.xi, qd, a, nu=NU, eta=eta, Lambda=LAMBDA, kn=KN)
        sol = backend.solve(prob)
        assert sol.success, sol.status
        x = y + sol.x
        worst_cf = max(worst_cf, _rel(x, y))
        if i < N_REFERENCE:
            worst_mp = max(worst_mp, _rel(x, references[eta][i]))
    assert worst_cf <= 1e-9 and worst_mp <= 1e-9, (worst_cf, worst_mp)


def test_textbook_form_meets_the_closed_form_to_its_conditioning(cases):
    backend = make_backend("daqp", 8)
    worst = 0.0
    for ks, qd, a in cases[:100]:
        prob, y = build_acceleration_qp(ks.J, ks.xi, qd, a, nu=NU, eta=0.01, Lambda=LAMBDA, kn=KN, form="textbook")
        sol = backend.solve(prob)
        worst = max(worst, _rel(sol.x, y))
    assert worst <= 1e-9, worst


def test_task_and_self_motion_parts(cases):
    """Scheme 1 (eta = 0): J q'' = a_task exactly and N_J q'' = k_n N_J (nu xi - q') (eq. (A6));
    eq. (A5) equals eq. (A4) written term by term."""
    for ks, qd, a in cases[:100]:
        J = ks.J
        y = wdcmm_acceleration(J, ks.xi, qd, a, nu=NU, eta=0.0, Lambda=LAMBDA, kn=KN)
        np.testing.assert_allclose(J @ y, a, atol=1e-11 * max(1.0, float(np.abs(y).max())))
        np.testing.assert_allclose(null_space_term(J, y), KN * null_space_term(J, NU * ks.xi - qd), atol=1e-10)
        for eta in (0.01, 1.0):
            y = wdcmm_acceleration(J, ks.xi, qd, a, nu=NU, eta=eta, Lambda=LAMBDA, kn=KN)
            terms = damped_term(J, a, eta=eta, Lambda=LAMBDA) + KN * (
                damped_term(J, J @ qd, eta=eta, Lambda=LAMBDA) + NU * null_space_term(J, ks.xi) - qd)
            np.testing.assert_allclose(y, terms, atol=1e-11 * max(1.0, float(np.abs(y).max())))


def test_commanded_acceleration():
    a = commanded_acceleration(np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), np.zeros(3),
                               np.zeros(3), kp=4.0, kv=2.0)
    np.testing.assert_array_equal(a, [1.0, 2.0, 4.0])


def test_box_keeps_the_next_velocity_inside():
    rng = np.random.default_rng(5)
    vmax, amax, dt = np.r_[4.0, 4.0, np.full(6, 0.3)], np.ones(8), 0.01
    for _ in range(200):
        qd = rng.uniform(-1, 1, 8) * vmax
        lb, ub = acceleration_box(qd, dt, acc_max=amax, vel_max=vmax)
        assert np.all(lb <= 0.0) and np.all(ub >= 0.0)  # q'' = 0 is always allowed inside the limits
        for x in (lb, ub):
            assert np.all(np.abs(x) <= amax + 1e-15) and np.all(np.abs(qd + dt * x) <= vmax + 1e-15)


def test_constrained_step_against_bounded_least_squares(cases):
    """With active bounds the QP is the M-metric projection of y onto the box: against scipy's
    bounded-variable least squares on ``min ||L^T (x - y)||``, M = L L^T."""
    backend = make_backend("daqp", 8, settings={"primal_tol": 1e-9})
    vmax, amax, dt = np.r_[4.0, 4.0, np.full(6, 0.3)], np.full(8, 0.5), 0.01
    active = 0
    for ks, qd, a in cases[:150]:
        qd = np.clip(qd, -vmax, vmax)
        lb, ub = acceleration_box(qd, dt, acc_max=amax, vel_max=vmax)
        prob, y = build_acceleration_qp(ks.J, ks.xi, qd, a, nu=NU, eta=0.01, Lambda=LAMBDA, kn=KN, lb=lb, ub=ub)
        sol = backend.solve(prob)
        x = np.clip(y + sol.x, lb, ub)
        L = np.linalg.cholesky(metric(ks.J, eta=0.01, Lambda=LAMBDA))
        ref = lsq_linear(L.T, L.T @ y, bounds=(lb, ub), method="bvls", tol=1e-14).x
        cost = lambda v, y=y, M=L @ L.T: float((v - y) @ M @ (v - y))  # noqa: E731
        assert cost(x) <= cost(ref) * (1 + 1e-7) + 1e-14
        assert np.all(x >= lb) and np.all(x <= ub)
        active += int(np.any(np.isclose(x, lb) | np.isclose(x, ub)))
    assert active >= 100, active  # the test exercises active bounds


def test_velocity_level_formulations_are_refused():
    from wdcmm_qp.acceleration.make import make_acceleration_law

    with pytest.raises(w.ConfigError, match="velocity-level"):
        make_acceleration_law(w.load_formulation("wdcmm"), 8)
    with pytest.raises(w.ConfigError, match="acc_wdcmm"):
        w.simulate("wmsdm", "acc_wdcmm")
