"""Limits on work: the steps of a run and the cells of a sweep are counted before anything runs and
refused above a cap (the count in the message, an explicit way to lift it); the sweep's pre-flight
does not grow with the grid; damaged sweep cells are recomputed with a warning."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from wdcmm_qp import ConfigError, Kinematics, load_robot, simulate
from wdcmm_qp.budget import MAX_CELLS, MAX_STEPS, check_cap, check_cell_count, check_step_count
from wdcmm_qp.cli import main
from wdcmm_qp.sweep import parse_values, run_sweep
from wdcmm_qp.sweep.spec import make_spec
from wdcmm_qp.trajectories import CircleTrajectory


def test_step_count_is_duration_over_dt() -> None:
    assert check_step_count(20.0, 0.01) == 2000
    assert check_step_count(0.004, 0.01) == 1  # at least one step
    assert check_step_count(1.0, 1e-6) == MAX_STEPS


@pytest.mark.parametrize("duration, dt, fragment", [
    (0.05, 1e-9, "5e+07 steps"), (1e300, 0.01, "1e+302 steps"), (0.05, 1e-300, "5e+298 steps"),
])
def test_step_count_above_the_cap_is_refused_with_the_count(duration: float, dt: float, fragment: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(fragment) + ".*--max-steps") as ei:
        check_step_count(duration, dt)
    assert ei.value.name == "dt"


def test_lifting_the_step_cap_still_refuses_an_infinite_count() -> None:
    assert check_step_count(0.05, 1e-9, None) == 50_000_000
    with pytest.raises(ConfigError, match="not a finite number of steps"):
        check_step_count(0.05, 5e-324, None)
    with pytest.raises(ConfigError, match="not a finite number of steps"):
        check_step_count(1e300, 1e-300, None)


@pytest.mark.parametrize("cap", [-1, 1.5, "10", True])
def test_a_bad_cap_is_refused(cap: object) -> None:
    with pytest.raises(ConfigError, match="integer >= 1"):
        check_cap(cap, "max_steps")


def test_simulate_refuses_too_many_steps_before_building_anything(monkeypatch) -> None:
    import wdcmm_qp.simulator as sim

    monkeypatch.setattr(sim, "Kinematics", lambda *a: pytest.fail("kinematics built"))
    with pytest.raises(ConfigError, match="5 steps, more than the cap of 4"):
        simulate("wmsdm", "wdcmm", CircleTrajectory(duration=0.05), dt=0.01, max_steps=4)


def test_cli_max_steps(tmp_path: Path, capsys) -> None:
    base = ["simulate", "--task-param", "duration=0.05", "--out", str(tmp_path / "o")]
    assert main([*base, "--max-steps", "4"]) == 2
    assert "more than the cap of 4" in capsys.readouterr().err
    assert main([*base, "--max-steps", "5"]) == 0
    assert main([*base, "--dt", "0.0005", "--max-steps", "0", "--name", "lifted"]) == 0  # 100 steps, no cap
    assert json.loads((tmp_path / "o" / "lifted.json").read_text())["metrics"]["steps"] == 101


def test_cell_count_cap() -> None:
    assert check_cell_count(12, 12) == 144
    with pytest.raises(ConfigError, match=r"1000 nu x 1000 eta = 1000000 cells.*--max-cells"):
        check_cell_count(1000, 1000)
    assert check_cell_count(1000, 1000, None) == 1_000_000
    assert MAX_CELLS >= 144


def test_a_huge_range_is_refused_before_it_is_built() -> None:
    with pytest.raises(ConfigError, match="1000000000000 values, more than the cap of 10000"):
        parse_values("lin:0:1:1000000000000", "nu", max_count=10_000)
    with pytest.raises(ConfigError, match="more than the cap"):
        parse_values("log:1e-5:1:1000000000000", "eta")  # the default range cap


def test_preflight_of_a_1000_by_1000_grid_builds_a_bounded_number_of_laws(monkeypatch) -> None:
    import wdcmm_qp.laws as laws

    calls = []
    real = laws.make_law

    def counting(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(laws, "make_law", counting)
    spec = make_spec("circle", "wdcmm_qp", "lin:0:10:1000", "0,log:1e-5:1:999", solver="daqp",
                     task_params={"duration": 0.05}, max_cells=None)
    assert len(spec.nu) * len(spec.eta) == 1_000_000
    assert 1 <= len(calls) <= 9  # the grids' extremes and smallest positive values, not every cell
    with pytest.raises(ConfigError, match="1000000 cells"):
        make_spec("circle", "wdcmm_qp", "lin:0:10:1000", "0,log:1e-5:1:999", solver="daqp",
                  task_params={"duration": 0.05})


def test_sweep_cell_cap_from_the_cli(tmp_path: Path, capsys) -> None:
    base = ["sweep", "--task-param", "duration=0.05", "--nu", "0,1", "--eta", "0,1e-3", "--workers", "1",
            "--no-progress", "--no-plots", "--out", str(tmp_path / "sw")]
    assert main([*base, "--max-cells", "3"]) == 2
    assert "2 nu x 2 eta = 4 cells, more than the cap of 3" in capsys.readouterr().err
    assert not (tmp_path / "sw").exists()
    assert main([*base, "--max-cells", "0"]) == 0
    assert len(list((tmp_path / "sw" / "cells").glob("*.json"))) == 4


# ---------------------------------------------------------------------------------------------
# damaged sweep cells: recomputed with a warning, never a traceback, never accepted

def _sweep(out: Path, log: list[str]):
    return run_sweep("circle", "wdcmm", "0,6", "0,1e-2", task_params={"duration": 0.3}, out=out, workers=1,
                     progress=False, plots=False, log=log.append)


def _tamper_metric(text: str) -> str:
    doc = json.loads(text)
    doc["metrics"]["max_position_error_m"] = 0.0
    return json.dumps(doc)


def _empty_metrics(text: str) -> str:
    doc = json.loads(text)
    doc["metrics"] = {}
    return json.dumps(doc)


def _metrics_list(text: str) -> str:
    doc = json.loads(text)
    doc["metrics"] = [1, 2]
    return json.dumps(doc)


@pytest.mark.parametrize("damage, why", [
    (lambda t: "[]", "JSON list"), (lambda t: "null", "JSON NoneType"), (lambda t: '"x"', "JSON str"),
    (lambda t: t[: len(t) // 2], "unreadable"), (lambda t: b"\xff", "unreadable"),
    (_metrics_list, "checksum"), (_tamper_metric, "checksum"), (_empty_metrics, "checksum"),
])
def test_a_damaged_cell_is_recomputed_with_a_warning(tmp_path: Path, damage, why: str) -> None:
    out = tmp_path / "sw"
    clean = _sweep(out, [])
    cell = out / "cells" / "nu001_eta000.json"
    bad = damage(cell.read_text())
    cell.write_bytes(bad if isinstance(bad, bytes) else bad.encode())
    log: list[str] = []
    again = _sweep(out, log)
    warnings = [m for m in log if "warning" in m]
    assert len(warnings) == 1 and "nu001_eta000.json" in warnings[0] and why in warnings[0], log
    assert "computing 1 on" in " ".join(log)
    assert again.equals(clean)
    doc = json.loads(cell.read_text())  # whole again
    assert doc["status"] == "ok" and doc["metrics"]["max_position_error_m"] > 0


# -- one solver call is bounded: the project's caps (wdcmm_qp.budget) ---------------------------------

def _pathological(n: int = 8) -> object:
    """A box QP with a linear term near 1e150: finite, so no check refuses it; ProxQP at its own
    defaults runs to its 1.5e7 iterations on such data (140 s measured at 1e300)."""
    from wdcmm_qp.qp.problem import QPProblem

    f = 1e150 * np.random.default_rng(0).standard_normal(n)
    return QPProblem(np.eye(n), f, -np.ones(n), np.ones(n))


def _capped_solvers() -> list[str]:
    from wdcmm_qp.qp.backends import available_solvers

    have = set(available_solvers())
    return [s for s in ("proxqp", "qpsolvers:proxqp", "osqp", "qpsolvers:osqp", "clarabel", "piqp") if s in have]


@pytest.mark.parametrize("solver", _capped_solvers())
def test_a_pathological_problem_is_a_failed_solve_within_the_caps(solver: str) -> None:
    from fuzz_support import time_limit

    from wdcmm_qp.budget import PROXQP_MAX_ITER, PROXQP_MAX_ITER_IN
    from wdcmm_qp.qp.backends import make_backend

    with time_limit(60):  # a guard against a hang, not a speed target
        sol = make_backend(solver, 8).solve(_pathological())
    assert not sol.success, sol.status
    if "proxqp" in solver:
        assert sol.iterations is not None and sol.iterations <= PROXQP_MAX_ITER * (PROXQP_MAX_ITER_IN + 1)


def test_the_osqp_time_limit_stops_a_call_that_would_iterate_on() -> None:
    """Settings that let OSQP iterate 1e9 times: the project's time limit ends the call as a failed solve."""
    from fuzz_support import time_limit

    from wdcmm_qp.budget import SOLVER_TIME_LIMIT_S
    from wdcmm_qp.qp.backends import make_backend
    from wdcmm_qp.qp.problem import QPProblem

    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.standard_normal((8, 8)))
    H = Q @ np.diag(np.logspace(6, -6, 8)) @ Q.T
    problem = QPProblem((H + H.T) / 2, 1e3 * rng.standard_normal(8), -np.ones(8), np.ones(8))
    backend = make_backend("osqp", 8, settings={"max_iter": 10**9, "eps_abs": 1e-16, "eps_rel": 0.0,
                                                "check_termination": 1})
    assert backend.settings["time_limit"] == SOLVER_TIME_LIMIT_S
    with time_limit(60):
        sol = backend.solve(problem)
    assert not sol.success and sol.status == "run time limit reached", sol.status


@pytest.mark.parametrize("solver", [s for s in _capped_solvers() if s in ("proxqp", "osqp")])
def test_a_pathological_step_of_the_qp_law_is_a_solver_error(solver: str) -> None:
    """The QP law (fallback policy "raise") turns the capped failure into a SolverError carrying the status."""
    from fuzz_support import time_limit

    from wdcmm_qp.errors import SolverError
    from wdcmm_qp.formulation import load_formulation
    from wdcmm_qp.qp.law import QPLaw

    law = QPLaw(load_formulation("wdcmm_qp_limits"), 8, solver=solver)

    def pathological_solve(problem):
        return type(law.backend).solve(law.backend, _pathological())

    law.backend.solve = pathological_solve  # type: ignore[method-assign]  # the real solver, on the bad QP
    robot = load_robot("wmsdm")
    ks = Kinematics(robot).evaluate(np.r_[0.0, 0.0, 0.0, np.full(robot.n_arm, 0.3)])
    with time_limit(60), pytest.raises(SolverError, match=f"solver '{solver}' failed") as ei:
        law(ks, np.array([0.1, 0.0, 0.0]), q=np.r_[0.0, 0.0, np.full(robot.n_arm, 0.3)], qdot_prev=np.zeros(8))
    assert ei.value.status in ("PROXQP_MAX_ITER_REACHED", "problem non convex"), ei.value.status
