"""Runs of the real robots: TIAGo's circle against Pinocchio, its URDF limits kept, the initial state
checked against the URDF, runs that replay from anywhere, the error without the ``robots`` extra."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from test_real_robots import CASES, reference_model

from wdcmm_qp import load_robot
from wdcmm_qp.cli import main
from wdcmm_qp.errors import ConfigError, ModelError
from wdcmm_qp.kernels.functions import robot_description
from wdcmm_qp.result import SimulationResult

TIAGO = CASES[0]


def fk_of_recorded_states(res: SimulationResult) -> np.ndarray:
    """Pinocchio's end-effector position of the original TIAGo URDF at every recorded state."""
    model, fid = reference_model(TIAGO)
    data = model.createData()
    idx = [model.joints[model.getJointId(n)].idx_q for n in TIAGO.joints]
    names = res.params["robot"]["coordinates"][2:]
    assert names == list(TIAGO.joints)
    out = np.empty((len(res.t), 3))
    for k, (pose, q) in enumerate(zip(res.pose, res.q, strict=True)):
        x = pin.neutral(model)
        x[:4] = pose[0], pose[1], math.cos(pose[2]), math.sin(pose[2])
        x[idx] = q[2:]
        pin.framesForwardKinematics(model, data, x)
        out[k] = data.oMf[fid].translation
    return out


def run(tmp_path: Path, *argv: str, name: str = "run") -> SimulationResult:
    assert main(["simulate", "--robot", "tiago", "--out", str(tmp_path), "--name", name, *argv]) == 0
    return SimulationResult.load(tmp_path / f"{name}.npz")


def check_circle(res: SimulationResult, torso_travel: float) -> None:
    assert res.params["robot"]["coordinates"][:3] == ["wheel_left_joint", "wheel_right_joint", "torso_lift_joint"]
    assert float(np.max(res.position_error)) <= 1e-5
    assert float(np.ptp(res.q[:, 2])) >= torso_travel  # the torso moves [m]
    assert float(np.abs(res.r - fk_of_recorded_states(res)).max()) <= 1e-9


def test_tiago_circle_short(tmp_path: Path) -> None:
    check_circle(run(tmp_path, "--task", "circle", "--task-param", "duration=3"), 0.02)


@pytest.mark.slow
def test_tiago_circle(tmp_path: Path) -> None:
    check_circle(run(tmp_path, "--task", "circle"), 0.1)


def check_urdf_limits(res: SimulationResult) -> None:
    rob = load_robot("tiago")
    vmax = np.r_[rob.wheel_velocity_limit, rob.joint_velocity_limit]
    assert float((np.abs(res.qdot) - vmax).max()) <= 1e-9
    assert float((rob.joint_lower - res.q[:, 2:]).max()) <= 1e-9
    assert float((res.q[:, 2:] - rob.joint_upper).max()) <= 1e-9


def test_tiago_urdf_limits_short(tmp_path: Path) -> None:
    res = run(tmp_path, "--formulation", "wdcmm_qp_urdf_limits", "--task-param", "duration=3")
    check_urdf_limits(res)
    assert float(np.abs(res.qdot[:, :2]).max()) > 10.0  # the wheels run at their URDF limit, 10.15 rad/s


@pytest.mark.slow
def test_tiago_urdf_limits(tmp_path: Path) -> None:
    check_urdf_limits(run(tmp_path, "--formulation", "wdcmm_qp_urdf_limits"))


def test_initial_joint_outside_its_limit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    theta = list(load_robot("tiago").home or ())
    theta[1] = -0.5
    argv = ["simulate", "--robot", "tiago", "--task-param", "duration=0.05", "--task-param",
            f"theta0={json.dumps(theta)}", "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'arm_1_joint' = -0.5 rad" in err and "[0, 2.74889]" in err
    assert not (tmp_path / "out").exists()
    assert main([*argv, "--allow-outside-limits"]) == 0


def test_tiago_replay_from_another_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run(tmp_path / "runs", "--task-param", "duration=0.5", name="t")
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    assert main(["animate", "../runs/t.npz", "--out", "replay.html"]) == 0
    assert (tmp_path / "elsewhere" / "replay.html").stat().st_size > 10_000


def test_user_robot_replays_after_its_files_moved(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    src = Path(str(load_robot("wmsdm").urdf_path))
    rdir = tmp_path / "robot"
    rdir.mkdir()
    shutil.copy(src, rdir / "arm.urdf")
    (rdir / "mine.toml").write_text('name = "mine"\nurdf = "arm.urdf"\nbase_frame = "base_link"\nee_frame = "ee_link"\n'
                                    'mount = { xyz = [0.0, 0.0, 0.05], rpy = [0.0, 0.0, 0.2] }\n')
    monkeypatch.chdir(rdir)
    assert main(["simulate", "--robot", "mine.toml", "--task-param", "duration=0.3", "--out", "../runs",
                 "--name", "m"]) == 0
    shutil.rmtree(rdir)
    monkeypatch.chdir(tmp_path)
    assert main(["animate", "runs/m.npz"]) == 0
    from wdcmm_qp.replay.source import robot_of_run

    rob = robot_of_run(SimulationResult.load(tmp_path / "runs" / "m.npz"))
    assert rob.chain[0].name == "mount" and rob.chain[0].rpy == (0.0, 0.0, 0.2)


def test_shipped_robot_with_another_description_is_refused() -> None:
    from wdcmm_qp import Platform
    from wdcmm_qp.robot_record import robot_from_record, robot_record

    rec = robot_record(load_robot("panda_on_base").with_platform(Platform(0.2, 0.3, 0.05)))
    back = robot_from_record(rec)
    assert back.name == "panda_on_base" and back.platform == Platform(0.2, 0.3, 0.05)
    rec["source"]["sha256"] = "0" * 64
    with pytest.raises(ModelError, match="describes it differently"):
        robot_from_record(rec)


def test_without_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    from importlib import metadata

    real = metadata.distribution

    def missing(name: str) -> metadata.Distribution:
        if name == "example-robot-data":
            raise metadata.PackageNotFoundError(name)
        return real(name)

    import wdcmm_qp.robot as robot_module

    monkeypatch.setattr(metadata, "distribution", missing)
    monkeypatch.setattr(robot_module, "_PACKAGE_FILES", {})  # nothing found earlier in this process
    with pytest.raises(ModelError, match=r"not installed: pip install 'wdcmm-qp\[robots\]'"):
        load_robot("tiago")


def test_wheel_velocity_urdf_needs_urdf_wheels() -> None:
    from wdcmm_qp import load_formulation, make_law

    rob = load_robot("wmsdm")
    with pytest.raises(ConfigError, match="no URDF velocity limit for \\['phi_l', 'phi_r'\\].*wheels"):
        make_law(load_formulation("wdcmm_qp_urdf_limits"), rob.n_q, robot=rob)
    tiago = load_robot("tiago")
    law = make_law(load_formulation("wdcmm_qp_urdf_limits"), tiago.n_q, robot=tiago)
    assert law.limits.wheel_vmax.tolist() == [10.152284264, 10.152284264]
    assert law.limits.joint_vmax[0] == 0.07  # the torso [m/s]


def test_kernel_cache_key_follows_the_description() -> None:
    from dataclasses import replace

    rob = load_robot("ur5_on_base")
    moved = replace(rob, chain=(replace(rob.chain[0], xyz=(0.0, 0.0, 0.51)), *rob.chain[1:]))
    assert robot_description(rob) != robot_description(moved)
    frozen = replace(rob, chain=(*rob.chain[:-2], replace(rob.chain[-2], frozen=0.1), rob.chain[-1]))
    assert robot_description(rob) != robot_description(frozen)


def test_suite_judges_each_robot_against_its_own_limits() -> None:
    from wdcmm_qp.suite.definition import load_suite
    from wdcmm_qp.suite.worker import bound_violation

    crit = load_suite().success
    wheel, joint = crit.velocity_bounds(load_robot("tiago"))
    assert wheel.tolist() == [10.152284264] * 2 and joint[0] == 0.07 and joint[1] == 2.7
    wheel, joint = crit.velocity_bounds(load_robot("ur5_on_base"))  # the WMSDM platform: the suite's wheel bound
    assert wheel.tolist() == [4.0, 4.0] and joint.tolist() == [3.15, 3.15, 3.15, 3.2, 3.2, 3.2]
    wheel, joint = crit.velocity_bounds(load_robot("wmsdm"))  # placeholder URDF limits: the suite's numbers
    assert wheel.tolist() == [4.0, 4.0] and joint.tolist() == [0.3] * 6
    qdot = np.zeros((2, 10))
    qdot[1, 2] = 0.1  # the torso at 0.1 m/s: 0.03 m/s over its limit
    assert bound_violation(qdot, *crit.velocity_bounds(load_robot("tiago"))) == pytest.approx(0.03)


def test_suite_uses_the_robots_home_pose() -> None:
    from wdcmm_qp.suite.spec import make_suite_spec

    spec = make_suite_spec(robots=["tiago"], formulations=["wdcmm"], trajectories=["circle"])
    cfg = next(iter(spec.configs.values()))
    assert cfg.task.theta0 == load_robot("tiago").home


@pytest.mark.slow
def test_tiago_compiled_kernels_match_the_python_loop(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The generated C (torso prismatic, mimic-free chain) gives the Python loop's run."""
    monkeypatch.setenv("WDCMM_QP_KERNEL_CACHE", str(tmp_path / "kernels"))
    a = run(tmp_path, "--task-param", "duration=2", name="py")
    b = run(tmp_path, "--task-param", "duration=2", "--compiled", name="c")
    assert float(np.abs(a.r - b.r).max()) <= 1e-12
    assert float(np.abs(a.q - b.q).max()) <= 1e-10


def test_numeric_limits_files_say_whose_numbers_they_are() -> None:
    import tomllib

    from wdcmm_qp.formulation import formulations_dir

    checked = 0
    for f in sorted(formulations_dir().glob("*.toml")):
        limits = tomllib.loads(f.read_text()).get("limits", {})
        numeric = [k for k, v in limits.items() if isinstance(v, (int, float, list)) and not isinstance(v, bool)]
        if numeric:
            line = next(ln for ln in f.read_text().splitlines() if ln.startswith("[limits]"))
            assert "WMSDM" in line, f.name
            checked += 1
    assert checked >= 10


def test_the_robot_option_replaces_the_runs_robot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run(tmp_path, "--task-param", "duration=0.2", name="t")
    assert main(["animate", str(tmp_path / "t.npz"), "--robot", "tiago", "--out", str(tmp_path / "a.html")]) == 0
    capsys.readouterr()
    assert main(["animate", str(tmp_path / "t.npz"), "--robot", "wmsdm", "--out", str(tmp_path / "b.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has 6 arm joints, the run has 8" in err
