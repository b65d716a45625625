"""The QP of formulations/qp_derivation.md reproduces paper eq. (4) exactly."""

from __future__ import annotations

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.qp import build_wdcmm_qp, build_wdcmm_step
from wdcmm_qp.qp.backends import available_solvers, is_exact, make_backend

EXACT = [s for s in available_solvers() if is_exact(s)]
LAMBDA = np.r_[0.0, 0.0, np.ones(6)]


@pytest.fixture(scope="module")
def kin() -> w.Kinematics:
    return w.Kinematics(w.load_robot())


def _random_states(kin: w.Kinematics, count: int, seed: int) -> list[w.KinematicState]:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        p = np.r_[rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 7)]
        ks = kin.evaluate(p)
        if ks.w > 1e-4:  # away from singularities, where eq. (4) itself is well defined
            out.append(ks)
    return out


def _trajectory_states(kin: w.Kinematics) -> list[tuple[w.KinematicState, np.ndarray]]:
    """(state, r') at every 25th recorded step of both paper tasks under Scheme 2 and Scheme 1."""
    out = []
    for task in (w.CircleTask(), w.VTask()):
        for form in ("wdcmm", "scheme1"):
            res = w.simulate("wmsdm", form, task, kinematics=kin, dt=0.02)
            ref = task.reference(res.r[0])
            for k in range(0, len(res.t), 25):
                p = np.r_[res.pose[k], res.q[k, 2:]]
                ks = kin.evaluate(p)
                r_d, v_d = ref(float(res.t[k]))
                out.append((ks, v_d + 20.0 * (r_d - ks.position)))
    return out


def test_there_is_an_exact_solver() -> None:
    assert EXACT, f"no exact (active-set) QP solver installed; installed: {available_solvers()}"


@pytest.mark.parametrize("eta", [0.01, 0.0, 0.3])
@pytest.mark.parametrize("nu", [6.0, 0.0])
def test_unconstrained_minimizer_is_eq4(kin: w.Kinematics, eta: float, nu: float) -> None:
    """H^{-1}(-f) = eq. (4) at 120 random non-singular configurations, rel. error <= 1e-9."""
    rng = np.random.default_rng(1)
    worst = 0.0
    for ks in _random_states(kin, 120, seed=2):
        rp = rng.normal(size=3) * 0.3
        prob = build_wdcmm_qp(ks.J, ks.xi, rp, nu=nu, eta=eta, Lambda=LAMBDA, with_reference=True)
        x4 = w.wdcmm_velocity(ks.J, ks.xi, rp, nu=nu, eta=eta, Lambda=LAMBDA)
        worst = max(worst, np.linalg.norm(prob.reference - x4) / np.linalg.norm(x4))
        assert np.all(np.linalg.eigvalsh(prob.H) > 0), "H must be positive definite"
    assert worst <= 1e-9, worst


@pytest.mark.parametrize("solver", EXACT)
@pytest.mark.parametrize("eta", [0.01, 0.0])
def test_exact_solvers_match_eq4_random(kin: w.Kinematics, solver: str, eta: float) -> None:
    backend = make_backend(solver, 8)
    rng = np.random.default_rng(3)
    worst = 0.0
    for ks in _random_states(kin, 100, seed=4):
        rp = rng.normal(size=3) * 0.3
        prob = build_wdcmm_qp(ks.J, ks.xi, rp, nu=6.0, eta=eta, Lambda=LAMBDA)
        sol = backend.solve(prob)
        assert sol.success, sol.status
        x4 = w.wdcmm_velocity(ks.J, ks.xi, rp, nu=6.0, eta=eta, Lambda=LAMBDA)
        worst = max(worst, np.linalg.norm(sol.x - x4) / np.linalg.norm(x4))
    assert worst <= 1e-9, f"{solver}: worst relative error {worst:.3g}"


@pytest.mark.parametrize("solver", EXACT)
def test_exact_solvers_match_eq4_along_paper_trajectories(kin: w.Kinematics, solver: str) -> None:
    backend = make_backend(solver, 8)
    worst = 0.0
    states = _trajectory_states(kin)
    assert len(states) > 100
    for ks, rp in states:
        for eta in (0.01, 0.0):
            prob = build_wdcmm_qp(ks.J, ks.xi, rp, nu=6.0, eta=eta, Lambda=LAMBDA)
            sol = backend.solve(prob)
            assert sol.success, sol.status
            x4 = w.wdcmm_velocity(ks.J, ks.xi, rp, nu=6.0, eta=eta, Lambda=LAMBDA)
            worst = max(worst, np.linalg.norm(sol.x - x4) / np.linalg.norm(x4))
    assert worst <= 1e-9, f"{solver}: worst relative error {worst:.3g}"


@pytest.mark.parametrize("closed, qp, task", [("wdcmm", "wdcmm_qp", "circle"), ("scheme1", "scheme1_qp", "v")])
def test_qp_trajectory_equals_closed_form(kin: w.Kinematics, closed: str, qp: str, task: str) -> None:
    """A whole simulated run with the QP law equals the closed-form run to 1e-8 m / 1e-8 rad."""
    solver = EXACT[0]
    t = w.make_task(task)
    a = w.simulate("wmsdm", closed, t, kinematics=kin)
    b = w.simulate("wmsdm", qp, t, kinematics=kin, law_options={"solver": solver})
    assert np.max(np.abs(a.pose[:, :2] - b.pose[:, :2])) <= 1e-8
    assert np.max(np.abs(a.pose[:, 2] - b.pose[:, 2])) <= 1e-8
    assert np.max(np.abs(a.q - b.q)) <= 1e-8
    assert np.max(np.abs(a.r - b.r)) <= 1e-8
    assert b.metrics["solver_success_rate"] == 1.0
    assert set(b.extra) >= {"solver_status", "solve_time", "build_time", "setup_time", "bound_violation"}


def test_eq4_is_discontinuous_at_eta_zero(kin: w.Kinematics) -> None:
    """eta -> 0+ gives the Lambda-weighted solution argmin ||Lambda x|| s.t. J x = r', not J^+ r'."""
    task = w.CircleTask()
    ks = kin.evaluate(task.initial_p(6))
    _, rp = task.reference(ks.position)(7.5)
    J = ks.J
    K = np.block([[np.diag(LAMBDA**2), J.T], [J, np.zeros((3, 3))]])
    x_lam = np.linalg.solve(K, np.r_[np.zeros(8), rp])[:8]
    x0 = np.linalg.pinv(J) @ rp
    gaps = []
    for eta in (1e-2, 1e-4, 1e-6):
        x = w.wdcmm_velocity(J, ks.xi, rp, nu=0.0, eta=eta, Lambda=LAMBDA)
        gaps.append(np.linalg.norm(x - x_lam))
        assert np.linalg.norm(x - x0) > 1.0  # far from J^+ r' however small eta is
    assert gaps[0] < 1e-4 and gaps[1] < 1e-8 and gaps[2] < 1e-11  # converges as O(eta^2)
    assert np.allclose(w.wdcmm_velocity(J, ks.xi, rp, nu=0.0, eta=0.0, Lambda=LAMBDA), x0, atol=1e-12)
    # and the QP (deviation form, solved by every exact solver) reproduces both sides, however small eta
    x_tiny = w.wdcmm_velocity(J, ks.xi, rp, nu=0.0, eta=1e-8, Lambda=LAMBDA)
    assert np.linalg.norm(x_tiny - x_lam) < 1e-12
    for solver in EXACT:
        for eta, target in ((1e-8, x_tiny), (0.0, x0)):
            step = build_wdcmm_step(J, ks.xi, rp, nu=0.0, eta=eta, Lambda=LAMBDA)
            sol = make_backend(solver, 8).solve(step.problem)
            assert sol.success, sol.status
            assert np.linalg.norm(step.qdot(sol.x) - target) <= 1e-9 * np.linalg.norm(target)
