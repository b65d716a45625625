"""The offline planner: a short task planned, re-simulated and checked independently; its errors typed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.cli import main
from wdcmm_qp.commands import plan as plan_cmd
from wdcmm_qp.errors import ConfigError, PlanError
from wdcmm_qp.planning import CONTROL_DT, FLOOR, IPOPT_OPTIONS, REGULARISATION, WARM_STARTS, ControlReplay, plan
from wdcmm_qp.qp.limits import LimitSet
from wdcmm_qp.result import SimulationResult

TASK = w.CircleTask(duration=2.0, radius=0.05)
H = 0.02


@pytest.fixture(scope="module")
def short_plan() -> SimulationResult:
    return plan("wmsdm", "wdcmm_qp_limits", TASK, control_dt=H)


def test_plan_holds_the_box_and_floor_at_every_resimulated_sample(short_plan: SimulationResult) -> None:
    res = short_plan
    assert res.events["plan_status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert len(res.t) == 201 and res.params["dt_s"] == pytest.approx(0.01)
    limit = np.r_[4.0, 4.0, np.full(6, 0.3)]
    assert np.max(np.abs(res.qdot) - limit) <= 1e-9  # the box, from the recorded velocities themselves
    assert res.metrics["max_bound_violation"] <= 1e-9
    assert np.min(res.w_arm / res.w_arm[0]) >= 0.5 * (1 - 1e-9)
    # the controls are held over each 0.02 s interval (2 recorded steps), as planned
    held = res.qdot[:200].reshape(100, 2, 8)
    assert np.array_equal(held, np.broadcast_to(held[:, :1], held.shape))
    # the plan's exact model and the simulator's RK4 agree on what was integrated
    assert res.events["plan_resimulation_gap_m"] <= 1e-9


def test_reported_error_is_an_independent_recomputation(short_plan: SimulationResult) -> None:
    res = short_plan
    robot = w.load_robot()
    kin = w.Kinematics(robot)
    r = np.array([kin.position(np.r_[pose, q[2:]]) for pose, q in zip(res.pose, res.q, strict=True)])
    ref = TASK.reference(r[0])
    r_d = np.array([ref(t)[0] for t in res.t])
    err = np.linalg.norm(r - r_d, axis=1)
    assert res.metrics["max_position_error_m"] == pytest.approx(float(err.max()), rel=1e-9, abs=1e-15)
    # a 5 cm circle in 2 s is well inside the box: the plan tracks it (measured about 1e-6 m)
    assert err.max() <= 1e-4


def test_the_run_is_written_and_read_back(short_plan: SimulationResult, tmp_path: Path) -> None:
    npz, js = short_plan.save(tmp_path, "p")
    back = SimulationResult.load(npz)
    assert np.array_equal(back.qdot, short_plan.qdot)
    doc = json.loads(js.read_text())
    assert doc["params"]["plan"]["control_dt_s"] == pytest.approx(H)
    assert doc["metrics"]["plan_iterations"] >= 1 and doc["metrics"]["plan_solve_time_s"] > 0


def test_an_infeasible_plan_is_a_typed_error(tmp_path: Path) -> None:
    """A box too small to move, and the start outside the joint window: no control reaches it."""
    theta0 = np.array([np.pi / 12, 5 * np.pi / 12, np.pi / 3, np.pi / 2, np.pi / 2, 0.0])
    f = tmp_path / "stuck.toml"
    f.write_text('name = "stuck"\nlaw = "qp"\n[limits]\nwheel_velocity = 1e-3\njoint_velocity = 1e-3\n'
                 f"joint_position = {{ gain = 5.0, lower = {(theta0 + 0.2).tolist()}, "
                 f"upper = {(theta0 + 1).tolist()} }}\n")
    with pytest.raises(PlanError) as ei:
        plan("wmsdm", str(f), TASK, control_dt=0.5, dt=0.1, warm_start="rest")
    assert ei.value.status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert ei.value.status in str(ei.value) and isinstance(ei.value, w.WdcmmError)
    out = tmp_path / "out"
    assert main(["plan", "--formulation", str(f), "--task-param", "duration=2", "--task-param", "radius=0.05",
                 "--control-dt", "0.5", "--dt", "0.1", "--warm-start", "rest", "--out", str(out)]) == 3
    assert not out.exists()


@pytest.mark.parametrize("argv, fragment", [
    (["--control-dt", "0"], "control_dt"),
    (["--control-dt", "-0.1"], "control_dt"),
    (["--control-dt", "nan"], "control_dt"),
    (["--control-dt", "3"], "control_dt"),  # longer than the 2 s task
    (["--control-dt", "0.015"], "whole number"),
    (["--floor", "1.5"], "floor"),
    (["--regularisation", "-0.001"], "regularisation"),
    (["--regularisation", "inf"], "regularisation"),
    (["--regularisation", "some"], "regularisation"),
    (["--max-iter", "0"], "max-iter"),
    (["--formulation", "acc_wdcmm_qp_limits"], "velocity-level"),
    (["--task", "nowhere"], "nowhere"),
])
def test_bad_input_exits_2_in_one_line(argv: list[str], fragment: str, tmp_path: Path,
                                       capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "out"
    assert main(["plan", "--task-param", "duration=2", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err and "Traceback" not in err
    assert not out.exists()


def test_bad_library_arguments_are_config_errors() -> None:
    for kw in ({"control_dt": True}, {"control_dt": 0.0}, {"floor": -0.1}, {"floor": float("nan")},
               {"ipopt_options": ["max_iter"]}, {"warm_start": "somewhere"}, {"regularisation": -1.0},
               {"regularisation": float("nan")}, {"regularisation": True},
               {"regularisation": "none"}, {"compiled": "all"}, {"compiled": 1}):
        with pytest.raises(ConfigError):
            plan("wmsdm", "wdcmm_qp_limits", TASK, **kw)  # type: ignore[arg-type]


def test_replay_holds_each_control_on_its_interval() -> None:
    U = np.arange(3 * 8, dtype=float).reshape(3, 8)
    law = ControlReplay(U, 0.05, LimitSet(6))
    assert law.index(0.0) == 0 and law.index(0.05, 1) == 1 and law.index(0.05, -1) == 0
    assert law.index(0.05 * (1 - 1e-12), 1) == 1  # a switch time met by rounding counts as the switch
    assert law.index(0.15, -1) == 2 and law.index(0.15, 1) == 2  # the last control held to the end
    assert law.index(0.074, 1) == law.index(0.074, -1) == 1


def test_auto_regularisation_only_where_the_damping_vanishes() -> None:
    import sys

    eff = sys.modules["wdcmm_qp.planning.plan"].effective_regularisation
    lam2 = np.r_[0.0, 0.0, np.ones(6)]  # Scheme 2's Lambda
    assert eff("auto", 0.01, lam2) == 0.0
    assert eff("auto", 0.0, lam2) == REGULARISATION  # Scheme 1: eta = 0
    assert eff("auto", 0.01, np.zeros(8)) == REGULARISATION
    assert eff(3e-6, 0.01, lam2) == 3e-6 and eff(0.0, 0.0, lam2) == 0.0


def test_command_defaults_are_the_librarys() -> None:
    """`wdcmm-qp plan` with no options plans what `plan()` plans with no keywords."""
    import argparse
    import inspect

    parser = argparse.ArgumentParser()
    plan_cmd.register(parser.add_subparsers(dest="command"))
    args = vars(parser.parse_args(["plan"]))
    lib = {k: v.default for k, v in inspect.signature(plan).parameters.items()}
    pairs = {"robot": "robot", "task": "task", "formulation": "formulation", "dt": "dt", "control_dt": "control_dt",
             "floor": "floor", "regularisation": "regularisation", "warm_start": "warm_start", "compile": "compiled"}
    assert {a: args[a] for a in pairs} == {a: lib[b] for a, b in pairs.items()}
    assert args["max_iter"] == IPOPT_OPTIONS["max_iter"]
    assert args["warm_start"] in WARM_STARTS
    assert (lib["control_dt"], lib["floor"]) == (CONTROL_DT, FLOOR)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["circle", "v"])
@pytest.mark.parametrize("formulation", ["wdcmm_qp_limits", "scheme1_qp_limits"])
def test_full_length_plan_tracks_on_time_under_the_paper_box(task: str, formulation: str) -> None:
    """The acceptance of benchmarks/planning.py as a test (the planner's defaults): <= 1e-4 m re-simulated,
    floor held, no violation."""
    res = plan("wmsdm", formulation, task)
    assert res.metrics["max_position_error_m"] <= 1e-4
    assert np.min(res.w_arm / res.w_arm[0]) >= 0.5 * (1 - 1e-9)
    assert np.max(np.abs(res.qdot) - np.r_[4.0, 4.0, np.full(6, 0.3)]) <= 1e-9


def test_cli_plan_under_acceleration_and_joint_window_limits(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """Every limit of [limits] holds at the re-simulated samples: velocity, acceleration (per recorded
    step, from rest), joint window."""
    theta0 = np.array([np.pi / 12, 5 * np.pi / 12, np.pi / 3, np.pi / 2, np.pi / 2, 0.0])
    lo, hi = theta0 - 0.05, theta0 + 0.05
    f = tmp_path / "acc.toml"
    f.write_text('name = "acc"\nlaw = "qp"\n[limits]\nwheel_velocity = 4.0\njoint_velocity = 0.3\nacceleration = 3.0\n'
                 f"joint_position = {{ gain = 5.0, lower = {lo.tolist()}, upper = {hi.tolist()} }}\n")
    out = tmp_path / "out"
    assert main(["plan", "--formulation", str(f), "--task-param", "duration=2", "--task-param", "radius=0.05",
                 "--control-dt", "0.05", "--out", str(out), "--name", "p"]) == 0
    assert "plan_status" in capsys.readouterr().out
    res = SimulationResult.load(out / "p.npz")
    steps = np.abs(np.diff(np.vstack((np.zeros(8), res.qdot)), axis=0))
    assert steps.max() <= 3.0 * 0.01 + 1e-9  # |qdot_k - qdot_{k-1}| <= a_max dt, qdot_{-1} = 0
    assert np.max(np.abs(res.qdot) - np.r_[4.0, 4.0, np.full(6, 0.3)]) <= 1e-9
    th = res.q[:, 2:]
    assert np.all(th >= lo - 1e-9) and np.all(th <= hi + 1e-9)
    assert res.metrics["max_bound_violation"] <= 1e-9
    assert res.params["plan"]["acceleration_step_s"] == pytest.approx(0.01)


def test_compiled_without_a_compiler_solves_on_the_graph(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A failing C compiler: one notice, the same problem solved on CasADi's graph, the same plan."""
    from wdcmm_qp.kernels.cache import KernelNotice

    monkeypatch.setenv("CC", "false")  # exits 1 at once
    monkeypatch.setenv("WDCMM_QP_KERNEL_CACHE", str(tmp_path / "cache"))
    kw = {"control_dt": 0.5, "dt": 0.1}
    with pytest.warns(KernelNotice, match="could not be compiled"):
        a = plan("wmsdm", "wdcmm_qp_limits", TASK, compiled=True, **kw)
    b = plan("wmsdm", "wdcmm_qp_limits", TASK, **kw)
    assert a.params["plan"]["build"]["compiled"] is False
    assert np.array_equal(a.qdot, b.qdot)
    assert not list((tmp_path / "cache").glob("*.so"))


def test_compiled_intervals_solve_the_same_problem_as_the_graph(short_plan: SimulationResult) -> None:
    """The default: the interval functions compiled (a library per robot, control interval and samples); the
    same NLP on CasADi's graph gives the same plan."""
    build = short_plan.params["plan"]["build"]
    assert build["mode"] == "intervals" and build["compiled"] is True and "plan_interval_" in build["library"]
    graph = plan("wmsdm", "wdcmm_qp_limits", TASK, control_dt=H, compiled="none")
    assert graph.params["plan"]["build"] == {"compiled": False, "mode": "none"}
    assert graph.events["plan_iterations"] == short_plan.events["plan_iterations"]
    assert np.max(np.abs(graph.qdot - short_plan.qdot)) <= 1e-7


def test_experiment_plan_rows_reuse_only_the_same_plan(short_plan: SimulationResult, tmp_path: Path) -> None:
    """qp-experiment's plan rows: a saved plan run is reused only for the same task, formulation, dt,
    control interval, floor, regulariser and ipopt options."""
    from wdcmm_qp.experiments.constrained.plan_rows import cached_plan, plan_control_dt, plan_key

    short_plan.save(tmp_path, "p")
    task = TASK.to_dict()
    rho = short_plan.params["plan"]["regularisation"]
    assert rho == "auto" and short_plan.params["plan"]["regularisation_m2"] == 0.0  # Scheme 2: eta Lambda damps
    ipopt = IPOPT_OPTIONS
    assert short_plan.params["plan"]["ipopt"] == ipopt
    got = cached_plan(tmp_path, "p", plan_key(task, "wdcmm_qp_limits", 0.01, H, FLOOR, rho, ipopt))
    assert got is not None and np.array_equal(got.qdot, short_plan.qdot)
    monotone = {**ipopt, "mu_strategy": "monotone"}  # a plan solved with other ipopt options is another plan
    for args in ((w.CircleTask(duration=3.0, radius=0.05).to_dict(), "wdcmm_qp_limits", 0.01, H, FLOOR, rho, ipopt),
                 (task, "wdcmm_qp_capacity_limits", 0.01, H, FLOOR, rho, ipopt),
                 (task, "wdcmm_qp_limits", 0.02, H, FLOOR, rho, ipopt),
                 (task, "wdcmm_qp_limits", 0.01, 0.04, FLOOR, rho, ipopt),
                 (task, "wdcmm_qp_limits", 0.01, H, 0.6, rho, ipopt),
                 (task, "wdcmm_qp_limits", 0.01, H, FLOOR, 0.0, ipopt),
                 (task, "wdcmm_qp_limits", 0.01, H, FLOOR, rho, monotone)):
        assert cached_plan(tmp_path, "p", plan_key(*args)) is None  # type: ignore[arg-type]
    key = plan_key(task, "wdcmm_qp_limits", 0.01, H, FLOOR, rho, ipopt)
    assert cached_plan(tmp_path, "missing", key) is None
    (tmp_path / "p.json").write_text("{not json")
    assert cached_plan(tmp_path, "p", key) is None
    assert plan_control_dt(0.01) == pytest.approx(0.05) and plan_control_dt(0.1) == pytest.approx(0.1)
    from wdcmm_qp.experiments.constrained.runs import VARIANTS, experiment_specs

    spec = experiment_specs(["v"], ["wdcmm"], ["qp", "plan"], "daqp")
    assert "plan" in VARIANTS and [s.name for s in spec] == ["v_wdcmm_qp_limits", "v_wdcmm_qp_limits_plan"]


def test_a_failed_plan_row_is_cached_and_not_solved_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A plan row whose plan fails records ipopt's status, caches the outcome under the row's key, and a
    rerun reports it without calling the planner; another key solves again."""
    import wdcmm_qp.planning as planning
    from wdcmm_qp.experiments.constrained import plan_rows

    calls: list[str] = []

    def failing(*args: object, **kw: object) -> SimulationResult:
        calls.append(str(args[2]))
        raise PlanError("plan failed: ipopt Maximum_Iterations_Exceeded", status="Maximum_Iterations_Exceeded",
                        iterations=7, solve_time=1.5)

    monkeypatch.setattr(planning, "plan", failing)
    out = str(tmp_path)
    for _ in range(2):
        res, err, extra = plan_rows.plan_row("circle", "scheme1_qp_limits", "c", out, 0.01)
        assert res is None and err is not None and "Maximum_Iterations_Exceeded" in err
        assert extra["plan_status"] == "Maximum_Iterations_Exceeded" and extra["plan_iterations"] == 7
    assert calls == ["circle"]  # solved once; the rerun read the cached outcome
    assert extra["plan_cached"] is True and "cached" in err
    doc = json.loads((tmp_path / "c.failed.json").read_text())
    assert doc["status"] == "Maximum_Iterations_Exceeded" and doc["key"]["formulation"] == "scheme1_qp_limits"
    plan_rows.plan_row("circle", "scheme1_qp_limits", "c", out, 0.02)  # another step: another key
    assert calls == ["circle", "circle"]


def test_a_closed_form_start_below_the_floor_is_damped_then_replaced_by_rest(kin: w.Kinematics) -> None:
    import sys

    from wdcmm_qp.config import make_run_config

    plan_mod = sys.modules["wdcmm_qp.planning.plan"]
    cfg = make_run_config("wmsdm", "scheme1_qp_limits", TASK)
    free = w.simulate("wmsdm", "scheme1", TASK, kinematics=kin)  # what the closed-form start integrates
    ratio = float(np.min(free.w_arm) / free.w_arm[0])
    assert 0 < ratio < 1  # Scheme 1 lowers w_arm here
    damped = w.simulate("wmsdm", "wdcmm", TASK, kinematics=kin)  # the same closed form with eta = 0.01
    d_ratio = float(np.min(damped.w_arm) / damped.w_arm[0])
    assert plan_mod.DAMPED_ETA == damped.params["formulation"]["eta"] and ratio < d_ratio
    X, U, how = plan_mod._warm_start(cfg, kin, 20, 10, "closed_form", 1.01 * d_ratio)  # above both: rest
    assert how.startswith("rest") and f"{ratio:.3g}" in how and "damped" in how
    assert np.array_equal(X, np.tile(X[:, :1], 21)) and not U.any()
    X, U, how = plan_mod._warm_start(cfg, kin, 20, 10, "closed_form", (ratio + d_ratio) / 2)  # between: damped
    assert how.startswith("closed_form") and "eta = 0.01" in how and f"{ratio:.3g}" in how and U.any()
    assert np.allclose(U[:, 0], damped.qdot[:10].mean(axis=0), rtol=0, atol=1e-12)
    X, U, how = plan_mod._warm_start(cfg, kin, 20, 10, "closed_form", ratio / 2)
    assert how.startswith("closed_form") and "eta = 0.01" not in how and U.any()
