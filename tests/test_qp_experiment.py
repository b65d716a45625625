"""The constrained experiment: its table agrees with its saved runs, its distance to the path with an
independent closed form, and the limited runs keep their bounds; the damper sweep; bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wdcmm_qp.cli import main
from wdcmm_qp.errors import ConfigError
from wdcmm_qp.experiments.constrained import run_constrained_experiment, run_damper_sweep, run_tolerance_sweep
from wdcmm_qp.experiments.constrained.metrics import SampledPath, speed_violation
from wdcmm_qp.experiments.constrained.runs import JOINT_VMAX, VARIANTS, WHEEL_VMAX
from wdcmm_qp.result import SimulationResult
from wdcmm_qp.trajectories import CircleTrajectory, VTrajectory


def circle_distance(r: np.ndarray, r0: np.ndarray, circle: CircleTrajectory) -> np.ndarray:
    """Exact distance to the circle: centre c, plane normal n, radius R (independent of the sampling)."""
    c_rel, u, w = circle.frame()
    n = np.cross(u, w)
    rel = r - (r0 + c_rel)
    z = rel @ n
    return np.hypot(np.linalg.norm(rel - z[:, None] * n, axis=1) - circle.radius, z)


def v_distance(r: np.ndarray, r0: np.ndarray, v: VTrajectory) -> np.ndarray:
    """Exact distance to the V's two straight legs."""
    L, a, p = v.length, v.opening, v.phi0
    u1 = np.array([math.cos(p - a), math.sin(p - a), 0.0])
    u2 = np.array([math.cos(p + a), math.sin(p + a), 0.0])
    corners = [r0, r0 + L * u1, r0 + L * u1 + L * u2]
    out = np.full(len(r), np.inf)
    for A, B in zip(corners[:-1], corners[1:], strict=True):
        s = np.clip((r - A) @ (B - A) / ((B - A) @ (B - A)), 0.0, 1.0)
        out = np.minimum(out, np.linalg.norm(r - (A + s[:, None] * (B - A)), axis=1))
    return out


def test_sampled_path_matches_the_exact_circle_and_v() -> None:
    rng = np.random.default_rng(3)
    r0 = np.array([0.4, -0.2, 0.8])
    circle, v = CircleTrajectory(), VTrajectory()
    for traj, exact in ((circle, circle_distance), (v, v_distance)):
        ref = traj.reference(r0)
        path = SampledPath.of(ref)
        near = np.array([ref.path(t)[0] for t in rng.uniform(0, traj.duration, 300)])
        pts = np.vstack([near + rng.normal(size=near.shape) * 1e-6, r0 + rng.normal(size=(300, 3)) * 0.5])
        assert np.max(np.abs(path.distance(pts) - exact(pts, r0, traj))) <= 1e-9
        assert path.sampling_error(ref) <= 1e-9


def test_speed_violation_edges() -> None:
    qd = np.zeros((3, 8))
    assert speed_violation(qd, 4.0, 0.3) == 0.0
    qd[1, 0] = -4.5
    qd[2, 7] = 0.35
    assert speed_violation(qd, 4.0, 0.3) == pytest.approx(0.5)
    assert speed_violation(qd, 4.0, 0.01) == pytest.approx(0.5)
    assert speed_violation(qd, 5.0, 0.3) == pytest.approx(0.05)


def test_qp_experiment_command(tmp_path, capsys) -> None:
    """A coarse (dt = 0.1 s) run of Scheme 2 on circle and V, every variant."""
    out = tmp_path / "qpx"
    assert main(["qp-experiment", "--out", str(out), "--dt", "0.1", "--schemes", "wdcmm", "--workers", "2",
                 "--no-plan"]) == 0  # the plan rows: test_planning.py (a plan solve takes minutes)
    err = capsys.readouterr().err
    assert "qp-experiment:" in err and "0/10" in err and "10/10" in err  # the progress bar, on stderr
    doc = json.loads((out / "experiment.json").read_text())
    rows = doc["rows"]
    assert [(r["task_key"], r["variant_key"]) for r in rows] == [
        (t, v) for t in ("circle", "v") for v in ("closed", "clipped", "qp", "priority", "timescaled")]
    report = (out / "report.md").read_text()
    for r in rows:
        assert r["error"] is None, r
        res = SimulationResult.load(out / f"{r['run']}.npz")
        traj = CircleTrajectory() if r["task_key"] == "circle" else VTrajectory()
        exact = circle_distance if r["task_key"] == "circle" else v_distance
        assert r["max_position_error_m"] == pytest.approx(res.position_error.max(), rel=1e-12)
        assert r["rms_position_error_m"] == pytest.approx(np.sqrt(np.mean(res.position_error**2)), rel=1e-12)
        assert r["max_path_distance_m"] == pytest.approx(exact(res.r, res.r[0], traj).max(), abs=1e-9)
        assert r["min_w_arm_ratio"] == pytest.approx(res.w_arm.min() / res.w_arm[0], rel=1e-12)
        assert r["max_abs_theta_dot_rad_s"] == pytest.approx(np.abs(res.qdot[:, 2:]).max(), rel=1e-12)
        viol = max(np.abs(res.qdot[:, :2]).max() - WHEEL_VMAX, np.abs(res.qdot[:, 2:]).max() - JOINT_VMAX, 0.0)
        assert r["max_bound_violation_rad_s"] == pytest.approx(viol, abs=1e-15)
        if r["variant_key"] != "closed":
            assert viol <= 1e-9
        if r["variant_key"] == "timescaled":
            # on the path to within the distance the table states, finished, with a lag
            tau = res.extra["progress_tau"]
            assert r["path_completed"] and tau[-1] >= traj.duration - 1e-9 > tau[-2]
            assert r["lag_at_nominal_end_s"] > 0 and r["extra_time_s"] > 0
            assert exact(res.r, res.r[0], traj).max() <= r["max_path_distance_m"] + 1e-9
            assert r["max_path_distance_m"] <= r["max_position_error_m"] + 1e-9  # r_d(tau) is on the path
        else:
            assert r["lag_at_nominal_end_s"] is None
        assert r["run"] not in report  # the report is the table, not file names
    # the unconstrained closed form really breaks the limits (the experiment is not vacuous)
    assert max(r["max_bound_violation_rad_s"] for r in rows if r["variant_key"] == "closed") > 0.1
    assert "Acceptance criteria" in report and "Scheme 2" in report and "MODEL" not in report
    assert {c["criterion"].split(":")[0] for c in doc["acceptance"]} >= {"tracking-first", "time-scaled"}


@pytest.mark.slow
def test_damper_sweep_small_grid(tmp_path) -> None:
    sweep = run_damper_sweep(tmp_path, floors=(0.0, 0.5), gains=(1.0,), dt=0.1, workers=2, figures=True)
    rows = sweep.rows
    assert [(r["floor"], r["variant_key"]) for r in rows] == [
        (0.0, "priority"), (0.5, "priority"), (None, "priority_no_damper"), (None, "clipped"), (None, "qp")]
    for r in rows:
        assert r["error"] is None and r["max_bound_violation_rad_s"] <= 1e-9
        res = SimulationResult.load(tmp_path / f"{r['run']}.npz")
        damper = res.params["law"]["damper"] if "law" in res.params else None
        if r["floor"] is not None:
            assert damper == {"floor": r["floor"], "gain": r["gain_1_s"]}
    by = {r["floor"]: r for r in rows if r["variant_key"] == "priority"}
    assert by[0.5]["min_w_arm_ratio"] >= 0.49  # the damper's floor, up to the discrete step
    assert (tmp_path / "damper_tradeoff.png").is_file() and "floor" in (tmp_path / "damper_sweep.md").read_text()


@pytest.mark.slow
def test_tolerance_sweep_small_grid(tmp_path) -> None:
    """Scheme 1 circle at dt = 0.1 s: the kappa runs, the damper rows (the shipped Scheme-1
    tracking-first QP has none), the reference; ratios from the recorded errors."""
    sweep = run_tolerance_sweep(tmp_path, tasks=["circle"], schemes=["scheme1"], kappas=(0.0, 0.1), dt=0.1,
                                workers=2)
    rows = sweep.rows
    assert [(r["variant_key"], r["kappa"], r["damper"]) for r in rows] == [
        ("priority", 0.0, False), ("priority", 0.1, False), ("damped", 0.1, True), ("damped", None, True),
        ("qp", None, False)]
    ref = rows[-1]["max_position_error_m"]
    for r in rows:
        assert r["error"] is None and r["max_bound_violation_rad_s"] <= 1e-9
        res = SimulationResult.load(tmp_path / f"{r['run']}.npz")
        assert r["error_ratio_to_weighted"] == pytest.approx(res.position_error.max() / ref, rel=1e-12)
        qp = res.params["formulation"]["tables"].get("qp", {})
        if r["variant_key"] == "priority":
            assert qp == {"objective": "tracking_first", "tracking_tolerance": r["kappa"]}
        assert ("damper" in res.params["formulation"]["tables"]) == r["damper"]
    assert "kappa" in (tmp_path / "tolerance_sweep.md").read_text()
    with pytest.raises(ConfigError) as err:
        run_tolerance_sweep(tmp_path / "never", kappas=(-0.1,))
    assert err.value.name == "kappas" and not (tmp_path / "never").exists()


@pytest.mark.parametrize("kw, name", [({"tasks": ["square"]}, "tasks"), ({"schemes": []}, "schemes"),
                                      ({"variants": ["qp", "qp"]}, "variants"), ({"dt": 0.0}, "dt"),
                                      ({"dt": float("nan")}, "dt"), ({"workers": 0}, "workers"),
                                      ({"solver": "nosuch"}, None)])
def test_bad_input_before_any_output(tmp_path, kw, name) -> None:
    out = tmp_path / "never"
    with pytest.raises(ConfigError) as err:
        run_constrained_experiment(out, **kw)
    if name:
        assert err.value.name == name
    assert not out.exists()


@pytest.mark.parametrize("kw, name", [({"floors": (1.0,)}, "floors"), ({"gains": (0.0,)}, "gains"),
                                      ({"floors": ()}, "floors"), ({"gains": (float("inf"),)}, "gains")])
def test_damper_sweep_bad_grid(tmp_path, kw, name) -> None:
    with pytest.raises(ConfigError) as err:
        run_damper_sweep(tmp_path / "never", **kw)
    assert err.value.name == name and not (tmp_path / "never").exists()


def test_cli_sweep_rejects_variants(tmp_path, capsys) -> None:
    assert main(["qp-experiment", "--damper-sweep", "--variants", "qp", "--out", str(tmp_path / "x")]) == 2
    assert "--variants" in capsys.readouterr().err
    assert main(["qp-experiment", "--damper-sweep", "--tolerance-sweep", "--out", str(tmp_path / "y")]) == 2
    assert "not both" in capsys.readouterr().err and not (tmp_path / "y").exists()


@pytest.mark.slow
def test_full_experiment_at_the_default_step(tmp_path) -> None:
    """All 20 runs at dt = 0.01 s: every limited run keeps its bounds, every run completes."""
    exp = run_constrained_experiment(tmp_path, figures=False, variants=[v for v in VARIANTS if v != "plan"])
    assert len(exp.rows) == 20
    for r in exp.rows:
        assert r["error"] is None and r["complete"]
        if r["variant_key"] != "closed":
            assert r["max_bound_violation_rad_s"] <= 1e-9
        if r["variant_key"] == "timescaled":
            assert r["path_completed"] and r["lag_at_nominal_end_s"] is not None


def test_output_dir_check_is_safe_for_concurrent_writers(tmp_path) -> None:
    """The experiment's workers save into one folder at once; its writability check must not race."""
    from concurrent.futures import ThreadPoolExecutor

    from wdcmm_qp.infra.files import ensure_out_dir

    with ThreadPoolExecutor(8) as pool:
        assert all(p == tmp_path for p in pool.map(lambda _: ensure_out_dir(tmp_path), range(400)))
    assert list(tmp_path.iterdir()) == []
