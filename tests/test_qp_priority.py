"""Tracking-first and time-scaled QP steps against independent references: scipy's bounded-variable
least squares (tracking optimum), HiGHS linear programming (largest progress rate), and the
closed form (no limit active)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog, lsq_linear

import wdcmm_qp as w
from wdcmm_qp.errors import ConfigError
from wdcmm_qp.qp import make_qp_law
from wdcmm_qp.qp.priority import MU_TRACK, TAU_REL
from wdcmm_qp.resolution import damped_term, null_space_term, wdcmm_velocity

LAMBDA = np.r_[0.0, 0.0, np.ones(6)]
VMAX = np.r_[4.0, 4.0, np.full(6, 0.3)]


def _law(objective: str, eta: float, *, damper: bool = False, solver: str = "daqp") -> object:
    tables = {"qp": {"objective": objective}, "solver": {"name": solver},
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
    tables.pop("damper")
    f = f.with_params(tables=tables)
    closed = "wdcmm" if f.eta > 0 else "scheme1"
    task = w.CircleTask(duration=10.0)
    a = w.simulate("wmsdm", closed, task, kinematics=kin)
    b = w.simulate("wmsdm", f, task, kinematics=kin)
    assert a.q.shape == b.q.shape
    assert np.max(np.abs(a.q - b.q)) <= 1e-8 and np.max(np.abs(a.pose - b.pose)) <= 1e-8
    if "timescaled" in name:
        assert abs(b.events["lag_at_nominal_end_s"]) <= 1e-9 and np.all(b.extra["progress_rate"] == 1.0)
