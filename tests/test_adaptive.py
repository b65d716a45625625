"""``simulate_adaptive``: scipy's adaptive methods on the compiled closed-form rate record the
arrays of ``simulate(..., integrator="RK45")`` to within the integrator's tolerance, with the same
parameters; where the kernel cannot answer the run is the Python path's own."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fault_tasks import BrokenCircle, parallel_wheels_task

from wdcmm_qp import CircleTask, ConfigError, SimulationError, simulate
from wdcmm_qp.adaptive import applies
from wdcmm_qp.paper.readings import get_reading
from wdcmm_qp.simulator import simulate_adaptive
from wdcmm_qp.trajectories import VTrajectory

ARRAYS = ("q", "pose", "qdot", "r", "r_d", "w", "w_arm")
RTOL, ATOL = 1e-6, 1e-9  # the reading behind-cw-rk45's


def assert_within_tolerance(a, b, rtol=RTOL, atol=ATOL):
    """Every recorded array of ``a`` within atol + rtol |b| of ``b``'s, on the same time grid."""
    assert np.array_equal(a.t, b.t)
    for k in ARRAYS:
        x, y = getattr(a, k), getattr(b, k)
        assert x.shape == y.shape, k
        excess = np.abs(x - y) - (atol + rtol * np.abs(y))
        assert float(excess.max()) <= 0.0, f"{k}: max |diff| {np.max(np.abs(x - y)):.3g}"
    assert a.compute_time.shape == b.compute_time.shape and np.all(a.compute_time > 0)
    assert a.extra.keys() == b.extra.keys() and a.events == b.events
    assert {k: v for k, v in a.params.items() if k != "kernel"} == b.params


@pytest.mark.parametrize("formulation", ["scheme1", "wdcmm", "mvn", "gradient_projection"])
def test_circle_as_the_python_path(robot, kin, formulation):
    task = CircleTask(duration=6.0)
    opts = {"integrator": "RK45", "rtol": RTOL, "atol": ATOL}
    res = simulate_adaptive(robot, formulation, task, kinematics=kin, **opts)
    assert res.params["kernel"]["compiled"] and "fallback" not in res.params["kernel"]
    assert_within_tolerance(res, simulate(robot, formulation, task, kinematics=kin, compiled=False, **opts))


@pytest.mark.parametrize("duration", [4.0, 4.1])  # the corner on a grid point / inside a step
def test_v_restarted_at_its_corner(robot, kin, duration):
    v = VTrajectory(timing="corners", duration=duration, length=0.7)
    assert v.breakpoints
    opts = {"integrator": "RK45", "rtol": RTOL, "atol": ATOL, "dt": 0.02}
    assert_within_tolerance(simulate_adaptive(robot, "wdcmm", v, kinematics=kin, **opts),
                            simulate(robot, "wdcmm", v, kinematics=kin, compiled=False, **opts))


def test_other_method_and_tight_tolerances(robot, kin):
    task = CircleTask(duration=3.0)
    opts = {"integrator": "DOP853", "rtol": 1e-10, "atol": 1e-12}
    assert_within_tolerance(simulate_adaptive(robot, "wdcmm", task, kinematics=kin, **opts),
                            simulate(robot, "wdcmm", task, kinematics=kin, compiled=False, **opts), rtol=1e-10,
                            atol=1e-12)


@pytest.mark.slow
def test_the_rk45_reading_circle_scheme1(robot, kin):
    rd = get_reading("behind-cw-rk45")
    opts = rd.simulate_options()
    assert_within_tolerance(simulate_adaptive(robot, "scheme1", rd.trajectory("circle"), kinematics=kin, **opts),
                            simulate(robot, "scheme1", rd.trajectory("circle"), kinematics=kin, compiled=False, **opts))


def _flagged_past(x_c: float):
    """A law kernel whose degenerate-state flag is also raised once the platform's -x_C exceeds ``x_c``."""
    import casadi as ca

    from wdcmm_qp.kernels import functions

    real = functions.law_kernel

    def fake(robot, free, *, cache=None):
        k = real(robot, free, cache=cache)
        f = k.function
        p, ref, prm = (ca.MX.sym(n, f.nnz_in(i)) for i, n in enumerate(("p", "ref", "prm")))
        out = f(p, ref, prm)
        flag = ca.fmax(out[-1], ca.if_else(-p[0] > x_c, 1.0, 0.0))
        g = ca.Function("flagged", [p, ref, prm], [ca.vertcat(out[:-1], flag)])
        return dataclasses.replace(k, function=g)
    return fake


@pytest.mark.parametrize("x_c", [-1.0, 0.02], ids=["at-start", "mid-run"])
def test_degenerate_flag_gives_the_python_paths_run(robot, kin, monkeypatch, x_c):
    from wdcmm_qp.kernels import functions

    monkeypatch.setattr(functions, "law_kernel", _flagged_past(x_c))
    task = CircleTask(duration=2.0)
    res = simulate_adaptive(robot, "wdcmm", task, kinematics=kin, integrator="RK45")
    assert "degenerate" in res.params["kernel"]["fallback"]
    ref = simulate(robot, "wdcmm", task, kinematics=kin, integrator="RK45", compiled=False)
    assert ref.pose[0, 0] == 0.0 and ref.pose[:, 0].min() < -0.02  # the flag is raised during the run
    for k in ("t", *ARRAYS):
        assert np.array_equal(getattr(res, k), getattr(ref, k)), k
    assert {k: v for k, v in res.params.items() if k != "kernel"} == ref.params


@pytest.mark.slow
def test_degenerate_start_as_the_python_path(robot, kin):
    # theta_1 where the two wheel columns of J are parallel (as in test_kernel_run): the kernel flags
    # it, and the Python path's RK45 stops there; the same error either way
    task = parallel_wheels_task(kin)
    errs = []
    for run in (simulate_adaptive, simulate):
        with pytest.raises(SimulationError) as ei:
            run(robot, "wdcmm", task, kinematics=kin, integrator="RK45")
        errs.append(ei.value)
    assert str(errs[0]) == str(errs[1]) and np.array_equal(errs[0].result.q, errs[1].result.q)


def test_non_finite_stops_as_the_python_path(robot, kin):
    task = BrokenCircle(duration=3.0)
    errs = []
    for run in (simulate_adaptive, simulate):
        with pytest.raises(SimulationError) as ei:
            run(robot, "wdcmm", task, kinematics=kin, integrator="RK45")
        errs.append(ei.value)
    a, b = errs
    assert a.step == b.step and str(a) == str(b)
    assert np.array_equal(a.result.q, b.result.q)


@pytest.mark.parametrize("formulation, integrator", [("wdcmm", "rk4"), ("wdcmm_qp", "RK45")])
def test_what_it_does_not_run(robot, formulation, integrator):
    with pytest.raises(ConfigError) as ei:
        simulate_adaptive(robot, formulation, CircleTask(duration=0.1), integrator=integrator)
    assert ei.value.name == "integrator"
    assert applies("wdcmm", "RK45") and not applies("wdcmm", "rk4") and not applies("qp", "RK45")
