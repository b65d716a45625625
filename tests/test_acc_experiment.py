"""``wdcmm-qp acc-experiment`` end to end (a coarse step, two variants), and its bad input."""

from __future__ import annotations

import json

import numpy as np

from wdcmm_qp.cli import main
from wdcmm_qp.experiments.acceleration.runs import accelerations
from wdcmm_qp.result import SimulationResult


def test_command_end_to_end(tmp_path, capsys):
    out = tmp_path / "acc"
    code = main(["acc-experiment", "--out", str(out), "--tasks", "circle", "--variants", "vel,acc_qp_limits",
                 "--dt", "0.05", "--workers", "1"])
    assert code == 0
    captured = capsys.readouterr()
    text = captured.out
    assert "acc-experiment:" in captured.err and "2/2" in captured.err  # the progress bar, on stderr
    assert "| circle | acceleration level, QP, limits |" in text and "K_p = 400 1/s^2" in text
    doc = json.loads((out / "experiment.json").read_text())
    rows = {r["variant"]: r for r in doc["rows"]}
    assert set(rows) == {"vel", "acc_qp_limits"} and all(r["error"] is None for r in rows.values())
    lim = rows["acc_qp_limits"]
    assert lim["speed_violation_rad_s"] <= 1e-9 and lim["accel_violation_rad_s2"] <= 1e-9
    assert (out / "acc_circle.png").is_file() and (out / "report.md").is_file()
    # the table's numbers are the saved run's
    res = SimulationResult.load(out / "circle_acc_wdcmm_qp_limits.npz")
    assert np.abs(res.extra["qddot"][:, 2:]).max() == lim["max_abs_theta_ddot_rad_s2"]
    vel = SimulationResult.load(out / "circle_wdcmm.npz")
    qdd, jump = accelerations(vel)
    assert jump == np.abs(vel.qdot[0]).max() > 0 and qdd.shape == vel.qdot.shape


def test_bad_selection_is_refused_before_any_run(tmp_path, capsys):
    out = tmp_path / "acc"
    assert main(["acc-experiment", "--out", str(out), "--tasks", "square"]) == 2
    assert "tasks must be distinct names" in capsys.readouterr().err
    assert main(["acc-experiment", "--out", str(out), "--variants", "acc", "--solver", "nope"]) == 2
    assert not out.exists()


def test_simulate_command_runs_acceleration_formulations(tmp_path, capsys):
    code = main(["simulate", "--formulation", "acc_wdcmm_qp_limits", "--task-param", "duration=3", "--out",
                 str(tmp_path), "--name", "run"])
    assert code == 0
    m = json.loads(capsys.readouterr().out.split("\nwrote")[0])
    assert m["max_abs_theta_ddot_rad_s2"] <= 1.0 + 1e-9 and m["solver_failures"] == 0
    res = SimulationResult.load(tmp_path / "run.npz")
    assert res.extra["qddot"].shape == res.qdot.shape and res.params["level"] == "acceleration"
    assert main(["simulate", "--formulation", "acc_wdcmm", "--compiled", "--no-compiled", "--out", str(tmp_path)]) == 2
