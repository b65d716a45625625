"""The MuJoCo plant and the sampled control loop: the generated model against the forward kinematics,
the kinematic plant against an independent integration, short closed-loop runs, the [plant] table's
checks, and the typed error without MuJoCo."""

from __future__ import annotations

import ast
import importlib.metadata
import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import wdcmm_qp as w
from wdcmm_qp.config import make_run_config
from wdcmm_qp.errors import ConfigError
from wdcmm_qp.physics.mjcf import EE_CHECK_TOLERANCE, mjcf
from wdcmm_qp.physics.settings import plant_settings
from wdcmm_qp.plants import KinematicPlant, make_plant
from wdcmm_qp.sampled import StepLaw, simulate_sampled

ROOT = Path(__file__).resolve().parent.parent
needs_mujoco = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None,
                                  reason="the physics extra (mujoco) is not installed")


@needs_mujoco
@pytest.mark.parametrize("name", ["wmsdm", "iiwa7_like"])
def test_model_end_effector_equals_forward_kinematics(name: str) -> None:
    """At the paper's start and at random states (free pose, any joints), before any physics step."""
    from wdcmm_qp.physics.plant import MujocoPlant

    robot = w.load_robot(name)
    kin = w.Kinematics(robot)
    plant = MujocoPlant(robot, kinematics=kin)
    rng = np.random.default_rng(7)
    states = [np.r_[0.0, 0.0, 7 * np.pi / 8, np.zeros(robot.n_arm)]]
    states += [np.r_[rng.uniform(-3, 3, 2), rng.uniform(-4, 4), rng.uniform(-np.pi, np.pi, robot.n_arm)]
               for _ in range(20)]
    for p0 in states:
        plant.reset(p0)
        assert plant.ee_check_m <= EE_CHECK_TOLERANCE
        assert np.linalg.norm(plant.data.site_xpos[plant._ee] - kin.position(p0)) <= 1e-12
        m = plant.measure()  # the measurement reads the state back
        assert np.allclose(m.p, p0, rtol=0, atol=1e-12) and np.allclose(m.q, np.r_[0.0, 0.0, p0[3:]], atol=0)


@needs_mujoco
def test_model_geometry_comes_from_the_robot_file() -> None:
    import mujoco

    robot = w.load_robot("iiwa7_like")  # r = 0.08, b = 0.25, d = 0.15
    model = mujoco.MjModel.from_xml_string(mjcf(robot, plant_settings()))
    for side, y in (("left", 0.25), ("right", -0.25)):
        assert np.allclose(model.body(f"wheel_{side}").pos, [-0.15, y, 0.08], atol=1e-15)
        assert np.allclose(model.jnt_axis[model.joint(f"wheel_{side}").id], [0, 1, 0])
    assert model.nu == 2 + robot.n_arm and model.opt.timestep == 0.001
    arm_mass = sum(model.body(f"l{i}").mass[0] for i in range(1, 8))
    assert arm_mass == pytest.approx(7 * 2.0)  # no URDF inertials: the stated default link mass


@needs_mujoco
def test_urdf_inertials_are_used_where_given(tmp_path: Path) -> None:
    src = (ROOT / "wdcmm_qp" / "robots" / "wmsdm_arm.urdf").read_text()
    src = src.replace('<link name="link2"/>', '<link name="link2"><inertial><origin xyz="0 0.2 0" rpy="0 0 0"/>'
                      '<mass value="3.5"/><inertia ixx="0.1" iyy="0.02" izz="0.1" ixy="0" ixz="0" iyz="0"/>'
                      '</inertial></link>')
    import mujoco

    urdf = tmp_path / "arm.urdf"
    urdf.write_text(src)
    robot = w.load_robot(urdf, base_frame="base_link", ee_frame="ee_link")
    model = mujoco.MjModel.from_xml_string(mjcf(robot, plant_settings()))
    b = model.body("link2")
    assert b.mass[0] == pytest.approx(3.5) and np.allclose(b.ipos, [0, 0.2, 0])
    assert sorted(b.inertia) == pytest.approx([0.02, 0.1, 0.1])
    assert model.body("link3").mass[0] == pytest.approx(2.0)


def test_kinematic_plant_is_exact_under_a_held_command() -> None:
    """Against an independent adaptive integration of the model's rates (docs/model.md)."""
    robot = w.load_robot()
    kin = w.Kinematics(robot)
    plant = KinematicPlant(robot, kinematics=kin)
    p0 = w.CircleTask().initial_p(6)
    for qdot in (np.r_[1.3, -0.4, np.linspace(-0.3, 0.3, 6)], np.r_[2.0, 2.0, np.zeros(6)],
                 np.r_[0.7, 0.7 + 1e-12, np.ones(6)]):
        plant.reset(p0)
        plant.apply(qdot, 0.5)
        sol = solve_ivp(lambda t, p, u=qdot: kin.platform_rates(p[2], u), (0, 0.5), p0, rtol=1e-12, atol=1e-13)
        assert np.allclose(plant.measure().p, sol.y[:, -1], rtol=0, atol=1e-10)
        assert np.allclose(plant.measure().q[:2], qdot[:2] * 0.5)


def test_sampled_kinematic_loop_converges_to_the_continuous_run() -> None:
    cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 2.0})
    cont = w.simulate(cfg)
    fine = w.simulate(cfg, control_dt=0.001)
    coarse = w.simulate(cfg, control_dt=0.01)
    d_fine = np.abs(fine.r[::10] - cont.r).max()
    d_coarse = np.abs(coarse.r - cont.r).max()
    assert d_fine < d_coarse / 5  # zero-order hold: the gap shrinks with the period (first order)
    assert fine.complete and coarse.complete
    assert coarse.params["plant"]["name"] == "kinematic" and coarse.params["control_dt_s"] == 0.01


@needs_mujoco
def test_short_mujoco_closed_loop(tmp_path: Path) -> None:
    cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 1.5, "radius": 0.02})
    res = w.simulate(cfg, plant="mujoco")
    held = w.simulate(cfg, control_dt=0.01)  # the same hold on the kinematic plant
    n = len(res.t)
    assert n == 151 and res.complete
    assert held.position_error.max() < res.position_error.max() < 2e-3  # measured 2.0e-4 and 8.0e-4
    assert res.extra["qdot_measured"].shape == (n, 8) and res.extra["wheel_slip"].shape == (n, 2)
    lag = np.abs(res.extra["qdot_measured"][1:] - res.qdot[:-1]).max()  # actuators follow the held command
    assert 0 < lag < 0.1
    jump = np.abs(np.diff(res.qdot[:, :2], axis=0)).max()
    assert res.events["max_command_jump_wheel_rad_s"] == pytest.approx(jump, rel=1e-12)
    assert res.params["plant"]["ee_check_m"] <= EE_CHECK_TOLERANCE
    npz, _ = res.save(tmp_path, "run")
    back = w.SimulationResult.load(npz)
    assert np.array_equal(back.extra["tilt"], res.extra["tilt"]) and back.metrics["max_tilt_rad"] >= 0
    from wdcmm_qp.cli import main

    assert main(["animate", str(npz), "--out", str(tmp_path / "run.html"), "--frames", "5"]) == 0  # replayable
    assert (tmp_path / "run.html").stat().st_size > 0


@needs_mujoco
def test_soft_actuators_lag_more() -> None:
    cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 1.0, "radius": 0.1})
    stiff = simulate_sampled(cfg, plant="mujoco")
    soft = simulate_sampled(cfg, plant="mujoco", plant_settings={"wheel_kv": 2.0, "arm_kv": 5.0})
    gap = [np.abs(r.extra["qdot_measured"][1:] - r.qdot[:-1]).max() for r in (stiff, soft)]
    assert gap[1] > 3 * gap[0]


def test_time_scaled_error_is_against_its_own_progress() -> None:
    cfg = make_run_config("wmsdm", "wdcmm_qp_timescaled_limits", "circle", task_params={"duration": 2.0, "radius": 0.2})
    res = simulate_sampled(cfg, plant="kinematic", control_dt=0.01)
    ref = cfg.task.reference(res.r[0])
    for k in range(0, len(res.t), 9):
        assert np.array_equal(res.r_d[k], ref.path(res.extra["progress_tau"][k])[0])
    assert res.events["path_completed"] and np.all(np.diff(res.extra["progress_tau"]) >= 0)


@pytest.mark.parametrize("form", ["wdcmm_qp_limits", "wdcmm_qp_priority_limits", "wdcmm", "scheme1", "mvn",
                                  "gradient_projection"])
def test_step_adapter_equals_the_formulations_law(form: str) -> None:
    cfg = make_run_config("wmsdm", form, "circle")
    kin = w.Kinematics(cfg.robot)
    adapter = StepLaw(cfg, 0.01)
    assert adapter.describe()["per_step_api"] == "Controller"  # the closed forms too
    law = cfg.make_law()
    if hasattr(law, "bind"):
        law.bind(dt=0.01)
    rng = np.random.default_rng(3)
    for _ in range(5):
        p = np.r_[rng.uniform(-1, 1, 3), w.CircleTask().initial_p(6)[3:] + rng.uniform(-0.2, 0.2, 6)]
        q = np.r_[0.0, 0.0, p[3:]]
        ks = kin.evaluate(p)
        rp = rng.uniform(-0.3, 0.3, 3)
        prev = adapter.qdot_prev
        assert np.allclose(adapter.step(p, q, ks, rp), law(ks, rp, q=q, qdot_prev=prev), rtol=0, atol=1e-12)


@pytest.mark.parametrize("form", ["wdcmm", "mvn"])
def test_a_closed_form_run_through_the_controller_equals_its_per_step_call(monkeypatch: pytest.MonkeyPatch,
                                                                          form: str) -> None:
    import wdcmm_qp.sampled as sampled

    cfg = make_run_config("wmsdm", form, "circle", task_params={"duration": 2.0, "radius": 0.2})
    new = simulate_sampled(cfg, control_dt=0.01)
    monkeypatch.setattr(sampled, "CLOSED_FORM_LAWS", ())  # the closed form's own per-step call
    old = simulate_sampled(cfg, control_dt=0.01)
    assert new.params["law"]["per_step_api"] == "Controller" and old.params["law"]["per_step_api"] == "ClosedFormLaw"
    assert np.abs(new.qdot - old.qdot).max() < 1e-12 and np.abs(new.r - old.r).max() < 1e-12


@pytest.mark.parametrize("table, fragment", [
    ({"wheel_kvv": 3}, "did you mean 'wheel_kv'"),
    ({"arm_kv": -1}, "arm_kv must be positive"),
    ({"wheel_friction": float("nan")}, "finite"),
    ({"timestep": 0.01}, "contact_timeconst"),
    ({"integrator": "rk45"}, "integrator"),
    ({"gravity_compensation": 1}, "true or false"),
    ({"wheel_contact": "tyre"}, "wheel_contact"),
    ({"link_mass": True}, "link_mass"),
])
def test_bad_plant_table(table: dict, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        plant_settings(table)


@needs_mujoco
def test_bad_loop_arguments() -> None:
    cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 1.0})
    with pytest.raises(ConfigError, match="unknown plant"):
        simulate_sampled(cfg, plant="gazebo")
    with pytest.raises(ConfigError, match="control_dt"):
        simulate_sampled(cfg, control_dt=0.0)
    with pytest.raises(ConfigError, match="whole number of physics timesteps"):
        simulate_sampled(cfg, plant="mujoco", control_dt=0.0105)
    with pytest.raises(ConfigError, match="kinematic one"):
        make_plant("kinematic", cfg.robot, settings={"wheel_kv": 1.0})
    with pytest.raises(ConfigError, match="compiled"):
        w.simulate(cfg, plant="mujoco", compiled=True)


def test_without_mujoco_the_error_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` raises ImportError
    monkeypatch.delitem(sys.modules, "wdcmm_qp.physics.plant", raising=False)
    cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 1.0})
    with pytest.raises(ConfigError, match=r"pip install 'wdcmm-qp\[physics\]'"):
        w.simulate(cfg, plant="mujoco")


def test_cli_without_mujoco_exits_2_with_one_line(tmp_path: Path) -> None:
    code = ("import sys; sys.modules['mujoco'] = None; from wdcmm_qp.cli import main; "
            f"sys.exit(main(['simulate', '--plant', 'mujoco', '--task-param', 'duration=1', '--out', "
            f"{str(tmp_path / 'out')!r}]))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "wdcmm-qp[physics]" in lines[0] and not (tmp_path / "out").exists()


def test_cli_bad_plant_param_exits_2(tmp_path: Path) -> None:
    from wdcmm_qp.cli import main

    assert main(["simulate", "--plant", "mujoco", "--plant-param", "arm_kv=-3", "--out", str(tmp_path / "o")]) == 2
    assert main(["simulate", "--plant-param", "arm_kv=3", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


@needs_mujoco
def test_the_core_never_imports_the_physics_package() -> None:
    """The core reaches the MuJoCo plant only through wdcmm_qp.plants.OPTIONAL_PLANTS (module paths)."""
    pkg = ROOT / "wdcmm_qp"
    skip = {"physics", "commands", "experiments", "paper", "sweep", "suite", "bench", "replay", "cli.py"}
    for path in pkg.rglob("*.py"):
        rel = path.relative_to(pkg)
        if rel.parts[0] in skip:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                assert not (node.module or "").startswith(("physics", "wdcmm_qp.physics")), rel
            elif isinstance(node, ast.Import):
                assert not any(a.name.startswith(("wdcmm_qp.physics", "mujoco")) for a in node.names), rel
    from wdcmm_qp.physics.plant import MujocoPlant
    from wdcmm_qp.plants import OPTIONAL_PLANTS

    module, cls, *_ = OPTIONAL_PLANTS["mujoco"]
    assert getattr(__import__(module, fromlist=[cls]), cls) is MujocoPlant


@needs_mujoco
def test_a_platform_that_tips_over_stops_the_run() -> None:
    cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 1.5})  # 1.2 m in 1.5 s
    with pytest.raises(w.SimulationError, match="tipped over") as info:
        w.simulate(cfg, plant="mujoco")
    part = info.value.result
    assert part is not None and not part.complete and 1 < len(part.t) < 151
    assert part.extra["tilt"].max() <= np.pi / 4  # the states recorded before the stop


def test_physics_experiment_refuses_a_bad_selection(tmp_path: Path) -> None:
    from wdcmm_qp.experiments.physics import default_laws, run_physics_experiment

    assert default_laws()[:3] == ["wdcmm", "wdcmm_qp_limits", "wdcmm_qp_timescaled_limits"]
    for kw, fragment in (({"laws": ["wdcmm_typo"]}, "laws"), ({"frictions": [0.7]}, "frictions"),
                         ({"actuators": ["stiff", "stiff"]}, "actuators"), ({"control_dt": 0.0015}, "control_dt")):
        with pytest.raises(ConfigError, match=fragment):
            run_physics_experiment(tmp_path / "exp", progress=False, **kw)
    assert not (tmp_path / "exp").exists()


@needs_mujoco
@pytest.mark.slow
def test_physics_experiment_one_cell(tmp_path: Path) -> None:
    from wdcmm_qp.experiments.physics import run_physics_experiment

    exp = run_physics_experiment(tmp_path, laws=["wdcmm"], tasks=["circle"], actuators=["stiff"], frictions=[1.0],
                                 progress=False)
    (row,) = exp.rows
    assert row["complete"] and row["max_error_m"] <= 1e-3  # the acceptance of the default plant
    assert row["kinematic_max_error_m"] < row["kinematic_held_max_error_m"] < row["max_error_m"]
    back = w.SimulationResult.load(tmp_path / "runs" / f"{row['run']}.npz")
    assert back.position_error.max() == pytest.approx(row["max_error_m"], rel=1e-12)
    assert "| `wdcmm` | circle | stiff | 1 |" in (tmp_path / "report.md").read_text()


@needs_mujoco
def test_cli_plant_file_and_params(tmp_path: Path) -> None:
    from wdcmm_qp.cli import main

    f = tmp_path / "plant.toml"
    f.write_text("[plant]\nwheel_kv = 50.0\narm_kv = 80.0\n")
    out = tmp_path / "o"
    args = ["simulate", "--plant", "mujoco", "--plant-file", str(f), "--plant-param", "arm_kv=90",
            "--task-param", "duration=0.5", "--task-param", "radius=0.02", "--out", str(out), "--name", "r"]
    assert main(args) == 0
    back = w.SimulationResult.load(out / "r.npz")
    s = back.params["plant"]["settings"]
    assert (s["wheel_kv"], s["arm_kv"]) == (50.0, 90.0) and len(back.t) == 51
    f.write_text("[plant]\nwheel_kvv = 50.0\n")
    assert main([*args[:-2], "--name", "bad"]) == 2 and not (out / "bad.npz").exists()


def test_a_period_that_does_not_divide_the_duration() -> None:
    """Samples stay k dt_c apart; the last one is the first at or after the duration (the reference at rest there)."""
    cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 1.0, "radius": 0.02})
    res = simulate_sampled(cfg, control_dt=0.003)
    assert len(res.t) == 335 and np.allclose(np.diff(res.t), 0.003, rtol=0, atol=1e-12)
    assert res.t[-2] < 1.0 <= res.t[-1] and res.complete
    assert np.array_equal(res.r_d[-1], cfg.task.reference(res.r[0])(1.0)[0])


@needs_mujoco
def test_an_unstable_physics_step_stops_the_run_without_a_log_file(tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo's default warning handler would write MUJOCO_LOG.TXT here
    cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 1.0, "radius": 0.02})
    with pytest.raises(w.SimulationError, match="unstable between t = 0 and 0.01 s: Nan, Inf") as info:
        simulate_sampled(cfg, plant="mujoco", plant_settings={"integrator": "Euler", "arm_kv": 1e7, "wheel_kv": 1e7})
    assert info.value.result is not None and len(info.value.result.t) == 1
    assert not list(tmp_path.iterdir())


@needs_mujoco
@pytest.mark.skipif(importlib.util.find_spec("example_robot_data") is None and not any(
    d.metadata["Name"] == "example-robot-data" for d in importlib.metadata.distributions()),
    reason="the robots extra (example-robot-data) is not installed")
@pytest.mark.parametrize("name", ["tiago", "ur5_on_base", "panda_on_base"])
def test_real_robots_model_equals_forward_kinematics(name: str) -> None:
    """The published URDFs (their inertials, a prismatic torso, a mount above C), when installed."""
    from wdcmm_qp.physics.plant import MujocoPlant

    robot = w.load_robot(name)
    plant = MujocoPlant(robot)
    rng = np.random.default_rng(11)
    for _ in range(10):
        theta = np.array([rng.uniform(max(j.lower, -3.0), min(j.upper, 3.0)) for j in robot.arm_joints])
        plant.reset(np.r_[rng.uniform(-1, 1, 2), rng.uniform(-3, 3), theta])
        assert plant.ee_check_m <= EE_CHECK_TOLERANCE


@needs_mujoco
def test_frozen_and_mimic_joints(tmp_path: Path) -> None:
    from wdcmm_qp.physics.plant import MujocoPlant

    src = (ROOT / "wdcmm_qp" / "robots" / "wmsdm_arm.urdf").read_text()
    limit = '<limit lower="-3.141592653589793" upper="3.141592653589793" velocity="2.0" effort="100"/>'
    src = src.replace(f'<axis xyz="0 0 1"/>\n    {limit}\n  </joint>\n  <joint name="joint5"',
                      '<axis xyz="0 0 1"/>\n    <mimic joint="joint2" multiplier="0.5" offset="0.1"/>\n'
                      '  </joint>\n  <joint name="joint5"', 1)
    assert "<mimic" in src
    (tmp_path / "arm.urdf").write_text(src)
    (tmp_path / "r.toml").write_text('name = "r"\nurdf = "arm.urdf"\nbase_frame = "base_link"\nee_frame = "ee_link"\n'
                                     'freeze = { joint1 = 0.4 }\n')
    robot = w.load_robot(tmp_path / "r.toml")
    assert robot.n_arm == 4  # joint1 frozen, joint4 follows joint2
    kin = w.Kinematics(robot)
    plant = MujocoPlant(robot, kinematics=kin)
    p0 = np.r_[0.3, -0.2, 1.1, 1.2, 0.9, 0.5, 0.2]
    plant.reset(p0)
    assert plant.ee_check_m <= EE_CHECK_TOLERANCE
    plant.apply(np.r_[0.0, 0.0, 0.2, 0.0, 0.0, 0.0], 0.2)  # joint2 moves; joint4 follows through the constraint
    m = plant.model
    j2, j4 = plant.data.qpos[m.joint("joint2").qposadr[0]], plant.data.qpos[m.joint("joint4").qposadr[0]]
    assert abs(j4 - (0.5 * j2 + 0.1)) < 1e-3 and abs(j2 - 1.2) > 0.02


def test_a_tilt_limit_above_pi_is_refused_and_unknown_keys_are_suggested() -> None:
    assert plant_settings({"max_tilt": math.pi}).max_tilt == math.pi
    with pytest.raises(ConfigError, match="max_tilt must be at most pi"):
        plant_settings({"max_tilt": 3.2})
    with pytest.raises(ConfigError, match="did you mean 'max_tilt'"):
        plant_settings({"max_tlt": 0.5})
