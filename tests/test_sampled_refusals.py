"""Refusals of the sampled loop, the MuJoCo plant, the physics experiment and robot files on hostile
input: a typed error naming the bad value before anything runs or is written; CLI exit 2, one line."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from wdcmm_qp import Kinematics, load_robot
from wdcmm_qp.cli import main
from wdcmm_qp.config import make_run_config
from wdcmm_qp.errors import ConfigError, ModelError
from wdcmm_qp.robots import __file__ as _robots_init
from wdcmm_qp.sampled import simulate_sampled

ROBOTS = Path(_robots_init).parent
needs_mujoco = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None,
                                  reason="the physics extra (mujoco) is not installed")


def _one_line(capsys: pytest.CaptureFixture[str], fragment: str) -> None:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err


def test_a_control_period_longer_than_the_run_is_refused(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 1.0})
    with pytest.raises(ConfigError, match=r"control_dt 100 s is longer than the run \(1 s\)"):
        simulate_sampled(cfg, control_dt=100.0)
    res = simulate_sampled(cfg, control_dt=1.0)  # one period: one hold, the run ends at the duration
    assert res.t.tolist() == [0.0, 1.0]
    out = tmp_path / "o"
    assert main(["simulate", "--control-dt", "100", "--task-param", "duration=1", "--no-progress",
                 "--out", str(out)]) == 2
    _one_line(capsys, "control_dt 100 s")
    assert not out.exists()


@needs_mujoco
def test_more_physics_steps_than_the_cap_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 0.05})
    with pytest.raises(ConfigError, match=r"timestep 1e-09 s takes 5e\+07 physics steps") as info:
        simulate_sampled(cfg, plant="mujoco", plant_settings={"timestep": 1e-9})
    assert info.value.name == "timestep"
    out = tmp_path / "o"
    assert main(["simulate", "--plant", "mujoco", "--plant-param", "timestep=1e-9", "--task-param", "duration=0.05",
                 "--no-progress", "--out", str(out)]) == 2
    _one_line(capsys, "physics steps")
    assert not out.exists()
    lifted = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 0.02}, max_steps=None)
    res = simulate_sampled(lifted, plant="mujoco", plant_settings={"timestep": 1e-5, "contact_timeconst": 0.005})
    assert res.complete and len(res.t) == 3  # 2000 physics steps: under any cap once it is lifted


def test_physics_experiment_suggests_and_names_the_period(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    from wdcmm_qp.experiments.physics import run_physics_experiment

    out = tmp_path / "exp"
    for kw, fragment in (({"laws": ["wdcm"]}, "did you mean 'wdcmm'?"),
                         ({"tasks": ["circel"]}, "did you mean 'circle'?"),
                         ({"laws": ["wdcmm_mpc_limits"], "control_dt": 0.003},
                          r"\[mpc\] control_interval = 0.05 s must be a whole multiple of the run's dt = 0.003 s"),
                         ({"control_dt": 0.0}, "control_dt must be a whole number"),
                         ({"control_dt": math.nan}, "control_dt must be a whole number"),
                         ({"control_dt": 100.0}, "control_dt 100 s is longer than the circle run")):
        with pytest.raises(ConfigError, match=fragment):
            run_physics_experiment(out, progress=False, **kw)
    assert main(["physics-experiment", "--laws", "wdcm", "--no-progress", "--out", str(out)]) == 2
    _one_line(capsys, "did you mean 'wdcmm'?")
    assert not out.exists()


def _robot_file(tmp_path: Path, mount: str) -> Path:
    f = tmp_path / "r.toml"
    f.write_text(f'urdf = "{ROBOTS / "wmsdm_arm.urdf"}"\nbase_frame = "base_link"\nee_frame = "ee_link"\n'
                 f"mount = {mount}\n")
    return f


def test_a_mount_far_from_c_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ModelError, match=r"mount.xyz = \[1e\+300, 0.0, 0.0\] is more than 1000 m from C"):
        load_robot(_robot_file(tmp_path, "{ xyz = [1e300, 0, 0] }"))
    out = tmp_path / "o"
    assert main(["simulate", "--robot", str(_robot_file(tmp_path, "{ xyz = [0, -1e300, 0] }")), "--no-progress",
                 "--out", str(out)]) == 2
    _one_line(capsys, "mount.xyz")
    assert not out.exists()
    # within the bound the mount is a translation of the arm: the end effector moves by R(phi) xyz
    near = Kinematics(load_robot(_robot_file(tmp_path, "{ xyz = [999.0, 0, 0] }")))
    at_c = Kinematics(load_robot(_robot_file(tmp_path, "{ xyz = [0, 0, 0] }")))
    p = np.array([0.3, -0.2, 0.7, 0.1, -0.4, 0.5, 0.2, 0.3, -0.1])
    shift = near.position(p) - at_c.position(p)
    np.testing.assert_allclose(shift, [999.0 * math.cos(0.7), 999.0 * math.sin(0.7), 0.0], atol=1e-10)


def test_a_bare_urdf_from_the_command_line_says_to_write_a_robot_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    assert main(["simulate", "--robot", str(ROBOTS / "wmsdm_arm.urdf"), "--no-progress", "--out", str(out)]) == 2
    _one_line(capsys, "a robot file naming the URDF and both frames")
    assert not out.exists()


def test_a_plant_that_is_no_plant_is_refused_by_name() -> None:
    cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 0.1})
    with pytest.raises(ConfigError, match="or an object with the methods") as info:
        simulate_sampled(cfg, plant=3)  # type: ignore[arg-type]
    assert info.value.name == "plant"
    with pytest.raises(ConfigError, match="did you mean 'mujoco'"):
        simulate_sampled(cfg, plant="mujocoo")


@pytest.mark.parametrize("control_dt", [0.003, 0.1])
def test_a_control_period_that_does_not_divide_the_predictive_laws_grid_is_refused_before_any_step(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], control_dt: float) -> None:
    cfg = make_run_config("wmsdm", "wdcmm_mpc_limits", "circle", task_params={"duration": 0.3})
    with pytest.raises(ConfigError, match=r"\[mpc\] replan_period = 0.05 s is not a whole multiple of the control "
                                          rf"period {control_dt:g} s") as info:
        simulate_sampled(cfg, control_dt=control_dt)
    assert info.value.name == "control_dt" and info.value.value == control_dt
    out = tmp_path / "o"
    assert main(["simulate", "--control-dt", str(control_dt), "--formulation", "wdcmm_mpc_limits", "--task-param",
                 "duration=0.3", "--no-progress", "--out", str(out)]) == 2
    _one_line(capsys, "use a control_dt that divides it")
    assert not out.exists()


def test_the_acceleration_level_is_still_refused_by_the_sampled_loop() -> None:
    cfg = make_run_config("wmsdm", "acc_wdcmm", "circle", task_params={"duration": 0.3})
    with pytest.raises(ConfigError, match="is acceleration-level; the sampled loop runs velocity-level laws"):
        simulate_sampled(cfg, control_dt=0.01)


@pytest.mark.parametrize(("key", "value", "fragment"), [("offset", 1e300, "more than 1000 m from the axle"),
                                                        ("half_axle", 1e300, "outside"),
                                                        ("wheel_radius", 1e-300, "outside")])
def test_a_platform_out_of_range_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str], key: str,
                                            value: float, fragment: str) -> None:
    from wdcmm_qp import Platform

    with pytest.raises(ConfigError, match=fragment) as info:
        Platform(**{key: value})
    assert info.value.name == key
    f = tmp_path / "r.toml"
    f.write_text(f'urdf = "{ROBOTS / "wmsdm_arm.urdf"}"\nbase_frame = "base_link"\nee_frame = "ee_link"\n'
                 f"[platform]\n{key} = {value!r}\n")
    out = tmp_path / "o"
    assert main(["simulate", "--robot", str(f), "--no-progress", "--out", str(out)]) == 2
    _one_line(capsys, fragment)
    assert not out.exists()
    Platform(wheel_radius=1e-6, half_axle=1e3, offset=-1e3)  # the range's ends are accepted
