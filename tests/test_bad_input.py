"""Bad input: every mistake raises a typed error deriving from WdcmmError, whose message names the
bad value, before any work is done (no kinematics evaluated, no law called, nothing written);
the CLI turns each into exit code 2 and one line on stderr."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp import (
    CircleTask,
    ConfigError,
    Formulation,
    ModelError,
    OutputError,
    Platform,
    VTask,
    WdcmmError,
    load_formulation,
    load_robot,
    make_law,
    make_task,
    simulate,
)
from wdcmm_qp.cli import main
from wdcmm_qp.result import ensure_out_dir

TINY = CircleTask(duration=0.05)


@pytest.fixture
def spies(kin, robot, tools):
    """A counting Kinematics wrapper and a counting law: both must stay at zero calls."""
    return tools.SpyKinematics(kin), tools.SpyLaw(robot.n_q)


def raises(exc_type, *fragments):
    """pytest.raises for a WdcmmError subclass, then check the message names every fragment."""

    class _Ctx:
        def __enter__(self):
            self._cm = pytest.raises(exc_type)
            self.info = self._cm.__enter__()
            return self.info

        def __exit__(self, *exc):
            out = self._cm.__exit__(*exc)  # fails the test if nothing was raised
            if not out:  # another exception type: let it propagate
                return out
            err = self.info.value
            assert isinstance(err, WdcmmError), type(err)
            msg = str(err)
            for f in fragments:
                assert f in msg, f"{f!r} not in message {msg!r}"
            return out

    return _Ctx()


def assert_no_work(spies):
    spy_kin, spy_law = spies
    assert spy_kin.calls == 0, "kinematics evaluated before the error"
    assert spy_law.calls == 0, "law called before the error"


# -- unknown names -------------------------------------------------------------------------------


def test_unknown_task():
    with raises(ConfigError, "'square'", "circle", "v") as ei:
        make_task("square")
    assert ei.value.name == "task" and ei.value.value == "square"


def test_unknown_task_parameter():
    with raises(ConfigError, "circle", "wobble"):
        make_task("circle", wobble=3)


def test_unknown_formulation(robot, spies):
    with raises(ConfigError, "'nope'", "wdcmm"):
        load_formulation("nope")
    with raises(ConfigError, "'nope'"):
        simulate(robot, "nope", TINY, kinematics=spies[0], law=spies[1])
    assert_no_work(spies)


def test_unknown_robot():
    with raises(ConfigError, "'nope'", "wmsdm", "iiwa7_like") as ei:
        load_robot("nope")
    assert ei.value.value == "nope"
    with raises(ConfigError, "'nope'"):
        simulate("nope", "wdcmm", TINY)


def test_unknown_law_and_integrator(robot, spies):
    with raises(ConfigError, "'magic'"):
        Formulation(name="x", law="magic")
    with raises(ConfigError, "'Euler'", "rk4"):
        simulate(robot, "wdcmm", TINY, integrator="Euler", kinematics=spies[0], law=spies[1])
    assert_no_work(spies)
    with raises(ConfigError, "solver"):
        make_law(load_formulation("wdcmm"), robot.n_q, solver="osqp")


# -- bad numbers ---------------------------------------------------------------------------------


@pytest.mark.parametrize("param", ["eta", "nu", "lambda_p"])
@pytest.mark.parametrize("value", [-1.0, -1e-9, math.nan, math.inf, "6"])
def test_bad_scheme_parameter(param, value):
    with raises(ConfigError, param, repr(value)) as ei:
        Formulation(name="x", **{param: value})
    assert ei.value.name == param
    with raises(ConfigError, param, repr(value)):
        load_formulation("wdcmm").with_params(**{param: value})


@pytest.mark.parametrize("param", ["eta", "nu", "lambda_p"])
def test_bad_scheme_parameter_in_file(tmp_path, param):
    f = tmp_path / "bad.toml"
    f.write_text(f'name = "bad"\nlaw = "wdcmm"\n[parameters]\n{param} = -2.5\n')
    with raises(ConfigError, param, "-2.5"):
        load_formulation(f)
    f.write_text(f'name = "bad"\nlaw = "wdcmm"\n[parameters]\n{param} = nan\n')
    with raises(ConfigError, param, "nan"):
        load_formulation(f)


def test_bad_formulation_files(tmp_path):
    f = tmp_path / "typo.toml"
    f.write_text('name = "typo"\n[parameters]\netaa = 0.1\n')
    with raises(ConfigError, "etaa"):
        load_formulation(f)
    f.write_text("name = = 1\n")
    with raises(ConfigError, str(f)):
        load_formulation(f)


@pytest.mark.parametrize("dt", [-0.01, 0.0, math.nan, math.inf, True, "0.01"])
def test_bad_dt(robot, spies, dt):
    with raises(ConfigError, "dt", repr(dt)) as ei:
        simulate(robot, "wdcmm", TINY, dt=dt, kinematics=spies[0], law=spies[1])
    assert ei.value.name == "dt"
    assert_no_work(spies)


@pytest.mark.parametrize("n_given", [1, 5, 7])
def test_wrong_length_theta0(robot, spies, n_given):
    task = CircleTask(theta0=(0.1,) * n_given)
    with raises(ConfigError, "theta0", f"{n_given} entries", "n = 6") as ei:
        simulate(robot, "wdcmm", task, kinematics=spies[0], law=spies[1])
    assert ei.value.value == [0.1] * n_given
    assert_no_work(spies)
    with raises(ConfigError, "theta0", "()"):
        CircleTask(theta0=())


def test_wrong_length_theta0_second_arm(iiwa):
    """The default (six-entry) theta0 does not fit the seven-joint arm."""
    with raises(ConfigError, "theta0", "6 entries", "n = 7"):
        simulate(iiwa, "wdcmm", VTask())


@pytest.mark.parametrize("theta0", [("a", 0, 0, 0, 0, 0), (0, 0, math.nan, 0, 0, 0), (0, 0, math.inf, 0, 0, 0), 5])
def test_non_numeric_theta0(theta0):
    with raises(ConfigError, "theta0", repr(theta0)):
        CircleTask(theta0=theta0)
    with raises(ConfigError, "theta0"):
        make_task("v", theta0=theta0)


@pytest.mark.parametrize("xy0", [(1.0,), (1.0, 2.0, 3.0), (math.nan, 0.0), ("x", 0.0)])
def test_bad_xy0(xy0):
    with raises(ConfigError, "xy0", repr(xy0)):
        CircleTask(xy0=xy0)


@pytest.mark.parametrize(("param", "value"), [("duration", 0.0), ("duration", -3.0), ("duration", math.nan),
                                              ("radius", -1.2), ("tilt", math.inf), ("phi0", math.nan)])
def test_bad_task_numbers(param, value):
    with raises(ConfigError, param, repr(value)):
        make_task("circle", **{param: value})


def test_bad_scaling():
    with raises(ConfigError, "'cubic'", "sin2"):
        CircleTask(scaling="cubic")


@pytest.mark.parametrize(("field", "value"), [("wheel_radius", -0.1), ("half_axle", 0.0), ("offset", math.nan)])
def test_bad_platform(field, value):
    kw = {"wheel_radius": 0.1, "half_axle": 0.3, "offset": 0.1, field: value}
    with raises(ConfigError, field, repr(value)):
        Platform(**kw)


# -- Lambda ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("Lambda", [(0, 0, 1, 1), (0,) * 9])
def test_wrong_length_Lambda(robot, spies, Lambda):
    form = Formulation(name="x", Lambda=Lambda)
    with raises(ConfigError, f"{len(Lambda)} entries", "2+n = 8") as ei:
        form.Lambda_diag(robot.n_q)
    assert ei.value.name == "Lambda" and ei.value.value == list(Lambda)
    with raises(ConfigError, f"{len(Lambda)} entries"):
        simulate(robot, form, TINY, kinematics=spies[0])  # the law is built from the formulation
    assert spies[0].calls == 0


def test_bad_Lambda_values():
    with raises(ConfigError, "Lambda", "'diag'"):
        Formulation(name="x", Lambda="diag")
    with raises(ConfigError, "Lambda entry", "-1"):
        Formulation(name="x", Lambda=(0, 0, 1, 1, -1, 1, 1, 1))


# -- robot descriptions ------------------------------------------------------------------------------


def test_unparseable_urdf(tmp_path):
    bad = tmp_path / "broken.urdf"
    bad.write_text('<robot name="x"><link name="base_link"/><link name="ee"')
    with raises(ModelError, str(bad)):
        load_robot(bad, base_frame="base_link", ee_frame="ee")
    # and through a robot TOML that names it
    toml = tmp_path / "broken.toml"
    toml.write_text(f'urdf = "{bad}"\nbase_frame = "base_link"\nee_frame = "ee"\n')
    with raises(ModelError, str(bad)):
        load_robot(toml)


def test_urdf_with_bad_numbers(tmp_path, robot):
    text = robot.urdf_path.read_text()
    f = tmp_path / "bad_origin.urdf"
    f.write_text(text.replace('xyz="0 0 0.698"', 'xyz="0 zero 0.698"'))
    with raises(ModelError, "joint1", "'0 zero 0.698'"):
        load_robot(f, base_frame="base_link", ee_frame="ee_link")
    f = tmp_path / "bad_limit.urdf"
    f.write_text(text.replace('lower="-3.141592653589793"', 'lower="minus pi"', 1))
    with raises(ModelError, "joint1", "minus pi"):
        load_robot(f, base_frame="base_link", ee_frame="ee_link")
    f = tmp_path / "not_robot.urdf"
    f.write_text("<model/>")
    with raises(ModelError, "<model>"):
        load_robot(f, base_frame="base_link", ee_frame="ee_link")
    with raises(ModelError, "missing.urdf"):
        load_robot(tmp_path / "missing.urdf", base_frame="base_link", ee_frame="ee_link")


def test_urdf_lacking_the_ee_frame(tmp_path, robot):
    f = tmp_path / "arm.urdf"
    shutil.copy(robot.urdf_path, f)
    with raises(ModelError, "ee_frame", "'tool0'", "ee_link"):
        load_robot(f, base_frame="base_link", ee_frame="tool0")
    with raises(ModelError, "base_frame", "'world'"):
        load_robot(f, base_frame="world", ee_frame="ee_link")
    # a URDF whose ee link was removed altogether
    g = tmp_path / "no_ee.urdf"
    text = robot.urdf_path.read_text()
    start = text.index('<joint name="ee_joint"')
    g.write_text((text[:start] + text[text.index("</joint>", start) + len("</joint>"):])
                 .replace('<link name="ee_link"/>', ""))
    assert "ee_link" not in g.read_text().split("-->", 1)[1]
    with raises(ModelError, "'ee_link'"):
        load_robot(g, base_frame="base_link", ee_frame="ee_link")
    with raises(ConfigError, "ee_frame"):
        load_robot(f)  # a bare URDF needs the frames


def test_kinematics_of_another_robot(robot, kin, iiwa):
    with raises(ConfigError, "another robot", "n = 7", "n = 6"):
        simulate(iiwa, "wdcmm", CircleTask(theta0=(0.1,) * 7, duration=0.05), kinematics=kin)
    other = robot.with_platform(Platform(0.2, 0.3, 0.1))
    with raises(ConfigError, "another robot", "wheel_radius=0.2"):
        simulate(other, "wdcmm", TINY, kinematics=kin)
    # an equal robot loaded again is fine
    res = simulate(load_robot("wmsdm"), "wdcmm", TINY, kinematics=kin)
    assert res.complete


def test_state_of_wrong_length(kin):
    with raises(ConfigError, "(5,)", "(9,)"):
        kin.position(np.zeros(5))
    with raises(ConfigError, "(10,)"):
        kin.jacobian(np.zeros(10))


# -- output --------------------------------------------------------------------------------------------


def test_unwritable_output_dir(tmp_path, robot, kin):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    target = blocker / "runs"
    with raises(OutputError, str(target)):
        ensure_out_dir(target)
    with raises(OutputError, str(blocker)):
        ensure_out_dir(blocker)
    res = simulate(robot, "wdcmm", TINY, kinematics=kin)
    with raises(OutputError, str(target)):
        res.save(target, "run")
    assert blocker.read_text() == "not a directory"


# -- CLI -------------------------------------------------------------------------------------------------


@pytest.fixture
def bad_robot_files(tmp_path, robot):
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot><link")
    t1 = tmp_path / "broken_robot.toml"
    t1.write_text(f'urdf = "{broken}"\nbase_frame = "base_link"\nee_frame = "ee_link"\n')
    t2 = tmp_path / "no_tool_robot.toml"
    t2.write_text(f'urdf = "{robot.urdf_path}"\nbase_frame = "base_link"\nee_frame = "tool0"\n')
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    return {"broken": t1, "broken_urdf": broken, "no_tool": t2, "blocker": blocker}


CLI_CASES = {
    "task": (["--task", "square"], "'square'"),
    "formulation": (["--formulation", "nope"], "'nope'"),
    "robot": (["--robot", "nope"], "'nope'"),
    "eta": (["--param", "eta=-1"], "eta must be"),
    "nu_nan": (["--param", "nu=NaN"], "got nan"),
    "lambda_p": (["--param", "lambda_p=-20"], "-20"),
    "unknown_param": (["--param", "mu=1"], "'mu'"),
    "dt": (["--dt=-0.01"], "-0.01"),
    "dt_nan": (["--dt", "nan"], "got nan"),
    "theta0": (["--task-param", "theta0=[0.1,0.2]"], "2 entries"),
    "theta0_text": (["--task-param", 'theta0=["a",0,0,0,0,0]'], "'a'"),
    "lambda_len": (["--param", "Lambda=[0,0,1]"], "3 entries"),
    "integrator": (["--integrator", "Euler"], "'Euler'"),
    "urdf": (["--robot", "{broken}"], "{broken_urdf}"),
    "ee_frame": (["--robot", "{no_tool}"], "'tool0'"),
    "out": (["--out", "{blocker}/runs"], "{blocker}/runs"),
    "task_param_twice": (["--task-param", "duration=0.1"], "duration is given twice"),
    "param_twice": (["--param", "nu=1", "--param", "nu = 2"], "nu is given twice"),
}


@pytest.mark.parametrize("case", sorted(CLI_CASES))
def test_cli_bad_input(case, bad_robot_files, tmp_path, capsys):
    args, fragment = CLI_CASES[case]
    fmt = {k: str(v) for k, v in bad_robot_files.items()}
    args = [a.format(**fmt) for a in args]
    fragment = fragment.format(**fmt)
    out_dir = tmp_path / "out"
    argv = ["simulate", "--task-param", "duration=0.05", "--out", str(out_dir), *args]
    rc = main(argv)
    cap = capsys.readouterr()
    assert rc == 2, (rc, cap.err)
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("wdcmm-qp: error: ")
    assert fragment in lines[0], (fragment, lines[0])
    assert "Traceback" not in cap.err
    assert cap.out == ""  # no run was made
    assert not list(tmp_path.rglob("*.npz"))


def test_cli_simulate_writes_run(tmp_path, capsys):
    import json

    out = tmp_path / "runs"
    rc = main(["simulate", "--task", "v", "--task-param", "duration=0.3", "--task-param", "length=0.1",
               "--formulation", "scheme1", "--param", "nu=3", "--out", str(out), "--name", "myrun"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    npz, js = out / "myrun.npz", out / "myrun.json"
    assert npz.is_file() and js.is_file()
    assert str(npz) in cap.out
    with np.load(npz) as z:
        names = set(z.files)
        assert {"t", "q", "pose", "qdot", "r", "r_d", "w", "w_arm", "compute_time"} <= names
        N = 31
        assert z["t"].shape == (N,) and z["q"].shape == (N, 8) and z["pose"].shape == (N, 3)
        assert z["qdot"].shape == (N, 8) and z["r"].shape == (N, 3) and z["r_d"].shape == (N, 3)
        assert z["w"].shape == (N,) and z["w_arm"].shape == (N,)
        assert np.linalg.norm(z["r"] - z["r_d"], axis=1).max() < 1e-5
    doc = json.loads(js.read_text())
    f = doc["params"]["formulation"]
    assert (f["name"], f["nu"], f["eta"]) == ("scheme1", 3.0, 0.0)
    assert doc["params"]["task"]["name"] == "v" and doc["params"]["task"]["duration"] == 0.3
    assert doc["metrics"]["steps"] == N


def test_cli_default_name(tmp_path, capsys):
    rc = main(["simulate", "--task-param", "duration=0.05", "--out", str(tmp_path)])
    assert rc == 0
    assert (tmp_path / "circle_wdcmm.npz").is_file() and (tmp_path / "circle_wdcmm.json").is_file()


@pytest.mark.parametrize("text, fragment", [
    ('law="qp"\nlimits=5\n[solver]\nname="daqp"\n', r"\[limits\] must be a table"),
    ('law="qp"\nparameters=5\n', "parameters"),
    ('law="qp"\nsolver="daqp"\n', r"\[solver\] must be a table"),
    ('law="qp"\nfallback=5\n[solver]\nname="daqp"\n', r"\[fallback\] must be a table"),
    ('law="qp"\n[[parameters]]\nnu=1\n', "parameters"),
    ('law="qp"\n[limitz]\njoint_velocity=0.3\n[solver]\nname="daqp"\n', r"did you mean \[limits\]"),
    ('law="wdcmm"\n[limits]\njoint_velocity=0.3\n', "reads no table"),
    ('law="clipped"\n[solver]\nname="daqp"\n', "solver"),
    ('law="qp"\nname={a=1}\n', "name must be a string"),
    ('law="qp"\n[solver]\nname="daqp"\nwarm_start=2\n', "warm_start"),
    ('law="qp"\n[solver]\nname="daqp"\n[fallback]\npolicy="zero"\nextra=1\n', "fallback"),
    ("law=" + "[" * 5000 + "]" * 5000 + "\n", "TOML"),
])
def test_malformed_formulation_files(tmp_path, text: str, fragment: str) -> None:
    from wdcmm_qp.errors import ConfigError

    f = tmp_path / "f.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=fragment):
        w.simulate("wmsdm", str(f), w.CircleTask(duration=0.05))


def test_non_utf8_formulation_and_robot_files(tmp_path) -> None:
    from wdcmm_qp.errors import ConfigError, ModelError

    f = tmp_path / "b.toml"
    f.write_bytes(b"\xff\xfe")
    with pytest.raises(ConfigError, match="UTF-8"):
        w.load_formulation(str(f))
    with pytest.raises(ModelError, match="UnicodeDecodeError"):
        w.load_robot(str(f))


# -- the long commands' own options: exit 2, one line, before anything is created ----------------

LONG_COMMAND_CASES = {
    "bench_stride_0": (["bench", "--stride", "0"], "--stride must be an integer >= 1, got 0"),
    "bench_stride_neg": (["bench", "--stride", "-1"], "got -1"),
    "bench_timeout_nan": (["bench", "--timeout", "nan"], "--timeout must be a finite number of seconds > 0, got nan"),
    "bench_timeout_0": (["bench", "--timeout", "0"], "got 0.0"),
    "bench_timeout_neg": (["bench", "--timeout", "-1"], "got -1.0"),
    "bench_timeout_inf": (["bench", "--timeout", "inf"], "got inf"),
    **{f"qp_experiment_dt_{name}": (["qp-experiment", "--dt", v], f"got {got}")
       for name, v, got in (("nan", "nan", "nan"), ("neg", "-1", "-1.0"), ("0", "0", "0.0"), ("inf", "inf", "inf"))},
    "qp_experiment_dt_tiny": (["qp-experiment", "--dt", "1e-300"], "steps, more than the cap"),
    **{f"acc_experiment_dt_{name}": (["acc-experiment", "--dt", v], f"--dt must be a finite positive step, got {got}")
       for name, v, got in (("nan", "nan", "nan"), ("neg", "-1", "-1.0"), ("0", "0", "0.0"), ("inf", "inf", "inf"))},
    "acc_experiment_dt_tiny": (["acc-experiment", "--dt", "1e-6"], "takes 3e+07 steps, more than the cap"),
    "acc_experiment_solver": (["acc-experiment", "--solver", "nope"], "'nope'"),
    "acc_experiment_workers": (["acc-experiment", "--workers", "0"], "workers must be an integer >= 1"),
}


@pytest.mark.parametrize("case", sorted(LONG_COMMAND_CASES))
def test_long_command_bad_option(case, tmp_path, capsys):
    argv, fragment = LONG_COMMAND_CASES[case]
    out = tmp_path / "out"
    rc = main([*argv, "--out", str(out)])
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("wdcmm-qp: error: "), (rc, cap.err)
    assert fragment in lines[0], (fragment, lines[0])
    assert not out.exists() and cap.out == ""


@pytest.mark.parametrize("cmd", [["simulate"], ["plan", "--task", "circle"]])
def test_cli_an_empty_name_is_refused_not_replaced(tmp_path, capsys, cmd):
    rc = main([*cmd, "--task-param", "duration=0.05", "--name", "", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "--name" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()
