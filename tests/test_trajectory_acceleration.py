"""The desired acceleration of every trajectory kind: against finite differences of the velocity,
one-sided at the jumps, zero outside [0, D]."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wdcmm_qp import from_callable, from_samples, from_waypoints
from wdcmm_qp.trajectories import AbsoluteTrajectory, CircleTrajectory, Reference, Trajectory, VTrajectory, time_scaling
from wdcmm_qp.trajectories.timing import TIME_SCALINGS, time_scaling_acceleration

P = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 2.0, 1.0], [0.0, 2.0, 1.5]])
R0 = np.array([0.3, -0.2, 0.9])


def fd(f, t: float, h: float = 1e-3) -> np.ndarray:
    """Central fourth-order difference (an independent stencil: the points t +- h, t +- 2h)."""
    return (f(t - 2 * h) - 8 * f(t - h) + 8 * f(t + h) - f(t + 2 * h)) / (12 * h)


def _samples():
    t = np.linspace(0.0, 4.0, 41)
    pts = np.c_[np.sin(t), 0.5 * t**2 / 4, np.cos(0.7 * t)]
    return from_samples(t, pts, velocity_jumps=[2.0])


KINDS = {
    "circle": lambda: CircleTrajectory(),
    "circle_cw_tangent_quintic": lambda: CircleTrajectory(sense="cw", tilt_axis="tangent", scaling="quintic",
                                                          duration=12.0),
    "v_stop": lambda: VTrajectory(),
    "v_corners": lambda: VTrajectory(timing="corners"),
    "waypoints_smooth": lambda: from_waypoints(P, mode="smooth", speed=0.5),
    "waypoints_stop": lambda: from_waypoints(P, mode="stop", speed=0.5),
    "waypoints_corners_linear": lambda: from_waypoints(P, mode="corners", speed=0.5, scaling="linear"),
    "samples": _samples,
    "callable_position": lambda: from_callable(lambda t: [math.sin(t), t * t / 3, math.cos(2 * t)], duration=3.0,
                                               start="shift"),
    "callable_pair": lambda: from_callable(lambda t: ([math.sin(t), t, 0.0], [math.cos(t), 1.0, 0.0]), duration=3.0,
                                           start="shift"),
}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_acceleration_is_the_derivative_of_the_velocity(kind):
    traj = KINDS[kind]()
    ref = anchored(traj)
    D = traj.duration
    # a spline's third derivative jumps at its knots: the stencil must not straddle one
    spline_knots = getattr(traj, "t", None) or (traj.knot_times if getattr(traj, "mode", "") == "smooth" else ())
    knots = sorted({0.0, *ref.acceleration_breakpoints, *spline_knots, D})
    worst = 0.0
    for a, b in zip(knots[:-1], knots[1:], strict=True):
        for u in np.linspace(0.05, 0.95, 7):
            t = a + u * (b - a)
            num = fd(lambda s: ref(s)[1], t)
            got = ref.acceleration(t)
            worst = max(worst, float(np.linalg.norm(got - num)) / max(1.0, float(np.linalg.norm(num))))
    assert worst <= 1e-7, worst


def anchored(traj: Trajectory) -> Reference:
    """The reference at the trajectory's own start (absolute kinds) or at R0 (relative kinds)."""
    if isinstance(traj, AbsoluteTrajectory):
        return traj.reference(np.asarray(traj._absolute_evaluator()(0.0, 1)[0]))
    return traj.reference(R0)


def test_outside_the_duration_and_at_the_ends():
    traj = CircleTrajectory(duration=10.0)
    ref = traj.reference(R0)
    np.testing.assert_array_equal(ref.acceleration(-1.0), 0.0)
    np.testing.assert_array_equal(ref.acceleration(0.0, -1), 0.0)
    np.testing.assert_array_equal(ref.acceleration(11.0), 0.0)
    np.testing.assert_array_equal(ref.acceleration(10.0, 1), 0.0)
    # the sin^2 law starts with s'' = pi^2 / (2 D^2): a tangential acceleration from rest
    a0 = ref.acceleration(0.0)
    _, u, w = traj.frame()
    np.testing.assert_allclose(a0, traj.radius * 2 * math.pi * math.pi**2 / (2 * 100.0) * w, rtol=1e-14)
    assert ref.acceleration_breakpoints == ()


def test_v_turning_point_is_an_acceleration_jump():
    traj = VTrajectory()
    ref = traj.reference(R0)
    half = traj.duration / 2
    assert traj.breakpoints == () and ref.acceleration_breakpoints == (half,)
    T = half
    pts = traj.polyline(R0).points
    left, right = ref.acceleration(half, -1), ref.acceleration(half, 1)
    np.testing.assert_allclose(left, -math.pi**2 / (2 * T * T) * (pts[1] - pts[0]), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(right, math.pi**2 / (2 * T * T) * (pts[2] - pts[1]), rtol=1e-13, atol=1e-15)


def test_samples_pieces_are_one_sided():
    traj = _samples()
    ref = anchored(traj)
    assert ref.acceleration_breakpoints == (2.0,)
    left, right = ref.acceleration(2.0, -1), ref.acceleration(2.0, 1)
    np.testing.assert_allclose(left, fd(lambda s: ref(s, -1)[1], 2.0 - 0.01), atol=0.05)
    np.testing.assert_allclose(right, fd(lambda s: ref(s, 1)[1], 2.0 + 0.01), atol=0.05)


def test_callable_finite_difference_is_accurate():
    traj = from_callable(lambda t: [math.sin(t), math.cos(t), t**3], duration=2.0, start="shift")
    ref = anchored(traj)
    for t in (0.0, 0.001, 0.7, 1.999, 2.0):
        exact = np.array([-math.sin(t), -math.cos(t), 6 * t])
        np.testing.assert_allclose(ref.acceleration(t, -1 if t == 2.0 else 1), exact, atol=5e-9)


def test_a_plain_reference_differentiates_its_velocity():
    ev = lambda t, side: (np.array([math.sin(t), 0.0, 0.0]), np.array([math.cos(t), 0.0, 0.0]))  # noqa: E731
    ref = Reference(ev, 3.0)
    for t in (0.0, 1.3, 3.0):
        np.testing.assert_allclose(ref.acceleration(t, -1 if t == 3.0 else 1), [-math.sin(t), 0.0, 0.0], atol=1e-10)


@pytest.mark.parametrize("kind", TIME_SCALINGS)
def test_time_scaling_acceleration(kind):
    T = 7.0
    for t in np.linspace(0.1, 6.9, 9):
        num = fd(lambda s: np.array(time_scaling(kind, s, T)[1]), float(t))
        assert time_scaling_acceleration(kind, float(t), T) == pytest.approx(float(num), abs=1e-11)
    assert time_scaling_acceleration(kind, 0.0, T, -1) == 0.0 and time_scaling_acceleration(kind, T, T, 1) == 0.0
