"""Batched closed-form runs and compiled sweeps: the same results as the unbatched path
(<= 1e-10 rad on every array the metrics are computed from) and the same sweep table."""

from __future__ import annotations

import numpy as np
import pytest
from fault_tasks import BrokenCircle

from wdcmm_qp import CircleTask, SimulationError, simulate
from wdcmm_qp.batch import simulate_batch
from wdcmm_qp.sweep import run_sweep

ARRAYS = ("t", "q", "pose", "qdot", "r", "r_d", "w", "w_arm")
CELLS = [(0.0, 0.0), (6.0, 0.0), (6.0, 1e-5), (3.0, 0.01), (11.0, 1.0), (0.0, 0.3)]


@pytest.mark.parametrize("formulation", ["wdcmm", "gradient_projection"])
def test_batch_equals_unbatched_uncompiled_runs(robot, kin, formulation):
    from wdcmm_qp import load_formulation

    task = CircleTask(duration=4.0)
    form = load_formulation(formulation)
    batch = simulate_batch(robot, form, task, CELLS, dt=0.01)
    assert len(batch) == len(CELLS)
    for (nu, eta), res in zip(CELLS, batch, strict=True):
        ref = simulate(robot, form.with_params(nu=nu, eta=eta), task, dt=0.01, kinematics=kin, compiled=False)
        for k in ARRAYS:
            assert float(np.max(np.abs(getattr(res, k) - getattr(ref, k)))) <= 1e-10, (nu, eta, k)
        assert res.params == {**ref.params, "kernel": res.params["kernel"]}
        m, mr = res.metrics, ref.metrics
        assert {k for k in m if not k.endswith("_us")} == {k for k in mr if not k.endswith("_us")}


def test_batch_returns_the_error_of_a_cell_that_stops(robot, kin):
    from wdcmm_qp import load_formulation

    task = BrokenCircle(duration=2.0)
    cells = [(6.0, 0.01), (1.0, 0.0)]
    res = simulate_batch(robot, "wdcmm", task, cells, dt=0.01)
    for (nu, eta), r in zip(cells, res, strict=True):
        with pytest.raises(SimulationError) as ei:
            simulate(robot, load_formulation("wdcmm").with_params(nu=nu, eta=eta), task, dt=0.01, kinematics=kin,
                     compiled=False)
        assert isinstance(r, SimulationError) and r.step == ei.value.step
        assert len(r.result.t) == len(ei.value.result.t) and "error" in r.result.events
        assert float(np.max(np.abs(r.result.q - ei.value.result.q))) <= 1e-10


def test_compiled_sweep_gives_the_same_table(tmp_path):
    kw = dict(task="circle", formulation="wdcmm", nu="0,6,11", eta="0,1e-3,1", task_params={"duration": 3.0},
              progress=False, plots=False, workers=2)
    a = run_sweep(out=tmp_path / "a", compiled=True, **kw)
    b = run_sweep(out=tmp_path / "b", **kw, compiled=False)
    assert len(a) == len(b) == 9 and not a.failed and not b.failed
    ta, tb = a.without_timing(), b.without_timing()
    assert ta.columns == tb.columns
    for ra, rb in zip(ta.rows, tb.rows, strict=True):
        for col in ta.columns:
            va, vb = ra.get(col), rb.get(col)
            if isinstance(va, float) and isinstance(vb, float):
                assert va == pytest.approx(vb, rel=1e-9, abs=1e-10), col
            else:
                assert va == vb, col
