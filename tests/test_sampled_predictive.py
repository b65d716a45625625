"""The predictive law in the sampled loop (through :class:`wdcmm_qp.PredictiveController`): replans on
its own period, its plan's controls held between replans at the control rate, on both plants."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.config import make_run_config

needs_mujoco = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None,
                                  reason="the physics extra (mujoco) is not installed")
#: A slow circle of 2 s from rest: the box is not saturated, the plan is smooth.
SHORT = {"duration": 2.0, "radius": 0.02}


def test_held_on_the_kinematic_plant_equals_the_simulators_predictive_run() -> None:
    cfg = make_run_config("wmsdm", "wdcmm_mpc_limits", "circle", task_params=SHORT)
    cont = w.simulate(cfg)  # the simulator's own run: each command held over dt = 0.01 s, RK4
    held = w.simulate(cfg, control_dt=0.01)  # the sampled loop, the plant integrated exactly
    assert held.complete and len(held.t) == len(cont.t) == 201
    assert held.params["law"]["per_step_api"] == "PredictiveController"
    assert held.events["replans"] == cont.events["replans"] == 41 and held.events["fallback_qp"] == 0
    assert np.abs(held.r - cont.r).max() < 1e-9  # RK4 against the exact plant (measured 1.7e-12 m)
    assert np.abs(held.qdot - cont.qdot).max() < 1e-5  # the SQP's tolerance is 1e-6 rad/s (measured 3.4e-7)


def test_a_replan_period_of_several_control_steps_holds_the_plan_between_replans() -> None:
    cfg = make_run_config("wmsdm", "wdcmm_mpc_limits", "circle", task_params=SHORT)
    res = w.simulate(cfg, control_dt=0.005)
    changed = np.nonzero(np.abs(np.diff(res.qdot, axis=0)).max(axis=1) > 0)[0] + 1
    assert changed.size > 0 and np.all(changed % 10 == 0)  # a new control every 0.05 s = 10 control steps
    assert res.extra["replanned"].sum() == 41 and np.all(np.nonzero(res.extra["replanned"])[0] % 10 == 0)
    lb, ub = np.r_[-4.0, -4.0, [-0.3] * 6], np.r_[4.0, 4.0, [0.3] * 6]
    assert np.all(res.qdot >= lb) and np.all(res.qdot <= ub)


@needs_mujoco
def test_short_predictive_run_on_mujoco() -> None:
    cfg = make_run_config("wmsdm", "wdcmm_mpc_limits", "circle", task_params=SHORT)
    res = w.simulate(cfg, plant="mujoco")
    assert res.complete and len(res.t) == 201 and res.events["fallback_qp"] == 0
    assert res.position_error.max() < 2e-3  # measured 6.7e-4 m
    jump = np.abs(np.diff(res.qdot, axis=0)).max()
    assert jump == pytest.approx(max(res.events["max_command_jump_wheel_rad_s"],
                                     res.events["max_command_jump_arm_rad_s"]), rel=1e-12)
    assert jump < 0.5  # measured 0.25 rad/s (a wheel, at the start from rest)
    assert res.params["plant"]["name"] == "mujoco"


def test_the_physics_experiment_runs_the_predictive_law_by_default() -> None:
    from wdcmm_qp.experiments.physics import default_laws

    assert default_laws() == ["wdcmm", "wdcmm_qp_limits", "wdcmm_qp_timescaled_limits", "wdcmm_mpc_limits"]


@needs_mujoco
@pytest.mark.slow
@pytest.mark.parametrize("task", ["circle", "v"])
def test_predictive_law_acceptance_on_mujoco(task: str) -> None:
    """The paper's limits on the default plant: max error <= 2e-3 m, no command jump above 0.5 rad/s
    between two 10 ms control steps after the first (measured: circle 1.3e-4 m, 0.032 rad/s; V 4.0e-4 m,
    0.18 rad/s)."""
    res = w.simulate(make_run_config("wmsdm", "wdcmm_mpc_limits", task), plant="mujoco")
    assert res.complete and res.events["fallback_qp"] == 0 and res.events["fallback_plan"] == 0
    assert res.position_error.max() <= 2e-3
    assert np.abs(np.diff(res.qdot, axis=0)).max() <= 0.5  # every step, the first included
