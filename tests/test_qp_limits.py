"""Constrained QP variants: bounds respected, events counted, bad input rejected."""

from __future__ import annotations

import math

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.errors import ConfigError, SimulationError, SolverError
from wdcmm_qp.qp.backends import available_solvers, is_exact
from wdcmm_qp.qp.limits import parse_limits

EXACT = [s for s in available_solvers() if is_exact(s)]
SOLVER = EXACT[0] if EXACT else None
SHORT = w.CircleTask(duration=10.0)  # a third of the paper's circle, same geometry


@pytest.fixture(scope="module")
def kin() -> w.Kinematics:
    return w.Kinematics(w.load_robot())


def _form(name: str, **limits: object) -> w.Formulation:
    f = w.load_formulation(name)
    tables = dict(f.tables)
    if limits:
        tables["limits"] = {**tables.get("limits", {}), **limits}
    return f.with_params(tables=tables)


@pytest.mark.parametrize("name", ["wdcmm_qp_limits", "scheme1_qp_limits"])
def test_velocity_limits_respected(kin: w.Kinematics, name: str) -> None:
    res = w.simulate("wmsdm", name, SHORT, kinematics=kin, law_options={"solver": SOLVER})
    assert np.max(np.abs(res.qdot[:, 2:])) <= 0.3 + 1e-9
    assert np.max(np.abs(res.qdot[:, :2])) <= 4.0 + 1e-9
    assert res.metrics["max_bound_violation"] <= 1e-9
    # the limits are really active in this run (otherwise the test shows nothing)
    assert np.isclose(np.max(np.abs(res.qdot)), 4.0) or np.isclose(np.max(np.abs(res.qdot[:, 2:])), 0.3)


def test_limits_inactive_equals_unconstrained(kin: w.Kinematics) -> None:
    """Bounds that never bind leave the run equal to the closed form (exactness with limits on)."""
    f = _form("wdcmm_qp", wheel_velocity=100.0, joint_velocity=50.0)
    a = w.simulate("wmsdm", "wdcmm", SHORT, kinematics=kin)
    b = w.simulate("wmsdm", f, SHORT, kinematics=kin, law_options={"solver": SOLVER})
    assert np.max(np.abs(a.q - b.q)) <= 1e-8


def test_acceleration_bound_respected(kin: w.Kinematics) -> None:
    res = w.simulate("wmsdm", "wdcmm_qp_accel", SHORT, kinematics=kin, law_options={"solver": SOLVER})
    dt = res.params["dt_s"]
    dq = np.abs(np.diff(res.qdot, axis=0))
    assert np.max(dq) <= 1.0 * dt + 1e-9
    assert np.max(np.abs(res.qdot[0])) <= 1.0 * dt + 1e-12  # starts from rest ("zero")
    assert res.metrics["saltus_rad_s2"] <= 1.0 + 1e-6


def test_joint_position_limits_respected(kin: w.Kinematics) -> None:
    th0 = np.array(SHORT.theta0)
    lower, upper = (th0 - 0.05).tolist(), (th0 + 0.05).tolist()  # a tight window around the start
    f = _form("wdcmm_qp_joint_limits", joint_position={"gain": 5.0, "lower": lower, "upper": upper})
    res = w.simulate("wmsdm", f, SHORT, kinematics=kin, law_options={"solver": SOLVER})
    th = res.q[:, 2:]
    assert np.all(th >= np.array(lower) - 1e-9) and np.all(th <= np.array(upper) + 1e-9)
    free = w.simulate("wmsdm", "wdcmm", SHORT, kinematics=kin)
    assert np.max(np.abs(free.q[:, 2:] - th0)) > 0.05  # unconstrained it leaves the window


def _conflicting(policy: str) -> w.Formulation:
    """A joint window that excludes the start, approached from rest under a tiny acceleration bound:
    the position bounds ask for 0.3 rad/s at once, the acceleration bound allows 0.05 rad/s^2 * dt."""
    th0 = np.array(SHORT.theta0)
    f = _form("wdcmm_qp_accel", acceleration=0.05,
              joint_position={"gain": 5.0, "lower": (th0 + 0.5).tolist(), "upper": (th0 + 1.0).tolist()})
    return f.with_params(tables={**f.tables, "fallback": {"policy": policy}})


def test_infeasible_box_raises_with_problem(kin: w.Kinematics) -> None:
    with pytest.raises(SimulationError) as ei:
        w.simulate("wmsdm", _conflicting("raise"), SHORT, kinematics=kin, law_options={"solver": SOLVER})
    cause = ei.value.__cause__
    assert isinstance(cause, SolverError) and cause.status == "infeasible"
    assert cause.problem is not None and np.any(cause.problem.lb > cause.problem.ub)
    assert ei.value.result is not None and len(ei.value.result.t) == 0


@pytest.mark.parametrize("policy", ["clip", "zero"])
@pytest.mark.parametrize("name", ["qp", "clipped"])
def test_conflicting_limits_never_leave_the_velocity_box(kin: w.Kinematics, policy: str, name: str) -> None:
    """An empty box is an infeasible event under every policy, and what is integrated instead lies in
    the relaxed box: velocity limits held exactly, the acceleration bound kept, the joints driven
    toward their window as fast as it allows."""
    f = _conflicting(policy)
    if name == "clipped":
        f = f.with_params(law="clipped", tables={"limits": f.tables["limits"]})
    opts = {"solver": SOLVER} if name == "qp" else None
    res = w.simulate("wmsdm", f, w.CircleTask(duration=2.0), kinematics=kin, law_options=opts)
    m = res.metrics
    assert m["infeasible_steps"] > 0 and m["complete"]
    assert np.max(np.abs(res.qdot[:, 2:])) <= 0.3 and np.max(np.abs(res.qdot[:, :2])) <= 4.0
    dt = res.params["dt_s"]
    assert np.max(np.abs(np.diff(res.qdot, axis=0))) <= 0.05 * dt * (1 + 1e-12)
    assert np.all(np.diff(res.q[:, 2:], axis=0) >= -1e-15)  # every joint moves toward its window
    assert m["max_bound_violation"] <= 1e-9


def test_fallback_counts_events(kin: w.Kinematics) -> None:
    th0 = np.array(SHORT.theta0)
    f = _form("wdcmm_qp_accel", joint_position={"gain": 5.0, "lower": (th0 - 0.02).tolist(),
                                                  "upper": (th0 + 0.02).tolist()}, acceleration=0.05)
    f = f.with_params(tables={**f.tables, "fallback": {"policy": "clip"}})
    res = w.simulate("wmsdm", f, w.CircleTask(duration=4.0), kinematics=kin, law_options={"solver": SOLVER})
    m = res.metrics
    assert m["complete"]
    assert m["infeasible_steps"] + m["fallbacks"] > 0
    assert m["max_bound_violation"] <= 1e-9


def test_solver_failure_never_integrated(kin: w.Kinematics) -> None:
    """A solver that returns garbage is caught, reported, and not integrated."""
    from wdcmm_qp.qp.backends.base import Backend, QPSolution
    from wdcmm_qp.qp.law import QPLaw

    class Liar(Backend):
        name, exact = "liar", True

        def _solve(self, problem):  # returns a point far outside the box
            return QPSolution(np.full(problem.n, 10.0), True, "solved")

    law = QPLaw(w.load_formulation("wdcmm_qp_limits"), 8, solver=SOLVER)
    law.backend = Liar(8)
    with pytest.raises(SimulationError) as ei:
        w.simulate("wmsdm", "wdcmm_qp_limits", SHORT, kinematics=kin, law=law)
    assert isinstance(ei.value.__cause__, SolverError)
    assert "bound violation" in str(ei.value.__cause__)
    law2 = QPLaw(w.load_formulation("wdcmm_qp_limits"), 8, solver=SOLVER, fallback="zero")
    law2.backend = Liar(8)
    res = w.simulate("wmsdm", "wdcmm_qp_limits", w.CircleTask(duration=1.0), kinematics=kin, law=law2)
    assert res.metrics["fallbacks"] == res.metrics["solver_failures"] > 0
    assert np.max(np.abs(res.qdot)) <= 4.0 + 1e-12


# -- bad input: typed errors before the run starts ------------------------------------------------

@pytest.mark.parametrize("limits, fragment", [
    ({"joint_velocity": [0.3] * 5}, "5 entries"),
    ({"wheel_velocity": math.nan}, "NaN"),
    ({"joint_velocity": -1.0}, "> 0"),
    ({"joint_position": {"gain": 5.0, "lower": [1.0] * 6, "upper": [0.0] * 6}}, "lower"),
    ({"acceleration": [1.0] * 3}, "3 entries"),
    ({"nonsense": 1}, "nonsense"),
])
def test_bad_limits(limits: dict, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        parse_limits(limits, 6, robot=w.load_robot())


def test_unknown_solver_lists_installed() -> None:
    with pytest.raises(ConfigError) as ei:
        w.simulate("wmsdm", "wdcmm_qp", SHORT, law_options={"solver": "gurobi_nope"})
    assert "gurobi_nope" in str(ei.value) and "quadprog" in str(ei.value)


def test_bad_solver_settings_rejected_before_run() -> None:
    with pytest.raises(ConfigError):
        w.simulate("wmsdm", "wdcmm_qp", SHORT, law_options={"solver": "qpsolvers:quadprog",
                                                             "settings": {"no_such_option": 1}})


def test_qp_problem_bounds_checks() -> None:
    from wdcmm_qp.qp.problem import QPProblem

    with pytest.raises(ConfigError, match="lb"):
        QPProblem(np.eye(2), np.zeros(2), lb=np.array([1.0, 0.0]), ub=np.array([0.0, 1.0])).check_bounds()
    with pytest.raises(ConfigError, match="NaN"):
        QPProblem(np.eye(2), np.zeros(2), lb=np.array([np.nan, 0.0]), ub=None).check_bounds()


def test_clipped_baseline_violates_nothing_but_tracks_worse(kin: w.Kinematics) -> None:
    clip = w.simulate("wmsdm", "scheme1_clipped", SHORT, kinematics=kin)
    assert np.max(np.abs(clip.qdot[:, 2:])) <= 0.3 + 1e-12
    assert clip.metrics["max_position_error_m"] > 1e-3  # clipping breaks J qdot = r'
