"""Tracking-first and time-scaled QP steps against independent references: scipy's bounded-variable
least squares (tracking optimum), HiGHS linear programming (largest progress rate), and the
closed form (no limit active)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog, lsq_linear

import wdcmm_qp as w
from wdcmm_qp.errors import ConfigError
from wdcmm_qp.qp import make_qp_law, metric
from wdcmm_qp.qp.priority import MU_TRACK, TAU_REL, tolerance_rows
from wdcmm_qp.resolution import damped_term, null_space_term, wdcmm_velocity

LAMBDA = np.r_[0.0, 0.0, np.ones(6)]
VMAX = np.r_[4.0, 4.0, np.full(6, 0.3)]


def _law(objective: str, eta: float, *, damper: bool = False, solver: str = "daqp", kappa: float | None = None
         ) -> object:
    qp = {"objective": objective} if kappa is None else {"objective": objective, "tracking_tolerance": kappa}
    tables = {"qp": qp, "solver": {"name": solver},
              "limits": {"wheel_velocity": 4.0, "joint_velocity": 0.3}}
    if damper:
        tables["damper"] = {"floor": 0.5, "gain": 1.0}
    form = w.Formulation("t", law="qp", eta=eta, tables=tables)
    return make_qp_law(form, 8, robot=w.load_robot())


def _states(kin: w.Kinematics, count: int, seed: int) -> list[tuple[w.KinematicState, np.ndarray]]:
    """Random configurations with commanded velocities large enough that eq. (4) often breaks the
    box (so the stages have work to do) and sometimes does not."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        ks = kin.evaluate(np.r_[rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 7)])
        if ks.w > 1e-4:
            out.append((ks, rng.normal(size=3) * rng.choice([0.05, 0.5, 2.0])))
    return out


@pytest.fixture(scope="module")
def states(kin: w.Kinematics) -> list[tuple[w.KinematicState, np.ndarray]]:
    return _states(kin, 120, 21)


@pytest.mark.parametrize("eta", [0.01, 0.0])
def test_tracking_first_is_lexicographic(states, eta: float) -> None:
    """Every step: inside the box exactly; tracking as good as bounded-variable least squares finds
    (stage 1 is optimal), never worse than the weighted QP's; eq. (4) itself when it is feasible."""
    tf, weighted = _law("tracking_first", eta), _law("weighted", eta)
    bound, feasible_seen = 0, 0
    for ks, rp in states:
        x4 = wdcmm_velocity(ks.J, ks.xi, rp, nu=6.0, eta=eta, Lambda=LAMBDA)
        t4 = ks.J @ x4
        x = tf(ks, rp, q=np.zeros(8))
        assert np.all(x >= -VMAX) and np.all(x <= VMAX)
        if np.all(np.abs(x4) <= VMAX):
            feasible_seen += 1
            assert np.array_equal(x, x4)
            continue
        bound += 1
        best = lsq_linear(ks.J, t4, bounds=(-VMAX, VMAX), method="bvls", tol=1e-14, lsmr_tol=None)
        res_tf = np.linalg.norm(ks.J @ x - t4)
        # stage 1 minimises 1/2 ||J d||^2 + mu/2 ||d||^2, so its tracking is within
        # sqrt(r*^2 + mu ||d*||^2) of any optimum d* (here BVLS's); stage 2 keeps it to tau per component
        r_best, d_best = np.sqrt(2 * best.cost), best.x - x4
        slack = np.sqrt(3) * TAU_REL * max(1.0, np.linalg.norm(t4))
        assert res_tf <= np.sqrt(r_best**2 + MU_TRACK * d_best @ d_best) + slack
        x_w = weighted(ks, rp, q=np.zeros(8))
        assert res_tf <= np.linalg.norm(ks.J @ x_w - t4) + np.sqrt(MU_TRACK) * np.linalg.norm(x_w - x4) + slack
        assert tf.last_info["cert_ok"] == 1.0
    assert bound > 20 and feasible_seen > 5  # both branches exercised


def _ball_projection(M: np.ndarray, J: np.ndarray, dlb: np.ndarray, dub: np.ndarray, R: float,
                     cost_scale: float) -> np.ndarray:
    """Independent reference: ``min 1/2 d^T M d`` over the box and the exact ball ``|J d| <= R``, a
    second-order cone program solved by Clarabel's interior-point method (not a QP); the cost is
    divided by ``cost_scale`` (its expected size) for the solver's tolerances."""
    import clarabel

    n = M.shape[0]
    A = sp.vstack([sp.eye(n), -sp.eye(n), sp.csc_matrix(np.vstack([np.zeros((1, n)), -J]))]).tocsc()
    b = np.r_[dub, -dlb, R, np.zeros(3)]
    cones = [clarabel.NonnegativeConeT(2 * n), clarabel.SecondOrderConeT(4)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    sol = clarabel.DefaultSolver(sp.csc_matrix(np.triu(M / cost_scale)), np.zeros(n), A, b, cones, settings).solve()
    assert str(sol.status) in ("Solved", "AlmostSolved"), sol.status
    return np.asarray(sol.x)


def test_tolerance_cube_is_the_largest_inside_the_ball() -> None:
    """The tolerance rows' cube (centred at delta, one axis along delta) touches the ball of radius
    (1 + kappa) |delta| with its farthest corners and lies inside it (checked on all 8 corners)."""
    rng = np.random.default_rng(3)
    J = np.eye(3)
    for kappa in (0.01, 0.2, 1.0, 10.0):
        delta = rng.normal(size=3) * rng.choice([1e-3, 1.0, 50.0])
        C, lc, uc = tolerance_rows(J, delta, kappa, 0.0)
        assert np.allclose(C @ C.T, np.eye(3), atol=1e-14)  # orthonormal rows
        assert np.allclose(C[0], delta / np.linalg.norm(delta))
        corners = [np.linalg.solve(C, np.where(np.array(bits) == 1, uc, lc))
                   for bits in np.ndindex(2, 2, 2)]
        norms = [np.linalg.norm(y) for y in corners]
        R = (1 + kappa) * np.linalg.norm(delta)
        assert max(norms) == pytest.approx(R, rel=1e-12)
        assert np.allclose(np.linalg.solve(C, (lc + uc) / 2), delta)
    C, lc, uc = tolerance_rows(J, np.array([0.3, 0.0, 0.0]), 0.0, 1e-8)  # kappa = 0: the strict slab
    assert np.array_equal(C, J) and np.allclose(uc - lc, 2e-8)


@pytest.mark.parametrize("eta", [0.01, 0.0])
def test_tracking_tolerance_bounds_the_loss(states, eta: float) -> None:
    """With tolerance kappa: tracking at most (1 + kappa) times the best the box allows (scipy BVLS),
    in the box, certified; its eq. (4)-metric cost between the exact ball-constrained optimum
    (Clarabel, second-order cone) and the strict law's; for a huge kappa the weighted QP's step."""
    strict, weighted = _law("tracking_first", eta), _law("weighted", eta)
    laws = {k: _law("tracking_first", eta, kappa=k) for k in (0.2, 1.0)}
    huge = _law("tracking_first", eta, kappa=1e9)
    checked = 0
    for ks, rp in states:
        x4 = wdcmm_velocity(ks.J, ks.xi, rp, nu=6.0, eta=eta, Lambda=LAMBDA)
        if np.all(np.abs(x4) <= VMAX):
            continue
        t4, M = ks.J @ x4, metric(ks.J, eta=eta, Lambda=LAMBDA)
        best = lsq_linear(ks.J, t4, bounds=(-VMAX, VMAX), method="bvls", tol=1e-14, lsmr_tol=None)
        d_best = best.x - x4
        slack = np.sqrt(3) * TAU_REL * max(1.0, np.linalg.norm(t4))
        rho = np.sqrt(2 * best.cost + MU_TRACK * d_best @ d_best) + slack  # stage 1's tracking, at most

        def cost(x: np.ndarray, x4: np.ndarray = x4, M: np.ndarray = M) -> float:
            return 0.5 * float((x - x4) @ M @ (x - x4))

        c_strict = cost(strict(ks, rp, q=np.zeros(8)))
        for kappa, law in laws.items():
            x = law(ks, rp, q=np.zeros(8))
            assert np.all(x >= -VMAX) and np.all(x <= VMAX) and law.last_info["cert_ok"] == 1.0
            R = (1 + kappa) * rho + np.sqrt(3) * slack  # the cube's half-width is at least sqrt(3) tau
            assert np.linalg.norm(ks.J @ x - t4) <= R
            assert cost(x) <= c_strict * (1 + 1e-6) + 1e-14  # the cube contains the strict law's point
            d_ball = _ball_projection(M, ks.J, -VMAX - x4, VMAX - x4, R, max(c_strict, 1e-12))
            assert cost(x4 + d_ball) <= cost(x) * (1 + 1e-6) + 1e-14  # the cube lies inside the ball
        x_w = weighted(ks, rp, q=np.zeros(8))
        assert np.linalg.norm(huge(ks, rp, q=np.zeros(8)) - x_w) <= 1e-6 * max(1.0, np.linalg.norm(x_w))
        checked += 1
    assert checked > 20


@pytest.mark.parametrize("qp, fragment", [
    ({"objective": "tracking_first", "tracking_tolerance": -0.1}, "tracking_tolerance"),
    ({"objective": "tracking_first", "tracking_tolerance": float("nan")}, "tracking_tolerance"),
    ({"objective": "tracking_first", "tracking_tolerance": True}, "tracking_tolerance"),
    ({"objective": "weighted", "tracking_tolerance": 0.2}, "tracking_first"),
    ({"objective": "time_scaled", "tracking_tolerance": 0.2}, "tracking_first"),
])
def test_bad_tracking_tolerance(qp: dict, fragment: str) -> None:
    tables = {"qp": qp, "solver": {"name": "daqp"}, "limits": {"wheel_velocity": 4.0}}
    with pytest.raises(ConfigError, match=fragment):
        make_qp_law(w.Formulation("t", law="qp", tables=tables), 8, robot=w.load_robot())


def test_damper_row_is_held(states) -> None:
    law = _law("tracking_first", 0.01, damper=True)
    for ks, rp in states[:60]:
        law.damper.reset()
        law.damper.w_arm0 = 2.0 * ks.w_arm  # the floor above the current w_arm: the row forces w_arm up
        x = law(ks, rp, q=np.zeros(8))
        a, lower = law.damper.row(ks)
        assert a @ x >= lower - 1e-9 * max(1.0, abs(lower)) or law.last_info["fallback_used"] == 0.0


@pytest.mark.parametrize("eta", [0.01, 0.0])
def test_time_scaled_progress_rate_is_the_largest_feasible(states, eta: float) -> None:
    """sigma of a time-scaled step = max sigma in [0, 1] with the path tracked exactly inside the box
    (HiGHS), and the step tracks the path at that rate."""
    law = _law("time_scaled", eta)
    compared = 0
    for ks, rp in states:
        tangent, feedback = rp, 0.1 * np.tanh(rp)
        p = damped_term(ks.J, tangent, eta=eta, Lambda=LAMBDA)
        q0 = damped_term(ks.J, feedback, eta=eta, Lambda=LAMBDA) + 6.0 * null_space_term(ks.J, ks.xi)
        x, sigma = law.step(ks, tangent, feedback, q=np.zeros(8))
        assert np.all(x >= -VMAX) and np.all(x <= VMAX)
        lp = linprog(np.r_[np.zeros(8), -1.0], A_eq=np.hstack([ks.J, -(ks.J @ p)[:, None]]), b_eq=ks.J @ q0,
                     bounds=[*zip(-VMAX, VMAX, strict=True), (0.0, 1.0)], method="highs")
        if lp.status != 0:  # even sigma = 0 breaks the box: the step leaves the path, by design
            continue
        compared += 1
        assert abs(sigma - lp.x[-1]) <= 1e-6, (sigma, lp.x[-1])
        assert np.linalg.norm(ks.J @ x - ks.J @ (sigma * p + q0)) <= 1e-6 * max(1.0, np.linalg.norm(ks.J @ p))
    assert compared > 60


@pytest.mark.parametrize("table, fragment", [
    ({"objective": "lexicographic"}, "objective"), ({"objective": "weighted", "x": 1}, r"\[qp\]"), (5, r"\[qp\]"),
])
def test_bad_qp_table(table: object, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        make_qp_law(w.Formulation("t", law="qp", tables={"qp": table, "solver": {"name": "daqp"}}), 8)


@pytest.mark.parametrize("damper, fragment", [
    ({"floor": 1.5}, "floor"), ({"gain": 0}, "gain"), ({"gain": float("nan")}, "gain"), ({"flor": 0.5}, "flor"),
    ("on", "table"),
])
def test_bad_damper(damper: object, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        make_qp_law(w.Formulation("t", law="qp", tables={"damper": damper, "solver": {"name": "daqp"}}), 8)


def test_time_scaling_needs_a_path_and_rk4(kin: w.Kinematics) -> None:
    class NoPath(w.CircleTask):
        def reference(self, r0):  # a plain closure: no geometric path
            base = super().reference(r0)
            return lambda t: base(t)

    with pytest.raises(ConfigError, match="geometric path"):
        w.simulate("wmsdm", "wdcmm_qp_timescaled_limits", NoPath(duration=1.0), kinematics=kin)
    with pytest.raises(ConfigError, match="rk4"):
        w.simulate("wmsdm", "wdcmm_qp_timescaled_limits", w.CircleTask(duration=1.0), kinematics=kin,
                   integrator="RK45")


@pytest.mark.parametrize("objective", ["weighted", "tracking_first", "time_scaled"])
def test_non_finite_input_is_refused_before_any_solver(states, objective: str) -> None:
    law = _law(objective, 0.01)
    ks, rp = states[0]
    bad = np.array([np.nan, 0.0, 0.0])
    with pytest.raises(ConfigError, match="not finite"):
        if objective == "time_scaled":
            law.step(ks, bad, rp, q=np.zeros(8))
        else:
            law(ks, bad, q=np.zeros(8))
    with pytest.raises(ConfigError, match="q"):
        law(ks, rp, q=np.full(8, np.inf)) if objective != "time_scaled" else law.step(ks, rp, rp, q=np.full(8, np.inf))


@pytest.mark.parametrize("name", ["wdcmm_qp_priority_limits", "scheme1_qp_priority_limits",
                                  "wdcmm_qp_timescaled_limits"])
def test_no_active_bound_means_the_closed_form_run(kin: w.Kinematics, name: str) -> None:
    """With limits that never bind (and no damper), tracking-first and time-scaled runs are the
    closed-form run to 1e-8 rad (and a time-scaled run never lags)."""
    f = w.load_formulation(name)
    tables = {**f.tables, "limits": {"wheel_velocity": 100.0, "joint_velocity": 50.0}}
    tables.pop("damper", None)
    f = f.with_params(tables=tables)
    closed = "wdcmm" if f.eta > 0 else "scheme1"
    task = w.CircleTask(duration=10.0)
    a = w.simulate("wmsdm", closed, task, kinematics=kin)
    b = w.simulate("wmsdm", f, task, kinematics=kin)
    assert a.q.shape == b.q.shape
    assert np.max(np.abs(a.q - b.q)) <= 1e-8 and np.max(np.abs(a.pose - b.pose)) <= 1e-8
    if "timescaled" in name:
        assert abs(b.events["lag_at_nominal_end_s"]) <= 1e-9 and np.all(b.extra["progress_rate"] == 1.0)
