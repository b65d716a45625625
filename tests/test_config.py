"""The one run configuration: every entry point builds it with make_run_config, bad values are typed
errors naming the value, and a parameter given on the command line reaches the QP through it."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

import wdcmm_qp as w
import wdcmm_qp.config as config
import wdcmm_qp.sweep.spec as sweep_spec
from wdcmm_qp.cli import main
from wdcmm_qp.config import INTEGRATORS, LAW_OPTIONS, RunConfig, make_run_config
from wdcmm_qp.errors import ConfigError, SolverError
from wdcmm_qp.formulation import PARAMETERS
from wdcmm_qp.qp.backends.base import Backend

SHORT = {"duration": 0.05}


def test_built_from_names_with_overrides() -> None:
    cfg = make_run_config("wmsdm", "wdcmm_qp", "v", params={"eta": 0.05, "Lambda": [0, 0, 1, 1, 1, 1, 1, 2]},
                          task_params=SHORT, dt=0.005, integrator="rk4", law_options={"solver": "daqp"})
    assert isinstance(cfg, RunConfig)
    assert cfg.robot.name == "wmsdm" and cfg.task.name == "v" and cfg.task.duration == 0.05
    assert cfg.formulation.name == "wdcmm_qp" and cfg.formulation.eta == 0.05 and cfg.formulation.nu == 6.0
    assert cfg.formulation.Lambda == (0, 0, 1, 1, 1, 1, 1, 2)
    assert cfg.law_options == {"solver": "daqp"} and cfg.overrides["eta"] == 0.05
    assert cfg.to_dict()["formulation"]["eta"] == 0.05 and cfg.to_dict()["dt_s"] == 0.005
    with pytest.raises(Exception):  # noqa: B017 - frozen: pydantic's own error
        cfg.dt = 0.1  # type: ignore[misc]


def test_with_params_is_validated_again() -> None:
    cfg = make_run_config(formulation="scheme1", task_params=SHORT)
    cell = cfg.with_params(nu=3.0, eta=0.02)
    assert (cell.formulation.nu, cell.formulation.eta) == (3.0, 0.02) and cfg.formulation.eta == 0.0
    with pytest.raises(ConfigError, match="'mu'"):
        cfg.with_params(mu=1.0)
    with pytest.raises(ConfigError, match="eta") as ei:
        cfg.with_params(eta=-1.0)
    assert ei.value.name == "eta"


@pytest.mark.parametrize(("kw", "name", "fragment"), [
    ({"dt": 0.0}, "dt", "got 0.0"), ({"dt": math.nan}, "dt", "got nan"), ({"dt": True}, "dt", "got True"),
    ({"dt": "0.01"}, "dt", "got '0.01'"), ({"rtol": -1e-9}, "rtol", "-1e-09"),
    ({"integrator": "Euler"}, "integrator", "'Euler'"),
    ({"params": {"mu": 1}}, "params", "'mu'"), ({"params": {"Lambda": [0, 0, 1]}}, "Lambda", "3 entries"),
    ({"law_options": {"solverr": "daqp"}}, "law_options", "'solverr'"),
    ({"law_options": {"warm_start": "yes"}}, "warm_start", "'yes'"),
    ({"formulation": "wdcmm", "law_options": {"solver": "daqp"}}, "solver", "QP formulations"),
    ({"task_params": {"theta0": [0.1, 0.2]}}, "theta0", "2 entries"),
    ({"task": "square"}, None, "'square'"),
    ({"task": w.CircleTrajectory(), "task_params": SHORT}, "task_params", "Trajectory object"),
    ({"task": lambda t: t}, "task", "from_callable"),
])
def test_bad_values_are_config_errors_naming_them(kw: dict, name: str | None, fragment: str) -> None:
    kw = {"task_params": SHORT, **kw} if isinstance(kw.get("task", "circle"), str) else kw
    with pytest.raises(ConfigError) as ei:
        make_run_config(**kw)
    assert fragment in str(ei.value), str(ei.value)
    if name is not None:
        assert ei.value.name == name


def test_one_owner_for_each_list_of_names() -> None:
    import wdcmm_qp.simulator as simulator
    from wdcmm_qp.qp.law import QPLaw

    assert simulator.INTEGRATORS is INTEGRATORS  # the simulator implements the configuration's list
    assert PARAMETERS == ("nu", "eta", "lambda_p", "Lambda")
    assert set(LAW_OPTIONS) <= set(QPLaw.__init__.__code__.co_varnames)  # every option is a QPLaw keyword


def test_simulate_takes_a_config_and_gives_the_same_run() -> None:
    task = w.CircleTrajectory(duration=0.2)
    cfg = make_run_config("wmsdm", "wdcmm", task, params={"nu": 3.0}, dt=0.02)
    a = w.simulate(cfg)
    b = w.simulate("wmsdm", w.load_formulation("wdcmm").with_params(nu=3.0), task, dt=0.02)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.params["formulation"] == b.params["formulation"]
    with pytest.raises(ConfigError, match="either a RunConfig"):
        w.simulate(cfg, dt=0.05)


def test_a_stateful_law_needs_rk4() -> None:
    cfg = make_run_config(formulation="wdcmm_qp_accel", task_params=SHORT, integrator="RK45")
    with pytest.raises(ConfigError, match="rk4") as ei:
        cfg.make_law()
    assert ei.value.name == "integrator"


class _Spy:
    """Records the run configurations built and the meta of every QP solved."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.configs: list[RunConfig] = []
        self.metas: list[dict] = []
        make, solve = config.make_run_config, Backend.solve

        def spy_make(*a, **kw):  # type: ignore[no-untyped-def]
            cfg = make(*a, **kw)
            self.configs.append(cfg)
            return cfg

        def spy_solve(backend, problem):  # type: ignore[no-untyped-def]
            self.metas.append(dict(problem.meta))
            return solve(backend, problem)

        monkeypatch.setattr(config, "make_run_config", spy_make)  # what the commands call
        monkeypatch.setattr(sweep_spec, "make_run_config", spy_make)  # what a sweep's spec calls
        monkeypatch.setattr(Backend, "solve", spy_solve)


def test_cli_param_eta_reaches_the_qp_through_the_run_config(tmp_path, monkeypatch, capsys) -> None:
    spy = _Spy(monkeypatch)
    rc = main(["simulate", "--formulation", "wdcmm_qp", "--param", "eta=0.037", "--solver", "daqp", "--no-compiled",
               "--task-param", "duration=0.05", "--dt", "0.005", "--out", str(tmp_path)])
    assert rc == 0, capsys.readouterr().err
    (cfg,) = spy.configs  # the command built exactly one configuration, and the run used it
    assert cfg.formulation.eta == 0.037 and cfg.overrides == {"eta": 0.037}
    assert spy.metas, "no QP was solved"
    assert {m["eta"] for m in spy.metas} == {0.037}
    assert {m["formulation"] for m in spy.metas} == {"wdcmm_qp"} and {m["nu"] for m in spy.metas} == {6.0}


def test_a_param_eta_reaches_the_compiled_qp_too() -> None:
    # The spies above see the Python QP (--no-compiled); the compiled step takes eta as a kernel input:
    # its run equals the Python run at the same eta, and differs from the run at another eta.
    runs = {}
    for eta in (0.037, 0.01):
        cfg = make_run_config(formulation="wdcmm_qp", params={"eta": eta}, task_params=SHORT,
                              law_options={"solver": "daqp"})
        runs[eta] = (w.simulate(cfg, compiled=True), w.simulate(cfg, compiled=False))
    fast, slow = runs[0.037]
    assert fast.params["kernel"].get("fallback") is None and fast.params["formulation"]["eta"] == 0.037
    assert np.allclose(fast.qdot, slow.qdot, rtol=1e-9, atol=1e-12)
    assert not np.allclose(fast.qdot, runs[0.01][0].qdot, rtol=1e-6, atol=1e-9)


def test_sweep_cells_reach_the_qp_with_their_eta(tmp_path, monkeypatch, capsys) -> None:
    spy = _Spy(monkeypatch)
    rc = main(["sweep", "--formulation", "wdcmm_qp", "--nu", "6", "--eta", "0.02,0.04", "--solver", "daqp",
               "--task-param", "duration=0.03", "--workers", "1", "--no-progress", "--no-plots", "--no-compiled",
               "--out", str(tmp_path / "s")])
    assert rc == 0, capsys.readouterr().err
    assert len(spy.configs) == 1  # the sweep's base configuration; cells are its with_params copies
    assert {m["eta"] for m in spy.metas} == {0.02, 0.04}


def test_a_solver_error_says_which_eta_failed(monkeypatch) -> None:
    from wdcmm_qp.qp.backends.base import QPSolution

    def fail(backend, problem):  # type: ignore[no-untyped-def]
        return QPSolution(None, False, "injected failure", 0)

    monkeypatch.setattr(Backend, "solve", fail)
    cfg = make_run_config(formulation="wdcmm_qp", params={"eta": 0.023}, task_params=SHORT,
                          law_options={"solver": "daqp", "fallback": "raise"})
    with pytest.raises(w.SimulationError) as ei:
        w.simulate(cfg, compiled=False)
    cause = ei.value.__cause__
    assert isinstance(cause, SolverError)
    assert "eta = 0.023" in str(cause) and "formulation = 'wdcmm_qp'" in str(cause)


def test_a_sweep_takes_its_spec_and_refuses_it_with_separate_arguments(tmp_path) -> None:
    from wdcmm_qp.sweep import make_spec, run_sweep

    quiet = {"workers": 1, "progress": False, "plots": False, "log": lambda m: None}
    spec = make_spec("circle", "wdcmm", "6", "0,0.01", task_params={"duration": 0.05})
    a = run_sweep(spec, **quiet)
    b = run_sweep("circle", "wdcmm", "6", "0,0.01", task_params={"duration": 0.05}, **quiet)
    assert a.equals(b) and len(a) == 2
    with pytest.raises(ConfigError, match="either a SweepSpec") as ei:
        run_sweep(spec, dt=0.02, **quiet)
    assert ei.value.name == "dt"


def test_no_compiled_ends_with_its_command(tmp_path, monkeypatch) -> None:
    from wdcmm_qp.run_engines import COMPILED_ENV, default_compiled

    monkeypatch.delenv(COMPILED_ENV, raising=False)
    rc = main(["simulate", "--no-compiled", "--task-param", "duration=0.05", "--dt", "0.005", "--out",
               str(tmp_path)])
    assert rc == 0
    assert COMPILED_ENV not in os.environ and default_compiled(None)  # the next run of the process is compiled
