"""Suggestions ("did you mean"): every lookup of a name suggests the closest known one (wdcmm_qp.infra.suggest),
through the command line (exit 2, one line) and the Python constructors (a ConfigError, not a TypeError)."""

from __future__ import annotations

import pytest

import wdcmm_qp as w
from wdcmm_qp.cli import main
from wdcmm_qp.errors import ConfigError
from wdcmm_qp.infra.suggest import check_keywords, closest, did_you_mean, unknown_name


@pytest.mark.parametrize(("argv", "suggestion"), [
    (["--formulation", "wdcm"], "did you mean 'wdcmm'?"),
    (["--task", "circel"], "did you mean 'circle'?"),
    (["--param", "nuu=1"], "did you mean 'nu'?"),
    (["--task-param", "radiuss=1"], "did you mean 'radius'?"),
    (["--robot", "wmsd"], "did you mean 'wmsdm'?"),
    (["--formulation", "wdcmm_qp", "--solver", "daq"], "did you mean 'daqp'?"),
    (["--integrator", "RK54"], "did you mean 'RK45'?"),
    (["--formulaton", "wdcmm"], "did you mean --formulation?"),
    (["--task-parm", "radius=1"], "did you mean --task-param?"),
    (["--warm-start", "of", "--formulation", "wdcmm_qp"], "did you mean 'off'?"),
])
def test_cli_suggests_one_line(argv: list[str], suggestion: str, tmp_path, capsys) -> None:
    out = tmp_path / "out"
    code = _exit_code(["simulate", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert suggestion in err, err
    assert "Traceback" not in err
    assert not out.exists()


def _exit_code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's own errors exit through the parser
        return int(exc.code or 0)


@pytest.mark.parametrize(("argv", "suggestion"), [
    (["reproduce", "--reading", "baselin"], "did you mean 'baseline'?"),
    (["qp-experiment", "--tasks", "circel"], "did you mean 'circle'?"),
    (["acc-experiment", "--variants", "acc_qp_limit"], "did you mean 'acc_qp_limits'?"),
    (["simulate", "--task-param", "scaling=sin3"], "did you mean 'sin2'?"),
    (["simulate", "--task-param", "sense=cww"], "did you mean 'cw'?"),
    (["suite", "--quick", "--only", "circel"], "did you mean 'circle'?"),
])
def test_other_commands_suggest(argv: list[str], suggestion: str, tmp_path, capsys) -> None:
    out = tmp_path / "out"
    assert _exit_code([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and suggestion in err, err
    assert not out.exists()


def test_formulation_tables_suggest(tmp_path) -> None:
    from wdcmm_qp.config import make_run_config

    form = tmp_path / "f.toml"
    form.write_text('law = "qp"\n[qp]\nobjective = "tracking_frist"\n[solver]\nname = "daqp"\n'
                    '[damper]\nflor = 0.5\n')
    with pytest.raises(ConfigError, match=r"did you mean 'tracking_first'\?"):
        make_run_config(formulation=form).make_law()
    form.write_text('law = "qp"\n[solver]\nname = "daqp"\n[damper]\nflor = 0.5\ngain = 1.0\n')
    with pytest.raises(ConfigError, match=r"did you mean 'floor'\?"):
        make_run_config(formulation=form).make_law()


def test_task_param_lists_the_valid_keys(capsys) -> None:
    assert main(["simulate", "--task-param", "radiuss=1"]) == 2
    err = capsys.readouterr().err
    for key in ("radius", "duration", "tilt", "theta0", "phi0"):
        assert f"'{key}'" in err


def test_a_misspelt_command_is_suggested(capsys) -> None:
    assert _exit_code(["simulat"]) == 2
    assert "did you mean 'simulate'?" in capsys.readouterr().err


def test_no_suggestion_for_a_far_name(capsys) -> None:
    assert main(["simulate", "--task", "zzzzzz"]) == 2
    err = capsys.readouterr().err
    assert "did you mean" not in err and "unknown trajectory 'zzzzzz'" in err


@pytest.mark.parametrize(("make", "bad", "suggestion"), [
    (lambda: w.Parameters(mu=1), "'mu'", "'nu'"),
    (lambda: w.Parameters(lamda_p=1), "'lamda_p'", "'lambda_p'"),
    (lambda: w.VelocityLimit(wheels=4.0), "'wheels'", "'wheel'"),
    (lambda: w.AccelerationLimit(amax=1.0), "'amax'", "'a_max'"),
    (lambda: w.JointPositionLimit(gian=1.0), "'gian'", "'gain'"),
    (lambda: w.ManipulabilityDamper(flor=0.5), "'flor'", "'floor'"),
    (lambda: w.CircleTrajectory(radiuss=1.0), "'radiuss'", "'radius'"),
    (lambda: w.VTrajectory(durration=5.0), "'durration'", "'duration'"),
    (lambda: w.make_trajectory("helix", turn=2), "'turn'", "'turns'"),
])
def test_constructor_keywords(make, bad: str, suggestion: str) -> None:
    with pytest.raises(ConfigError) as info:
        make()
    msg = str(info.value)
    assert not isinstance(info.value, TypeError)
    assert bad in msg and f"did you mean {suggestion}?" in msg, msg


def test_controller_keyword() -> None:
    robot = w.load_robot("wmsdm")
    with pytest.raises(ConfigError, match=r"'solvr'.*did you mean 'solver'\?"):
        w.Controller(robot, w.Parameters(), solvr="daqp")


def test_valid_keywords_still_build() -> None:
    assert w.Parameters(nu=3.0, eta=0.05).nu == 3.0
    assert w.VelocityLimit(4.0, 0.3).joint == 0.3  # positional arguments pass through
    assert w.CircleTrajectory(radius=1.0).radius == 1.0


def test_helper_rules() -> None:
    assert closest("wdcm", ["wdcmm", "mvn"]) == "wdcmm"
    assert closest("LAMBDA", ["lambda_p", "Lambda"]) == "Lambda"  # a case-only difference wins
    assert closest("zzz", ["wdcmm", "mvn"]) is None
    assert did_you_mean("zzz", ["wdcmm"]) == ""
    assert did_you_mean("--formulaton", ["--formulation"], quote=str) == "; did you mean --formulation?"
    err = unknown_name("robot", "wmsd", ["wmsdm", "iiwa7_like"], listed="shipped")
    assert isinstance(err, ConfigError) and err.name == "robot" and err.value == "wmsd"
    assert str(err) == "unknown robot 'wmsd'; did you mean 'wmsdm'?; shipped: ['iiwa7_like', 'wmsdm']"
    many = [f"name_{i:02d}" for i in range(20)]
    assert "20 names (see the list)" in str(unknown_name("thing", "name_0", many, where="see the list"))
    assert "name_19" in str(unknown_name("thing", "qqqqqq", many, where="see the list"))  # no suggestion: listed
    with pytest.raises(ConfigError, match=r"f\(\) has no parameter 'b'; did you mean 'bb'\?; valid: \['a', 'bb'\]"):
        check_keywords("f()", ["a", "b"], ["a", "bb"])
