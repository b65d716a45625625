"""End-to-end: the limits experiment (QP vs clipping) runs and its table is consistent with its runs."""

from __future__ import annotations

import json

import numpy as np

from wdcmm_qp.cli import main
from wdcmm_qp.experiments.limits_experiment import JOINT_VMAX, WHEEL_VMAX
from wdcmm_qp.result import SimulationResult


def test_qp_experiment_command(tmp_path) -> None:
    out = tmp_path / "qpx"
    assert main(["qp-experiment", "--out", str(out), "--dt", "0.05", "--no-figures"]) == 0
    doc = json.loads((out / "experiment.json").read_text())
    rows = doc["rows"]
    assert len(rows) == 10
    for r in rows:
        assert r["error"] is None, r
        res = SimulationResult.load(out / f"{r['formulation']}.npz")
        assert np.isclose(r["max_position_error_m"], res.position_error.max())
        if r["variant"] != "closed form (no limits)":
            assert r["speed_violation_rad_s"] <= 1e-9
            assert np.max(np.abs(res.qdot[:, 2:])) <= JOINT_VMAX + 1e-9
            assert np.max(np.abs(res.qdot[:, :2])) <= WHEEL_VMAX + 1e-9
        if "accel" in r["formulation"]:
            assert r["accel_violation_rad_s"] <= 1e-9
    # the unconstrained reference really exceeds the limits (the experiment is not vacuous)
    assert max(r["speed_violation_rad_s"] for r in rows if r["variant"] == "closed form (no limits)") > 0.1
    assert "Scheme 1" in (out / "report.md").read_text()
