"""The acceleration-level QPs as benchmark problem sets: generated from the run, references equal to
what the law integrated, and the worker rebuilds the same QPs."""

from __future__ import annotations

import numpy as np
import pytest

from wdcmm_qp.acc_simulation import simulate_acceleration
from wdcmm_qp.bench import problem_sets as psm
from wdcmm_qp.bench.runner import BenchConfig, record_key, run_benchmark

STRIDE = 300  # circle: 11 problems


@pytest.fixture(scope="module")
def acc_set(robot):
    return psm.generate(psm.SETS["circle_acc_s2_limits"], stride=STRIDE, robot=robot, variant="test")


def test_set_metadata(acc_set):
    ps = acc_set
    assert ps.meta["level"] == "acceleration" and ps.constrained and len(ps) == 11
    assert ps.meta["gains"] == {"kp": 400.0, "kv": 40.0, "kn": 10.0}
    assert np.max(ps.arrays["ref_viol"]) <= 1e-12 and np.sum(ps.arrays["n_active"]) > 0
    assert psm.checksum(ps.arrays) == ps.checksum


@pytest.mark.slow
def test_references_are_what_the_law_integrated(acc_set, robot, kin):
    ps = acc_set
    res = simulate_acceleration(robot, "acc_wdcmm_qp_limits", kinematics=kin)
    qdd = res.extra["qddot"][::STRIDE]
    np.testing.assert_allclose(ps.arrays["x_ref"], qdd, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(ps.arrays["qdot_prev"], res.qdot[::STRIDE])


def test_benchmark_runs_the_acceleration_sets(tmp_path, acc_set):
    psm.save_set(acc_set, psm.set_path(tmp_path, acc_set.name, f"full-s{STRIDE}"))
    cfg = BenchConfig(out=tmp_path, sets=["circle_acc_s2_limits"], stride=STRIDE, solvers=["daqp"], kinematics=False,
                      progress=False, report=True, timeout=120)
    data = run_benchmark(cfg, log=lambda s: None)
    for form in ("textbook", "deviation"):
        rec = data["records"][record_key("daqp", "default", False, "circle_acc_s2_limits", f"full-s{STRIDE}", form)]
        assert rec["status"] == "ok", rec
        assert rec["n_problems"] == 11 and rec["err_max"] <= 1e-9 and rec["bound_violation_max"] <= 1e-9
        assert rec["rebuild_max_abs_diff"] <= 1e-12
        assert rec["success_rate_certified"] == 1.0 and rec["accepted_bound_violation_max"] <= 1e-9


@pytest.mark.slow
def test_unconstrained_set_with_the_closed_form_baseline(tmp_path, robot):
    ps = psm.generate(psm.SETS["circle_acc_s2"], stride=STRIDE, robot=robot, variant="test")
    assert not ps.constrained and ps.meta["reference"] == {"acc-closed-form": 11}
    psm.save_set(ps, psm.set_path(tmp_path, ps.name, f"full-s{STRIDE}"))
    cfg = BenchConfig(out=tmp_path, sets=["circle_acc_s2"], stride=STRIDE, solvers=["daqp", "closed_form_pinv",
                      "closed_form_cholesky"], kinematics=False, progress=False, report=True, timeout=120)
    data = run_benchmark(cfg, log=lambda s: None)
    for solver in ("daqp", "closed_form_pinv", "closed_form_cholesky"):
        form = "textbook" if solver == "daqp" else "closed_form"
        rec = data["records"][record_key(solver, "default", False, "circle_acc_s2", f"full-s{STRIDE}", form)]
        assert rec["status"] == "ok" and rec["err_max"] <= 1e-9, (solver, rec)
