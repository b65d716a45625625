"""The predictive WDCMM (law = "mpc"): its [mpc] table, its linearisation against finite differences
and the per-step formulas, its QP against independent solvers, its runs (box, floor, tracking), its
fallbacks, the per-step API and the command line."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
import qpsolvers
import scipy.sparse as sp

import wdcmm_qp as w
from wdcmm_qp.cli import main
from wdcmm_qp.discrete import discrete_model
from wdcmm_qp.errors import ConfigError
from wdcmm_qp.formulation import Formulation, load_formulation
from wdcmm_qp.mpc.law import PredictiveLaw
from wdcmm_qp.mpc.solver import Solution, certify
from wdcmm_qp.mpc_spec import check_formulation
from wdcmm_qp.resolution import null_space_term
from wdcmm_qp.simulator import _anchored

BASE = load_formulation("wdcmm_mpc_limits")
#: A short circle at the paper's speed (0.25 m/s), 4 x its curvature.
SHORT = {"duration": 7.5, "radius": 0.3}


def variant(**mpc: Any) -> Formulation:
    """The shipped predictive formulation with some [mpc] keys replaced."""
    return Formulation("variant", law="mpc", nu=BASE.nu, eta=BASE.eta, lambda_p=BASE.lambda_p, Lambda=BASE.Lambda,
                       tables={"mpc": {**BASE.tables["mpc"], **mpc}, "limits": dict(BASE.tables["limits"])})


@pytest.fixture(scope="module")
def short_run() -> w.SimulationResult:
    return w.simulate(w.make_run_config("wmsdm", "wdcmm_mpc_limits", "circle", task_params=SHORT))


# -- the table ---------------------------------------------------------------------------------

def test_shipped_formulations_load() -> None:
    for name in ("wdcmm_mpc_limits", "scheme1_mpc_limits"):
        form = load_formulation(name)
        assert form.law == "mpc"
        assert form.tables["limits"] == {"wheel_velocity": 4.0, "joint_velocity": 0.3}
    s = check_formulation(BASE)
    assert s.intervals() == [0.05] * 5 + [0.25] * 15
    assert abs(sum(s.intervals()) - s.horizon) < 1e-12


@pytest.mark.parametrize("change, key", [
    ({"horizon": -1.0}, "mpc.horizon"),
    ({"horizon": float("nan")}, "mpc.horizon"),
    ({"control_interval": 0.03}, "mpc.fine_horizon"),
    ({"replan_period": 0.07}, "mpc.replan_period"),
    ({"replan_period": 1.0}, "mpc.replan_period"),
    ({"coarse_interval": 0.3}, "mpc.coarse_interval"),
    ({"fine_horizon": 5.0}, "mpc.fine_horizon"),
    ({"floor": 1.0}, "mpc.floor"),
    ({"floor_margin": -0.1}, "mpc.floor_margin"),
    ({"tracking": 0.0}, "mpc.tracking"),
    ({"sqp_iterations": 0}, "mpc.sqp_iterations"),
    ({"sqp_iterations": 1.5}, "mpc.sqp_iterations"),
    ({"max_iter": True}, "mpc.max_iter"),
    ({"solver": "ipopt"}, "mpc.solver"),
    ({"horizn": 4.0}, "mpc.horizn"),
])
def test_bad_mpc_tables_are_refused_naming_the_key(change: dict, key: str) -> None:
    with pytest.raises(ConfigError) as ei:
        variant(**change)
    assert ei.value.name == key, str(ei.value)
    assert key.split(".")[1] in str(ei.value)


@pytest.mark.parametrize("tables, key", [
    ({"limits": {"wheel_velocity": 4.0, "joint_velocity": 0.3}}, "mpc"),
    ({"mpc": {"horizon": 1.0, "control_interval": 0.05}, "limits": {"wheel_velocity": 4.0, "joint_velocity": 0.3}},
     "mpc.replan_period"),
    ({"mpc": dict(BASE.tables["mpc"]), "limits": {"wheel_velocity": 4.0}}, "limits.joint_velocity"),
    ({"mpc": dict(BASE.tables["mpc"]), "limits": {"wheel_velocity": 4.0, "joint_velocity": 0.3,
                                                  "acceleration": 1.0}}, "limits.acceleration"),
    ({"mpc": dict(BASE.tables["mpc"]), "limits": {"wheel_velocity": -4.0, "joint_velocity": 0.3}},
     "limits.wheel_velocity"),
])
def test_missing_tables_and_limits_are_refused(tables: dict, key: str) -> None:
    with pytest.raises(ConfigError) as ei:
        Formulation("f", law="mpc", tables=tables)
    assert ei.value.name == key, str(ei.value)


def test_cli_refuses_a_bad_file_in_one_line(tmp_path: Any, capsys: pytest.CaptureFixture) -> None:
    text = (w.formulation.formulations_dir() / "wdcmm_mpc_limits.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("horizon = 4.0", "horizon = -4.0"))
    out = tmp_path / "out"
    assert main(["simulate", "--formulation", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "horizon" in err
    assert not out.exists()


def test_grid_that_does_not_fit_dt_and_adaptive_integrators_are_refused() -> None:
    with pytest.raises(ConfigError) as ei:
        w.simulate(w.make_run_config("wmsdm", "wdcmm_mpc_limits", "circle", task_params=SHORT, dt=0.02 / 3))
    assert ei.value.name == "mpc.control_interval"
    with pytest.raises(ConfigError) as ei:
        w.simulate(w.make_run_config("wmsdm", "wdcmm_mpc_limits", "circle", task_params=SHORT, integrator="RK45"))
    assert ei.value.name == "integrator"


# -- the linearisation ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def law() -> PredictiveLaw:
    return PredictiveLaw(BASE, w.load_robot("wmsdm"))


def test_kernel_matches_finite_differences_and_the_per_step_formulas(law: PredictiveLaw) -> None:
    rng = np.random.default_rng(3)
    nx, nu, N = law.nx, law.nu, law.N
    X = np.r_[0.3, -0.2, 0.7, 0.1, 0.8, -0.9, 0.4, 1.1, -0.3][:, None] + 0.2 * rng.standard_normal((nx, N + 1))
    U = rng.uniform(-1, 1, (nu, N + 1)) * np.r_[4, 4, np.full(nu - 2, 0.3)][:, None]
    d = law.kernel(X, U, law.h_nodes, 6.0)
    model = discrete_model(law.robot)
    kin = law.kin
    eps = 1e-6
    for k in (0, 7, N - 1):
        h = law.h_nodes[k]

        def step(x: np.ndarray, u: np.ndarray, h: float = h) -> np.ndarray:
            return np.asarray(model.step(np.r_[x, 0, 0], u, h)).ravel()[:nx]

        assert np.allclose(d.F[:, k], step(X[:, k], U[:, k]), atol=1e-14)
        A = np.column_stack([(step(X[:, k] + eps * e, U[:, k]) - step(X[:, k] - eps * e, U[:, k])) / (2 * eps)
                             for e in np.eye(nx)])
        B = np.column_stack([(step(X[:, k], U[:, k] + eps * e) - step(X[:, k], U[:, k] - eps * e)) / (2 * eps)
                             for e in np.eye(nu)])
        assert np.allclose(d.A[:, :, k], A, atol=1e-8) and np.allclose(d.B[:, :, k], B, atol=1e-8)
        ks = kin.evaluate(X[:, k])
        assert np.allclose(d.g[:, k], ks.position, atol=1e-14) and abs(d.w_arm[k] - ks.w_arm) < 1e-14
        G = np.column_stack([(kin.position(X[:, k] + eps * e) - kin.position(X[:, k] - eps * e)) / (2 * eps)
                             for e in np.eye(nx)])
        assert np.allclose(d.G[:, :, k], G, atol=1e-8)
        dw = [(kin.evaluate(X[:, k] + eps * e).w_arm - kin.evaluate(X[:, k] - eps * e).w_arm) / (2 * eps)
              for e in np.eye(nx)]
        assert np.allclose(d.dw_arm[:, k], dw, atol=1e-8)
        assert np.allclose(d.n[:, k], 6.0 * null_space_term(ks.J, ks.xi), atol=1e-10)


def _replan_qp(law: PredictiveLaw, t: float, task: str = "v") -> Any:
    """The QP of the first SQP iteration at a replan after t [s] of a run (the law advanced to there)."""
    traj = w.make_trajectory(task)
    p = traj.initial_p(law.robot.n_arm)
    ref = _anchored(traj, law.kin.evaluate(p).position)
    law.start(ref, p)
    for k in range(int(round(t / 0.01))):
        p = law.kernel.node_step(p, law.command(0.01 * k, p, np.zeros(law.nu)), 0.01)
    law._shift(t, p)
    r_d = np.array([ref(t + s)[0] for s in law.S[1:]]).T
    return law.qp.assemble(law.kernel(law.X, law.U, law.h_nodes, law.formulation.nu), law.X, law.U, r_d,
                           (law.lb, law.ub), law.w_min)


@pytest.mark.parametrize("solver", ["quadprog", "clarabel"])
def test_qp_solution_matches_an_independent_solver(law: PredictiveLaw, solver: str) -> None:
    data = _replan_qp(law, 6.0)  # on the V, where the box binds
    mine = law.solver.solve(data)
    assert mine.certified
    P = (data.P + sp.triu(data.P, 1).T).tocsc()
    box = np.isfinite(data.lb)
    dense = solver == "quadprog"
    ref = qpsolvers.solve_qp(P.toarray() if dense else P, data.q, G=-(data.Ain.toarray() if dense else data.Ain),
                             h=-data.lin, A=data.Aeq.toarray() if dense else data.Aeq, b=data.beq,
                             lb=np.where(box, data.lb, -1e20), ub=np.where(box, data.ub, 1e20), solver=solver,
                             **({"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12} if solver == "clarabel"
                                else {}))
    assert ref is not None

    def cost(d: np.ndarray) -> float:
        return float(0.5 * d @ P @ d + data.q @ d)

    active = int(np.sum((mine.d <= data.lb + 1e-9) | (mine.d >= data.ub - 1e-9)))
    assert active > 0  # the comparison includes active bounds
    assert certify(data, np.asarray(ref), True, solver, 0).certified  # the reference is feasible by our check too
    scale = max(abs(cost(ref)), 1e-12)  # relative to the optimal cost (-0.021 here; 0 at d = 0)
    assert abs(cost(mine.d) - cost(ref)) <= 1e-9 * scale
    # P > 0 (rho > 0): for the minimiser d*, cost(d) - cost(d*) >= 1/2 |d - d*|_P^2 at every feasible d,
    # so two near-optimal points are close in the QP's own metric (the flat directions, curvature
    # 2 rho = 2e-5, let them differ by ~1e-5 rad/s in the plain norm)
    diff = mine.d - ref
    assert 0.5 * diff @ P @ diff <= 2e-9 * scale


# -- runs --------------------------------------------------------------------------------------

def test_short_circle_tracks_within_the_box(short_run: w.SimulationResult) -> None:
    res = short_run
    err = np.linalg.norm(res.r - res.r_d, axis=1)
    assert err.max() <= 2e-4  # measured 1.1e-4 (0.05 s holds on a circle 4 x as curved as the paper's)
    assert np.abs(res.qdot[:, :2]).max() <= 4.0 + 1e-9 and np.abs(res.qdot[:, 2:]).max() <= 0.3 + 1e-9
    assert res.extra["bound_violation"].max() <= 1e-9
    assert res.w_arm.min() >= 0.5 * (1 - 1e-6) * res.w_arm[0]
    ev = res.events
    assert ev["replans"] == 151 and ev["fallback_plan"] == 0 and ev["fallback_qp"] == 0
    assert ev["replan_ms_median"] > 0
    # the command is held over each control interval: it changes only on the 0.05 s grid
    changed = np.flatnonzero(np.any(np.diff(res.qdot, axis=0) != 0, axis=1)) + 1
    assert np.all(np.abs(res.t[changed] / 0.05 - np.round(res.t[changed] / 0.05)) < 1e-6)


def test_floor_holds_at_every_recorded_step_where_it_binds() -> None:
    """A circle ten times too fast for the box: the arm stretches as far as the floor lets it."""
    task = {"duration": 3.0}
    held = w.simulate(w.make_run_config("wmsdm", variant(floor=0.9), "circle", task_params=task))
    free = w.simulate(w.make_run_config("wmsdm", variant(floor=0.0), "circle", task_params=task))
    assert free.w_arm.min() < 0.6 * free.w_arm[0]  # without the floor the arm goes far below it
    assert held.w_arm.min() >= 0.9 * (1 - 1e-6) * held.w_arm[0]
    assert held.extra["bound_violation"].max() <= 1e-9


def test_scheme1_runs_within_the_box() -> None:
    res = w.simulate(w.make_run_config("wmsdm", "scheme1_mpc_limits", "circle", task_params=SHORT))
    assert np.linalg.norm(res.r - res.r_d, axis=1).max() <= 2e-4
    assert res.extra["bound_violation"].max() <= 1e-9


# -- fallbacks ---------------------------------------------------------------------------------

def test_iteration_cap_of_one_falls_back_to_the_per_step_qp() -> None:
    res = w.simulate(w.make_run_config("wmsdm", variant(max_iter=1), "circle", task_params={**SHORT, "duration": 1.0,
                                                                                              "radius": 0.04}))
    ev = res.events
    assert ev["fallback_qp"] == ev["replans"] == 21 and ev["qp_steps"] == 101
    assert np.all(res.extra["fallback"] == 2.0)
    assert res.extra["bound_violation"].max() <= 1e-9


def test_an_injected_failure_keeps_the_previous_plan_then_recovers(monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = w.make_run_config("wmsdm", "wdcmm_mpc_limits", "circle", task_params={**SHORT, "duration": 1.0,
                                                                               "radius": 0.04})
    law = PredictiveLaw(cfg.formulation, cfg.robot)
    solve = law.solver.solve
    calls = {"n": 0}

    def failing(data: Any) -> Solution:
        calls["n"] += 1
        sol = solve(data)
        if law.events["replans"] in (5, 9, 10):  # one failure, then two in a row
            return Solution(sol.d, False, "injected", sol.iterations, sol.eq, sol.floor, sol.box, False)
        return sol

    monkeypatch.setattr(law.solver, "solve", failing)
    res = w.simulate(cfg, law=law)
    ev = res.events
    assert ev["fallback_plan"] == 2 and ev["fallback_qp"] == 1 and ev["qp_steps"] == 5
    fb = res.extra["fallback"]
    assert np.count_nonzero(fb == 1.0) == 10 and np.count_nonzero(fb == 2.0) == 5
    assert res.extra["bound_violation"].max() <= 1e-9
    assert np.linalg.norm(res.r - res.r_d, axis=1).max() < 1e-2


# -- the per-step API and the command line ----------------------------------------------------

def test_predictive_controller_gives_the_simulated_commands(short_run: w.SimulationResult) -> None:
    robot = w.load_robot("wmsdm")
    ctrl = w.PredictiveController(robot, w.Parameters(nu=6.0, eta=0.01, Lambda="limits"),
                                  limits=[w.VelocityLimit(wheel=4.0, joint=0.3)], **BASE.tables["mpc"])
    traj = w.make_trajectory("circle", **SHORT)
    p0 = traj.initial_p(robot.n_arm)
    ctrl.start(traj.reference(ctrl.kinematics.evaluate(p0).position), p0)
    res = short_run
    for k in range(0, 120):
        p = np.r_[res.pose[k], res.q[k, 2:]]
        step = ctrl.step(float(res.t[k]), p, res.q[k])
        assert np.array_equal(step.qdot, res.qdot[k]), k
        assert step.certified
    assert ctrl.summary()["replans"] == 24
    with pytest.raises(ConfigError) as ei:
        w.PredictiveController(robot, limits=[w.VelocityLimit(wheel=4.0)], **BASE.tables["mpc"])
    assert ei.value.name == "limits.joint_velocity"
    with pytest.raises(ConfigError):
        ctrl.step(float("nan"), p0, np.zeros(8))


def test_cli_runs_it(tmp_path: Any) -> None:
    out = tmp_path / "out"
    assert main(["simulate", "--formulation", "wdcmm_mpc_limits", "--task-param", "duration=1.0", "--task-param",
                 "radius=0.04", "--name", "m", "--out", str(out)]) == 0
    doc = json.loads((out / "m.json").read_text())
    assert doc["params"]["law"]["law"] == "mpc" and doc["params"]["law"]["kernel"]["compiled"] in (True, False)


# -- full length (acceptance, benchmarks/mpc.py prints the same) ------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("task", ["circle", "v"])
def test_paper_tasks_are_tracked_on_time(task: str) -> None:
    res = w.simulate(w.make_run_config("wmsdm", "wdcmm_mpc_limits", task))
    assert np.linalg.norm(res.r - res.r_d, axis=1).max() <= 1e-4
    assert res.w_arm.min() >= 0.5 * (1 - 1e-6) * res.w_arm[0]
    assert res.extra["bound_violation"].max() <= 1e-9
    assert res.events["fallback_plan"] == res.events["fallback_qp"] == 0


def test_the_law_is_built_by_the_run_configuration_not_by_make_law() -> None:
    cfg = w.make_run_config("wmsdm", "wdcmm_mpc_limits", "circle", task_params=SHORT)
    assert isinstance(cfg.make_law(), PredictiveLaw)
    with pytest.raises(ConfigError, match="predictive"):
        w.make_law(BASE, 8, robot=cfg.robot)
    with pytest.raises(ConfigError, match="PredictiveController"):
        PredictiveLaw(BASE, cfg.robot)(None, np.zeros(3), q=np.zeros(8), qdot_prev=None)


def test_osqp_is_selectable_and_every_uncertified_replan_is_counted() -> None:
    res = w.simulate(w.make_run_config("wmsdm", variant(solver="osqp", max_iter=4000), "circle",
                                       task_params={"duration": 1.0, "radius": 0.04}))
    ev = res.events
    replanned = res.extra["replanned"] == 1.0
    assert int(replanned.sum()) == ev["replans"] == 21
    assert int(np.sum(res.extra["certified"][replanned] == 0.0)) == ev["fallback_plan"] + ev["fallback_qp"]
    assert res.extra["bound_violation"].max() <= 1e-9
    assert res.params["law"]["solver"] == "osqp"


def test_the_shift_of_an_unchanged_plan_is_exact(law: PredictiveLaw) -> None:
    """Shifting by one control interval moves every node along the old plan: the new node k is the
    old plan's state at t_k (propagated exactly), so the defects stay those of the old plan."""
    rng = np.random.default_rng(5)
    p0 = np.r_[0.3, -0.2, 0.7, 0.1, 0.8, -0.9, 0.4, 1.1, -0.3]
    law.start(lambda t: (np.zeros(3), np.zeros(3)), p0)
    law.t_plan, law.mode = 0.0, "plan"
    law.U[:, :law.N] = rng.uniform(-1, 1, (law.nu, law.N)) * np.r_[4, 4, np.full(law.nu - 2, 0.3)][:, None]
    for k in range(law.N):  # a consistent plan: no defects
        law.X[:, k + 1] = law.kernel.node_step(law.X[:, k], law.U[:, k], law.hs[k])
    old_X, old_U = law.X.copy(), law.U.copy()
    law._shift(0.05, old_X[:, 1])
    assert np.array_equal(law.U[:, :4], old_U[:, 1:5])  # the fine controls move by one
    assert np.allclose(law.X[:, :5], old_X[:, 1:6], atol=1e-12)
    # a coarse node falls inside an old coarse interval: the old control held from the old node
    s = 0.05 + law.S[7]
    i = int(np.searchsorted(law.S, s, side="right")) - 1
    assert np.allclose(law.X[:, 7], law.kernel.node_step(old_X[:, i], old_U[:, i], s - law.S[i]), atol=1e-12)
    assert np.array_equal(law.U[:, 7], old_U[:, i])
