"""``simulate(..., compiled=True)``: the whole RK4 trajectory in generated C records the same
arrays as the Python loop (to <= 1e-10 rad / m), stops the same way, and falls back when needed."""

from __future__ import annotations

import numpy as np
import pytest
from fault_tasks import BrokenCircle, parallel_wheels_task

from wdcmm_qp import CircleTask, SimulationError, VTask, simulate
from wdcmm_qp.errors import NonFiniteMetrics
from wdcmm_qp.kernels import cache as kc
from wdcmm_qp.trajectories import VTrajectory

TOL = 1e-10
ARRAYS = ("q", "pose", "qdot", "r", "r_d", "w", "w_arm")


def assert_same_run(a, b, tol=TOL):
    assert np.array_equal(a.t, b.t)
    for k in ARRAYS:
        x, y = getattr(a, k), getattr(b, k)
        assert x.shape == y.shape, k
        assert float(np.max(np.abs(x - y))) <= tol, f"{k}: {np.max(np.abs(x - y)):.3g}"
    assert a.compute_time.shape == b.compute_time.shape and np.all(a.compute_time > 0)
    assert set(a.extra) == set(b.extra) and set(a.events) == set(b.events)
    assert {k: v for k, v in a.events.items() if k != "error"} == {k: v for k, v in b.events.items() if k != "error"}


def test_paper_circle_scheme2(robot, kin, circle_scheme2):
    task, ref = circle_scheme2
    res = simulate(robot, "wdcmm", task, kinematics=kin, compiled=True)
    assert_same_run(res, ref)
    assert res.params["kernel"]["compiled"]
    m, m_ref = res.metrics, ref.metrics
    assert set(m) == set(m_ref)
    for k, v in m_ref.items():
        if not k.endswith("_us"):  # timings differ
            assert m[k] == pytest.approx(v, rel=1e-9, abs=TOL), k


@pytest.mark.parametrize("formulation", ["scheme1", "mvn", "gradient_projection"])
@pytest.mark.parametrize("task", [CircleTask(duration=8.0), VTask(duration=6.0)], ids=["circle", "v"])
def test_closed_form_laws(robot, kin, formulation, task):
    assert_same_run(simulate(robot, formulation, task, kinematics=kin, compiled=True),
                    simulate(robot, formulation, task, kinematics=kin, compiled=False))


@pytest.mark.parametrize("duration", [4.0, 4.1])  # the corner on a grid point / inside a step
def test_breakpoints(robot, kin, duration):
    v = VTrajectory(timing="corners", duration=duration, length=0.7)
    assert v.breakpoints
    assert_same_run(simulate(robot, "wdcmm", v, dt=0.02, kinematics=kin, compiled=True),
                    simulate(robot, "wdcmm", v, dt=0.02, kinematics=kin, compiled=False))


def test_second_arm(iiwa, iiwa_kin):
    task = CircleTask(theta0=(0.3, 0.6, 0.2, -1.2, 0.1, 0.8, 0.0), phi0=0.0, duration=5.0, radius=0.3)
    assert_same_run(simulate(iiwa, "wdcmm", task, kinematics=iiwa_kin, compiled=True),
                    simulate(iiwa, "wdcmm", task, kinematics=iiwa_kin, compiled=False))


def test_non_unit_dt_and_parameters(robot, kin):
    task = CircleTask(duration=3.0)
    for form in ("wdcmm", "scheme1"):
        from wdcmm_qp import load_formulation

        f = load_formulation(form).with_params(nu=2.5, lambda_p=7.0, Lambda=(0, 0, 1, 2, 1, 0.5, 1, 3))
        assert_same_run(simulate(robot, f, task, dt=0.0137, kinematics=kin, compiled=True),
                        simulate(robot, f, task, dt=0.0137, kinematics=kin, compiled=False))


def test_non_finite_stops_like_the_python_loop(robot, kin):
    task = BrokenCircle(duration=3.0)
    errs = []
    for compiled in (True, False):
        with pytest.raises(SimulationError) as ei:
            simulate(robot, "wdcmm", task, kinematics=kin, compiled=compiled)
        errs.append(ei.value)
    a, b = errs
    assert a.step == b.step and str(a).split(":")[0] == str(b).split(":")[0]
    assert_same_run(a.result, b.result)
    assert "error" in a.result.events


def test_degenerate_start_falls_back_to_the_svd_law(robot, kin):
    # theta_1 where the two wheel columns of J are parallel (see test_kernel_accuracy)
    # from there the SVD law's velocities grow without bound (positions of 1e220 m by t = 0.5 s): both
    # runs end with NonFiniteMetrics, which carries the recorded run
    task = parallel_wheels_task(kin)
    with pytest.raises(NonFiniteMetrics) as fast:
        simulate(robot, "wdcmm", task, kinematics=kin, compiled=True)
    with pytest.raises(NonFiniteMetrics) as slow:
        simulate(robot, "wdcmm", task, kinematics=kin, compiled=False)
    assert "fallback" in fast.value.result.params["kernel"]
    assert_same_run(fast.value.result, slow.value.result, tol=0.0)


def test_without_a_compiler_the_graph_gives_the_same_run(robot, kin, tmp_path, monkeypatch):
    monkeypatch.setattr(kc, "_NOTICES", set())
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("WDCMM_QP_KERNEL_CACHE", str(tmp_path / "cache"))
    task = CircleTask(duration=0.5)
    with pytest.warns(kc.KernelNotice, match="no C compiler"):
        res = simulate(robot, "wdcmm", task, kinematics=kin, compiled=True)
    assert not res.params["kernel"]["compiled"]
    assert_same_run(res, simulate(robot, "wdcmm", task, kinematics=kin, compiled=False))


@pytest.mark.parametrize("kw, fragment", [({"formulation": "wdcmm_qp_priority_limits", "integrator": "RK45"}, "rk4"),
                                          ({"formulation": "wdcmm_qp_limits", "integrator": "RK45"}, "rk4")])
def test_what_has_no_compiled_engine_runs_in_python(robot, kin, kw, fragment):
    """No refusal: the Python loop makes the run, and the run says why."""
    args = {**kw}
    form = args.pop("formulation")
    task = CircleTask(duration=0.1)
    a = simulate(robot, form, task, kinematics=kin, compiled=True, **args)
    assert fragment in a.params["kernel"]["fallback"]
    assert_same_run(a, simulate(robot, form, task, kinematics=kin, compiled=False, **args), tol=0.0)


def test_an_adaptive_integrator_evaluates_the_compiled_rate(robot, kin):
    """``compiled=True`` with RK45 for a closed-form law: scipy's RK45 on the compiled law kernel
    (:mod:`wdcmm_qp.adaptive`), within the integrator's tolerance of the Python path."""
    task = CircleTask(duration=2.0)
    a = simulate(robot, "wdcmm", task, kinematics=kin, compiled=True, integrator="RK45", rtol=1e-9, atol=1e-11)
    b = simulate(robot, "wdcmm", task, kinematics=kin, integrator="RK45", rtol=1e-9, atol=1e-11, compiled=False)
    assert a.params["kernel"]["name"].startswith("wdcmm_law") and "kernel" not in b.params
    assert np.array_equal(a.t, b.t)
    assert float(np.max(np.abs(a.q - b.q))) <= 1e-9  # the same steps to round-off (measured 8.5e-14)
