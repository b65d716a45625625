"""Every shipped formulation runs with ``compiled=True`` (the default) and equals its Python run."""

from __future__ import annotations

import numpy as np
import pytest

from wdcmm_qp import CircleTask, ConfigError, load_formulation, simulate
from wdcmm_qp.formulation import ACCELERATION_LAWS, available_formulations
from wdcmm_qp.qp import qp_objective
from wdcmm_qp.qp.priority import MU_TRACK
from wdcmm_qp.run_engines import COMPILED_ENV, ENGINES, default_compiled, pick

ARRAYS = ("q", "pose", "qdot", "r", "r_d", "w", "w_arm")
VELOCITY = [n for n in available_formulations() if load_formulation(n).law not in ACCELERATION_LAWS]
#: Time-scaled formulations: each step agrees with the Python law's to 1e-9 at the same state
#: (tests/test_kernel_ts.py), but the progress stage's Hessian is MU_LP M, so its solution moves by
#: up to eps / (MU_LP lambda_min(M)) (~1e-8 for Scheme 1) when the state moves by rounding, which the
#: closed loop does (eq. (4) is formed from G r' + n, not the SVD law's operations); over 1 s that
#: gives up to 1.7e-9 relative (measured, scheme1_qp_timescaled_limits), so the arrays and the float
#: events are compared at 1e-8.
SCALED_TOL = 1e-8


@pytest.mark.parametrize("name", VELOCITY)
def test_every_formulation_runs_compiled_as_in_python(robot, kin, name):
    """1 s of the circle at the 8 s circle's speed (radius / 8): the compiled run (an engine, or the
    Python loop where none applies, which then says why) against ``compiled=False``; arrays to 1e-9
    relative to their size (measured: <= 2.6e-10, wdcmm_qp_accel, whose bound binds), the same events."""
    task = CircleTask(duration=1.0, radius=CircleTask().radius / 8)
    try:
        b = simulate(robot, name, task, kinematics=kin, compiled=False)
    except ConfigError as exc:  # a formulation for other robots (e.g. URDF limits): refused the same way
        with pytest.raises(ConfigError) as ei:
            simulate(robot, name, task, kinematics=kin)
        assert str(ei.value) == str(exc)
        return
    a = simulate(robot, name, task, kinematics=kin)  # the default: compiled
    if load_formulation(name).law != "mpc":  # the predictive law runs its own kernel either way
        assert "kernel" in a.params and "kernel" not in b.params
        engine, why = pick(load_formulation(name), "rk4", law_given=False)
        if engine is None:  # the Python loop, and why
            assert a.params["kernel"] == {"fallback": why}
        else:
            assert a.params["kernel"]["compiled"]
    assert np.array_equal(a.t, b.t)
    scaled = qp_objective(load_formulation(name)) == "time_scaled" if load_formulation(name).law == "qp" else False
    tol = SCALED_TOL if scaled else 1e-9
    if load_formulation(name).tables.get("qp", {}).get("objective") == "tracking_first":
        # the tracking stage's Hessian J^T J + mu I fixes its point only to eps / mu where more
        # coordinates are free than J has rows (tests/test_kernel_priority.py: per step within
        # eps cond(H1_FF)); measured 7.0e-8 (scheme1_qp_priority_limits), and two Python runs
        # that differ only in DAQP's primal_tol differ by 4.3e-8 there
        tol = max(tol, float(np.finfo(float).eps) / MU_TRACK)
    for k in ARRAYS:
        x, y = getattr(a, k), getattr(b, k)
        assert float(np.max(np.abs(x - y))) <= tol * max(1.0, float(np.max(np.abs(y)))), k
    timing = ("replan_ms_median", "replan_ms_p99", "replan_ms_max")  # the predictive law's wall times
    ea = {k: v for k, v in a.events.items() if k not in timing}
    eb = {k: v for k, v in b.events.items() if k not in timing}
    if scaled:  # the lag and the extra time are floats of tau (the arrays' tolerance); the rest exact
        assert ea.keys() == eb.keys()
        for k, v in eb.items():
            if isinstance(v, float):
                assert ea[k] == pytest.approx(v, rel=SCALED_TOL, abs=SCALED_TOL), k
            else:
                assert ea[k] == v, k
    else:
        assert ea == eb


def test_engines_cover_the_fast_paths():
    names = {e.name for e in ENGINES}
    assert names == {"closed_form_rk4", "closed_form_adaptive", "qp_time_scaled", "tracking_first_rk4", "qpd_rk4",
                     "qp_rk4"}
    base = load_formulation("wdcmm_qp_limits")
    damped = base.with_params(name="weighted_damper", tables={**base.tables, "damper": {"floor": 0.5, "gain": 1.0}})
    assert pick(damped, "rk4", law_given=False)[0].name == "qpd_rk4"
    assert pick(damped, "RK45", law_given=False)[0] is None
    assert pick(load_formulation("wdcmm_qp_priority_limits"), "rk4", law_given=False)[0].name == "tracking_first_rk4"
    assert pick(load_formulation("scheme1_qp_priority_accel"), "rk4", law_given=False)[0].name == "tracking_first_rk4"
    assert pick(load_formulation("wdcmm_qp_priority_limits"), "RK45", law_given=False)[0] is None
    assert pick(load_formulation("wdcmm"), "rk4", law_given=False)[0].name == "closed_form_rk4"
    assert pick(load_formulation("wdcmm"), "RK45", law_given=False)[0].name == "closed_form_adaptive"
    assert pick(load_formulation("wdcmm_qp_limits"), "rk4", law_given=False)[0].name == "qp_rk4"
    assert pick(load_formulation("wdcmm_clipped"), "rk4", law_given=False)[0].name == "qp_rk4"
    for name in ("wdcmm_qp_timescaled_limits", "scheme1_qp_timescaled_limits"):
        assert pick(load_formulation(name), "rk4", law_given=False)[0].name == "qp_time_scaled"
    assert pick(load_formulation("wdcmm"), "rk4", law_given=True)[0] is None


def test_default_compiled_reads_the_environment(monkeypatch):
    monkeypatch.delenv(COMPILED_ENV, raising=False)
    assert default_compiled(None) and not default_compiled(False) and default_compiled(True)
    monkeypatch.setenv(COMPILED_ENV, "0")
    assert not default_compiled(None) and default_compiled(True)
