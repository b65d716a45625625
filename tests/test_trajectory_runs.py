"""User trajectories run end to end, through the API and the CLI, checked against analytic values."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp import ConfigError, SimulationResult, from_callable, from_samples, from_waypoints, simulate
from wdcmm_qp.cli import main
from wdcmm_qp.trajectories import VTrajectory, write_csv


def start_of(kin, traj) -> np.ndarray:
    return kin.evaluate(traj.initial_p(kin.n)).position


def sample(ref, duration: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, duration, int(round(duration / dt)) + 1)
    return t, np.array([ref(x)[0] for x in t])


def test_csv_sampled_at_dt_reproduces_the_analytic_run(tmp_path, robot, kin, circle_scheme2):
    """The paper's circle written as samples at the run's dt, read back through a CSV: same run to 1e-8 rad
    (measured ~1.5e-11 rad: the cubic spline's error at dt = 0.01 s is ~1e-12 m)."""
    circle, analytic = circle_scheme2
    t, pts = sample(circle.reference(start_of(kin, circle)), circle.duration, 0.01)
    f = write_csv(tmp_path / "circle.csv", t, pts)
    traj = w.from_csv(f, theta0=circle.theta0, phi0=circle.phi0)
    res = simulate(robot, "wdcmm", traj, kinematics=kin)
    assert np.abs(res.q - analytic.q).max() <= 1e-8
    assert np.abs(res.pose - analytic.pose).max() <= 1e-8
    np.testing.assert_allclose(res.r_d, analytic.r_d, rtol=0, atol=1e-15)  # the samples themselves
    assert res.params["task"]["source"] == str(f)


def test_sampled_v_split_at_the_corner_reproduces_the_analytic_run(robot, kin):
    """A V passed at speed, sampled: split at the corner, the spline pieces are exact on each leg."""
    v = VTrajectory(timing="corners", duration=4.0, length=0.7)
    analytic = simulate(robot, "wdcmm", v, kinematics=kin)
    t, pts = sample(v.reference(start_of(kin, v)), v.duration, 0.01)
    traj = from_samples(t, pts, theta0=v.theta0, phi0=v.phi0, velocity_jumps=[2.0])
    assert traj.breakpoints == (2.0,)
    res = simulate(robot, "wdcmm", traj, kinematics=kin)
    assert np.abs(res.q - analytic.q).max() <= 1e-8


def test_callable_runs_like_the_analytic_path(robot, kin):
    """The paper's circle written as a function of t (position only: numerical velocity)."""
    circle = w.CircleTrajectory(duration=10.0, radius=0.6)
    r0 = start_of(kin, circle)
    R, al = circle.radius, circle.tilt

    def f(t):
        a = 2 * math.pi * math.sin(math.pi * t / 20.0) ** 2
        return r0 + R * np.array([math.cos(a) - 1, math.cos(al) * math.sin(a), math.sin(al) * math.sin(a)])

    analytic = simulate(robot, "wdcmm", circle, kinematics=kin)
    res = simulate(robot, "wdcmm", from_callable(f, duration=10.0), kinematics=kin)
    np.testing.assert_allclose(res.r_d, analytic.r_d, rtol=0, atol=1e-14)
    assert np.abs(res.q - analytic.q).max() <= 1e-8
    assert res.params["task"]["function"].endswith(".f")


def test_waypoints_run_like_the_paper_v(robot, kin):
    """The V as waypoints (stopping at the corner, and passing it at speed) is the paper's V."""
    for timing in ("stop", "corners"):
        v = VTrajectory(timing=timing, duration=4.0, length=0.7)
        corners = v.polyline(start_of(kin, v)).points
        kw = {"durations": [2.0, 2.0]} if timing == "stop" else {"duration": 4.0}
        traj = from_waypoints(corners, mode=timing, theta0=v.theta0, phi0=v.phi0, **kw)
        assert traj.breakpoints == v.breakpoints
        a, b = simulate(robot, "wdcmm", v, kinematics=kin), simulate(robot, "wdcmm", traj, kinematics=kin)
        np.testing.assert_allclose(b.r_d, a.r_d, rtol=0, atol=1e-15)
        assert np.abs(a.q - b.q).max() <= 1e-12


def test_smooth_waypoints_are_tracked(robot, kin):
    """Two waypoints, smooth: the clamped cubic 3u^2 - 2u^3 (analytic), tracked to Scheme 2's accuracy."""
    traj0 = w.CircleTrajectory()
    r0 = start_of(kin, traj0)
    goal = r0 + [0.4, -0.3, 0.1]
    res = simulate(robot, "wdcmm", from_waypoints([r0, goal], duration=3.0), kinematics=kin)
    u = res.t / 3.0
    np.testing.assert_allclose(res.r_d, r0 + (3 * u**2 - 2 * u**3)[:, None] * (goal - r0), rtol=0, atol=1e-14)
    assert res.metrics["max_position_error_m"] < 2.5e-6  # Scheme 2 damping: ~5e-7 m


def test_simulate_refuses_a_bare_function(robot):
    with pytest.raises(ConfigError, match="from_callable"):
        simulate(robot, "wdcmm", lambda t: np.zeros(3))


# -- the CLI -------------------------------------------------------------------------------------
def run_cli(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_csv(tmp_path, capsys, kin):
    circle = w.CircleTrajectory(duration=5.0, radius=0.3)
    ref = circle.reference(start_of(kin, circle))
    t, pts = sample(ref, 5.0, 0.01)
    f = write_csv(tmp_path / "c.csv", t, pts)
    code, _, err = run_cli(["simulate", "--task", str(f), "--out", str(tmp_path / "o"), "--name", "csv"], capsys)
    assert code == 0, err
    res = SimulationResult.load(tmp_path / "o" / "csv.npz")
    np.testing.assert_allclose(res.r_d, pts, rtol=0, atol=1e-15)
    assert res.metrics["max_position_error_m"] < 2.5e-6  # Scheme 2 damping: ~5e-7 m
    # the same samples from another initial state: a typed error stating the distance, nothing written
    code, _, err = run_cli(["simulate", "--task", str(f), "--task-param", "phi0=0.5", "--out",
                            str(tmp_path / "o2")], capsys)
    assert code == 2 and "m from the robot's initial end-effector position" in err and "start=shift" in err
    assert not (tmp_path / "o2").exists()
    # ... or shifted there on request, from a different initial state set the same way as for the paper's paths
    code, _, err = run_cli(["simulate", "--task", str(f), "--task-param", "phi0=0.5", "--task-param", "start=shift",
                            "--task-param", "xy0=[1.0,-2.0]", "--out", str(tmp_path / "o3"), "--name", "s"], capsys)
    assert code == 0, err
    res = SimulationResult.load(tmp_path / "o3" / "s.npz")
    np.testing.assert_allclose(res.pose[0], [1.0, -2.0, 0.5])
    np.testing.assert_allclose(res.r_d - res.r_d[0], pts - pts[0], rtol=0, atol=1e-12)


def test_cli_module_function_and_waypoints(tmp_path, capsys):
    (tmp_path / "paths.py").write_text(textwrap.dedent("""
        import math
        import numpy as np

        def lift(t):
            return np.array([0.0, 0.0, 0.05 * (1 - math.cos(math.pi * t / 2))])
    """))
    code, _, err = run_cli(["simulate", "--task", f"{tmp_path / 'paths.py'}:lift", "--task-param", "duration=2",
                            "--task-param", "start=shift", "--task-param", "theta0=[0.2,1.0,0.5,0.3,0.4,0]",
                            "--out", str(tmp_path), "--name", "f"], capsys)
    assert code == 0, err
    res = SimulationResult.load(tmp_path / "f.npz")
    np.testing.assert_allclose(res.q[0, 2:], [0.2, 1.0, 0.5, 0.3, 0.4, 0.0])
    lift = 0.05 * (1 - np.cos(np.pi * res.t / 2))
    np.testing.assert_allclose(res.r_d - res.r_d[0], np.c_[0 * lift, 0 * lift, lift], rtol=0, atol=1e-15)
    assert res.metrics["max_position_error_m"] < 2.5e-6  # Scheme 2 damping: ~5e-7 m
    code, _, err = run_cli(["simulate", "--task", "waypoints", "--task-param", "points=[[0,0,0],[0.2,0,0],[0.2,0.2,0]]",
                            "--task-param", "mode=corners", "--task-param", "speed=0.2", "--task-param", "start=shift",
                            "--out", str(tmp_path), "--name", "wp"], capsys)
    assert code == 0, err
    res = SimulationResult.load(tmp_path / "wp.npz")
    assert res.t[-1] == pytest.approx(2.0)
    k = int(np.argmin(np.abs(res.t - 1.0)))  # the corner: half the length at t = D/2
    np.testing.assert_allclose(res.r_d[k] - res.r_d[0], [0.2, 0.0, 0.0], atol=1e-12)
    assert res.metrics["max_position_error_m"] < 1e-6
    code, _, err = run_cli(["simulate", "--task", f"{tmp_path / 'paths.py'}:lift", "--out", str(tmp_path)], capsys)
    assert code == 2 and "duration" in err
