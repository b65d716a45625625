"""Eq. (4) and its QP over the whole parameter range: eta from 0 to 1 (eta -> 0+ included), random,
nearly singular and exactly singular J, against references that share no code with the library:
the normal equations in 40-digit arithmetic (mpmath) and numpy's SVD pseudoinverse of the stacked A."""

from __future__ import annotations

import mpmath as mp
import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.qp import build_wdcmm_step
from wdcmm_qp.qp.backends import make_backend
from wdcmm_qp.resolution import wdcmm_velocity

LAMBDA = np.r_[0.0, 0.0, np.ones(6)]
ETAS = (0.0, 1e-8, 1e-6, 1e-4, 1e-2, 1.0)
SOLVERS = ("daqp", "quadprog")
N_STATES = 500


def _mp_eq4(J: np.ndarray, xi: np.ndarray, r: np.ndarray, *, nu: float, etas: tuple[float, ...]
            ) -> dict[float, np.ndarray]:
    """Eq. (4) for J of full row rank, by the normal equations at 40 digits (cond(H) ~ 1/eta^2 is
    harmless there): (J^T J + eta^2 Lambda^2)^{-1} J^T r for eta > 0, J^T (J J^T)^{-1} r for eta = 0."""
    with mp.workdps(40):
        Jm, rm, xim = mp.matrix(J.tolist()), mp.matrix(r.tolist()), mp.matrix(xi.tolist())
        JJt = Jm * Jm.T
        null = xim - Jm.T * mp.lu_solve(JJt, Jm * xim)
        JtJ, Jtr = Jm.T * Jm, Jm.T * rm
        out = {}
        for eta in etas:
            if eta == 0.0:
                first = Jm.T * mp.lu_solve(JJt, rm)
            else:
                e2 = mp.mpf(eta) ** 2
                first = mp.lu_solve(JtJ + mp.diag([e2 * float(v) ** 2 for v in LAMBDA]), Jtr)
            out[eta] = np.array([float(v) for v in first + nu * null])
        return out


def _states(kin: w.Kinematics, count: int, seed: int) -> list[tuple[w.KinematicState, np.ndarray]]:
    """Uniformly random configurations (no manipulability filter: nearly singular ones included;
    exactly singular ones are tested separately) and random commanded velocities."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        p = np.r_[rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 7)]
        ks = kin.evaluate(p)
        if np.linalg.svd(ks.J, compute_uv=False)[-1] > 1e-6:
            out.append((ks, rng.normal(size=3) * 0.3))
    return out


@pytest.fixture(scope="module")
def references(kin: w.Kinematics) -> list[tuple[w.KinematicState, np.ndarray, dict[float, np.ndarray]]]:
    return [(ks, rp, _mp_eq4(ks.J, ks.xi, rp, nu=6.0, etas=ETAS)) for ks, rp in _states(kin, N_STATES, 11)]


def _rel(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(x - ref) / max(np.linalg.norm(ref), 1e-300))


@pytest.mark.parametrize("eta", ETAS)
def test_closed_form_matches_extended_precision(references, eta: float) -> None:
    worst = max(_rel(wdcmm_velocity(ks.J, ks.xi, rp, nu=6.0, eta=eta, Lambda=LAMBDA), ref[eta])
                for ks, rp, ref in references)
    assert worst <= 1e-9, f"eta = {eta:g}: worst relative error {worst:.3g}"


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("eta", ETAS)
def test_qp_matches_extended_precision(references, solver: str, eta: float) -> None:
    """Every step's QP, solved by an exact solver on one kept workspace, gives eq. (4) to 1e-9."""
    backend = make_backend(solver, 8)
    worst = 0.0
    for ks, rp, ref in references:
        step = build_wdcmm_step(ks.J, ks.xi, rp, nu=6.0, eta=eta, Lambda=LAMBDA)
        sol = backend.solve(step.problem)
        assert sol.success, f"{solver}, eta = {eta:g}: {sol.status}"
        worst = max(worst, _rel(step.qdot(sol.x), ref[eta]))
    assert worst <= 1e-9, f"{solver}, eta = {eta:g}: worst relative error {worst:.3g}"


def _singular_states(kin: w.Kinematics) -> list[tuple[str, w.KinematicState]]:
    """Arm straight up (theta_2..5 = 0: J itself has rank 2, w = 0) and the stretched arm
    (theta_3 = theta_5 = 0: w_arm = 0), at random platform poses and other joints."""
    rng = np.random.default_rng(5)
    out = [("theta = 0", kin.evaluate(np.zeros(9)))]
    for _ in range(10):
        th = rng.uniform(-np.pi, np.pi, 6)
        th[1:5] = 0.0
        out.append(("theta_2..5 = 0", kin.evaluate(np.r_[rng.uniform(-1, 1, 3), th])))
    for _ in range(20):
        th = rng.uniform(-np.pi, np.pi, 6)
        th[2] = th[4] = 0.0
        out.append(("theta_3 = theta_5 = 0", kin.evaluate(np.r_[rng.uniform(-1, 1, 3), th])))
    return out


def _singular_eq4(J: np.ndarray, xi: np.ndarray, r: np.ndarray, *, nu: float, eta: float) -> np.ndarray:
    """Eq. (4) at a J that may be rank deficient: the null-space term and, for eta = 0, J^+ r' by
    numpy's SVD pseudoinverse (same cut-off); for eta > 0 the first term by the normal equations at
    40 digits (A = [J; eta Lambda] has full column rank, so they are well posed at any precision)."""
    Jp = np.linalg.pinv(J)
    null = xi - Jp @ (J @ xi)
    if eta == 0.0:
        return Jp @ r + nu * null
    with mp.workdps(40):
        Jm = mp.matrix(J.tolist())
        H = Jm.T * Jm + mp.diag([mp.mpf(eta) ** 2 * float(v) ** 2 for v in LAMBDA])
        first = mp.lu_solve(H, Jm.T * mp.matrix(r.tolist()))
    return np.array([float(v) for v in first]) + nu * null


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("eta", ETAS)
def test_exactly_singular_states(kin: w.Kinematics, solver: str, eta: float) -> None:
    """At w = 0 or w_arm = 0 nothing reaches a plain solve: closed form and QP give eq. (4) to 1e-9."""
    backend = make_backend(solver, 8)
    rng = np.random.default_rng(6)
    for label, ks in _singular_states(kin):
        assert (ks.w if label != "theta_3 = theta_5 = 0" else ks.w_arm) < 1e-12, label
        rp = rng.normal(size=3) * 0.3
        ref = _singular_eq4(ks.J, ks.xi, rp, nu=6.0, eta=eta)
        x = wdcmm_velocity(ks.J, ks.xi, rp, nu=6.0, eta=eta, Lambda=LAMBDA)
        assert _rel(x, ref) <= 1e-9, (label, eta)
        step = build_wdcmm_step(ks.J, ks.xi, rp, nu=6.0, eta=eta, Lambda=LAMBDA)
        assert np.all(np.linalg.eigvalsh(step.M) > 0), "the metric must be positive definite"
        sol = backend.solve(step.problem)
        assert sol.success, (label, eta, sol.status)
        assert _rel(step.qdot(sol.x), ref) <= 1e-9, (label, eta)


def test_workspace_history_does_not_change_the_answer(kin: w.Kinematics) -> None:
    """A DAQP workspace set up at eta = 1e-2 and updated to eta = 1e-6 answers as a fresh one."""
    ks, rp = _states(kin, 1, 3)[0]
    kept = make_backend("daqp", 8, warm_start=True)
    kept.solve(build_wdcmm_step(ks.J, ks.xi, rp, nu=6.0, eta=1e-2, Lambda=LAMBDA).problem)
    step = build_wdcmm_step(ks.J, ks.xi, rp, nu=6.0, eta=1e-6, Lambda=LAMBDA)
    a = step.qdot(kept.solve(step.problem).x)
    b = step.qdot(make_backend("daqp", 8).solve(step.problem).x)
    assert np.array_equal(a, b)


@pytest.mark.parametrize("eta", [1e-6, pytest.param(1e-4, marks=pytest.mark.slow)])
def test_whole_circle_run_equals_closed_form(kin: w.Kinematics, eta: float, tmp_path) -> None:
    """The paper's circle with a tiny eta: QP run = closed-form run to 1e-8 rad, every step certified,
    and the certificate saved per step in the run's npz."""
    qp = w.load_formulation("wdcmm_qp").with_params(eta=eta)
    closed = w.load_formulation("wdcmm").with_params(eta=eta)
    a = w.simulate("wmsdm", closed, w.CircleTask(), kinematics=kin)
    b = w.simulate("wmsdm", qp, w.CircleTask(), kinematics=kin)
    assert np.max(np.abs(a.q - b.q)) <= 1e-8 and np.max(np.abs(a.pose - b.pose)) <= 1e-8
    assert np.all(b.extra["cert_ok"] == 1.0) and np.nanmax(b.extra["cert_eq4_distance"]) <= 1e-9
    b.save(tmp_path, "run")
    with np.load(tmp_path / "run.npz") as z:
        assert {"cert_ok", "cert_stationarity", "cert_eq4_distance", "bound_violation"} <= set(z.files)
