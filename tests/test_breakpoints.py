"""The integrator lands on the breakpoints (jumps of the desired velocity) and uses one-sided values there.

The probe is the V passed at speed (one sin^2 law over both legs; the desired velocity turns by
120 degrees at the corner at ~0.55 m/s), shortened to D = 4 s, L = 0.7 m with the paper's corner
speed. "Hidden" is the same path with its breakpoints not declared: the integrator then steps
across the jump, as it did before breakpoints were handled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from wdcmm_qp import simulate
from wdcmm_qp.simulator import _grid
from wdcmm_qp.trajectories import VTrajectory


@dataclass(frozen=True, kw_only=True)
class HiddenV(VTrajectory):
    """The V with its breakpoint not declared."""

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return ()


def corner_error(res, t_corner: float, window: float = 0.25) -> float:
    """Max position error [m] within ``window`` s of the corner."""
    e = np.linalg.norm(res.r - res.r_d, axis=1)
    return float(e[np.abs(res.t - t_corner) <= window].max())


def test_grid_snaps_and_splits():
    times, inner = _grid(1.0, 10, (0.3 + 1e-13, 0.45, 0.46, 0.95))
    assert len(times) == 11 and times[3] == 0.3 + 1e-13  # moved onto the breakpoint
    np.testing.assert_allclose(times, np.linspace(0, 1, 11), rtol=0, atol=1e-12)
    assert inner == {4: [0.45, 0.46], 9: [0.95]}
    assert _grid(2.0, 4, ()) == ([0.0, 0.5, 1.0, 1.5, 2.0], {})


@pytest.mark.parametrize("duration", [4.0, 4.1])  # corner on a grid point / inside a step at dt = 0.02
def test_rk4_corner_error_is_fourth_order(robot, kin, duration):
    """Measured at D = 4 s: 2.7e-7 m (dt = 0.02 s), 1.5e-8 m (0.01 s): ratio 17.6 ~ 2^4.
    Hidden breakpoint: 2.1e-3 m and 1.3e-3 m (roughly first order: a step across the jump)."""
    v = VTrajectory(timing="corners", duration=duration, length=0.7)
    (tb,) = v.breakpoints
    assert tb == pytest.approx(duration / 2)
    err = {dt: corner_error(simulate(robot, "wdcmm", v, dt=dt, kinematics=kin), tb) for dt in (0.02, 0.01)}
    assert err[0.01] < 5e-8
    assert 12 < err[0.02] / err[0.01] < 24, err
    hidden = HiddenV(timing="corners", duration=duration, length=0.7)
    before = corner_error(simulate(robot, "wdcmm", hidden, dt=0.01, kinematics=kin), tb)
    assert before > 1e4 * err[0.01], (before, err)


def test_recorded_grid_stays_uniform(robot, kin):
    v = VTrajectory(timing="corners", duration=4.1, length=0.7)
    res = simulate(robot, "wdcmm", v, dt=0.02, kinematics=kin)  # the corner (2.05 s) lies inside step 102
    assert len(res.t) == 206
    np.testing.assert_allclose(res.t, np.linspace(0, 4.1, 206), rtol=0, atol=1e-12)
    # the recorded state after the corner is on the second leg
    u2 = np.array([np.cos(v.phi0 + v.opening), np.sin(v.phi0 + v.opening), 0.0])
    d = res.r_d[103] - v.polyline(res.r_d[0]).points[1]
    np.testing.assert_allclose(d, (d @ u2) * u2, atol=1e-12)


def test_adaptive_integrator_restarts_at_breakpoints(robot, kin):
    """RK45 (rtol 1e-6, atol 1e-9): 1.4e-7 m at the corner when restarted there, 4.8e-5 m across it."""
    kw = {"timing": "corners", "duration": 4.0, "length": 0.7}
    opts = {"integrator": "RK45", "rtol": 1e-6, "atol": 1e-9, "kinematics": kin}
    res = simulate(robot, "wdcmm", VTrajectory(**kw), **opts)
    np.testing.assert_allclose(res.t, np.linspace(0, 4.0, 401), rtol=0, atol=1e-12)
    before = corner_error(simulate(robot, "wdcmm", HiddenV(**kw), **opts), 2.0)
    after = corner_error(res, 2.0)
    assert after < 1e-6 and before > 30 * after, (before, after)
