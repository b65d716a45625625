"""Trajectories: the paper's circle and V, the timing laws, and the Reference interface."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp import CircleTask, CircleTrajectory, Task, Trajectory, VTask, VTrajectory, make_task, make_trajectory
from wdcmm_qp.trajectories import TIME_SCALINGS, Reference, inverse_time_scaling, time_scaling

R0 = np.array([0.3, -0.2, 1.1])


def fd_velocity(ref, t: float, h: float = 1e-4) -> np.ndarray:
    """4th-order central difference of r_d at t."""
    r = lambda s: ref(s)[0]  # noqa: E731
    return (-r(t + 2 * h) + 8 * r(t + h) - 8 * r(t - h) + r(t - 2 * h)) / (12 * h)


def interior_times(D: float, count: int, *, avoid=(), margin: float = 1e-3) -> np.ndarray:
    ts = np.linspace(0.0, D, count)[1:-1]
    for a in avoid:
        ts = ts[np.abs(ts - a) > margin]
    return ts


TRAJ = {
    "circle": CircleTrajectory(),
    "circle_quintic": CircleTrajectory(duration=7.0, radius=0.5, tilt=0.3, scaling="quintic"),
    "circle_behind_cw": CircleTrajectory(centre_frame="platform", sense="cw"),
    "circle_tangent": CircleTrajectory(tilt_axis="tangent", centre_angle=0.7, tilt=0.4),
    "v": VTrajectory(),
    "v_other": VTrajectory(duration=8.0, length=1.0, opening=0.4, phi0=-1.0, scaling="quintic"),
    "v_corners": VTrajectory(timing="corners"),
    "v_corners_quintic": VTrajectory(timing="corners", scaling="quintic", duration=6.0),
}


@pytest.mark.parametrize("name", sorted(TRAJ))
def test_velocity_is_derivative_of_position(name):
    traj = TRAJ[name]
    ref = traj.reference(R0)
    D = traj.duration
    kinks = (D / 2,) if isinstance(traj, VTrajectory) else ()
    worst = scale = 0.0
    for t in interior_times(D, 301, avoid=kinks):
        v = ref(t)[1]
        worst = max(worst, float(np.linalg.norm(v - fd_velocity(ref, t))))
        scale = max(scale, float(np.linalg.norm(v)))
    assert scale > 0.05  # the reference moves
    assert worst <= 1e-8 * scale, (worst, scale)


@pytest.mark.parametrize("name", sorted(TRAJ))
def test_starts_at_r0_rest_to_rest(name):
    ref = TRAJ[name].reference(R0)
    D = ref.duration
    r, v = ref(0.0)
    np.testing.assert_allclose(r, R0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(v, 0.0, atol=1e-15)
    np.testing.assert_allclose(ref(D)[1], 0.0, atol=1e-12)
    np.testing.assert_allclose(ref(D + 1.0)[0], ref(D)[0], atol=1e-15)  # held outside [0, D]
    np.testing.assert_allclose(ref(-1.0)[0], R0, atol=1e-15)
    np.testing.assert_allclose(ref(D + 1.0)[1], 0.0, atol=0)
    assert np.linalg.norm(ref(1e-4 * D)[1]) < 1e-3 * np.linalg.norm(ref(D / 4)[1])
    assert np.linalg.norm(ref(D * (1 - 1e-4))[1]) < 1e-3 * np.linalg.norm(ref(D / 4)[1])


def test_circle_defaults_and_geometry():
    traj = CircleTrajectory()
    assert (traj.radius, traj.tilt, traj.duration) == (1.2, math.pi / 24, 30.0)
    ref = traj.reference(R0)
    R, al = traj.radius, traj.tilt
    for t in np.linspace(0, traj.duration, 37):  # the closed form of the default placement
        s = math.sin(math.pi * t / (2 * traj.duration)) ** 2
        a = 2 * math.pi * s
        expect = R0 + [R * math.cos(a) - R, R * math.cos(al) * math.sin(a), R * math.sin(al) * math.sin(a)]
        np.testing.assert_allclose(ref(t)[0], expect, rtol=0, atol=1e-14)
    np.testing.assert_allclose(ref(traj.duration)[0], R0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ref(traj.duration / 2)[0], R0 - [2 * R, 0, 0], atol=1e-12)


def _plane_normal(pts: np.ndarray, centre: np.ndarray) -> np.ndarray:
    n = np.cross(pts[3] - centre, pts[10] - centre)
    return n / np.linalg.norm(n)


@pytest.mark.parametrize("frame", ["world", "platform"])
@pytest.mark.parametrize("sense", ["ccw", "cw"])
@pytest.mark.parametrize("axis", ["radial", "tangent"])
def test_circle_placement_sense_and_tilt(frame, sense, axis):
    traj = CircleTrajectory(centre_angle=2.5, centre_frame=frame, sense=sense, tilt_axis=axis, tilt=0.3,
                            phi0=0.4, duration=10.0)
    ref = traj.reference(R0)
    ts = np.linspace(0, traj.duration, 61)
    pts = np.array([ref(t)[0] for t in ts])
    centre = R0 + traj.frame()[0]
    np.testing.assert_allclose(np.linalg.norm(pts - centre, axis=1), traj.radius, atol=1e-12)
    n = _plane_normal(pts, centre)
    np.testing.assert_allclose((pts - centre) @ n, 0.0, atol=1e-12)
    assert math.acos(abs(n[2])) == pytest.approx(0.3)  # dihedral angle with the XY plane
    # the centre's horizontal direction from r0
    ang = 2.5 + (0.4 if frame == "platform" else 0.0)
    h = (centre - R0)[:2]
    np.testing.assert_allclose(h / np.linalg.norm(h), [math.cos(ang), math.sin(ang)], atol=1e-12)
    # the tilt axis: horizontal line through r0, radial (towards the centre) or tangent to the circle
    axis_dir = np.cross(n, [0.0, 0.0, 1.0])
    axis_dir /= np.linalg.norm(axis_dir)
    radial = np.r_[math.cos(ang), math.sin(ang), 0.0]
    assert abs(axis_dir @ radial) == pytest.approx(1.0 if axis == "radial" else 0.0, abs=1e-12)
    # sense seen from above: the angular momentum about the centre, projected on z
    spin = [np.cross(p - centre, ref(t)[1])[2] for p, t in zip(pts[1:-1], ts[1:-1], strict=True)]
    assert all(np.sign(spin) == (1 if sense == "ccw" else -1))


def test_both_senses_run_along_one_circle():
    a = CircleTrajectory(centre_frame="platform", phi0=0.3).reference(R0)
    b = CircleTrajectory(centre_frame="platform", phi0=0.3, sense="cw").reference(R0)
    D = 30.0
    for t in np.linspace(0, D, 13):
        np.testing.assert_allclose(a(t)[0], b(D - t)[0], atol=1e-12)


def _v_dirs(traj):
    u1 = np.array([math.cos(traj.phi0 - traj.opening), math.sin(traj.phi0 - traj.opening), 0.0])
    u2 = np.array([math.cos(traj.phi0 + traj.opening), math.sin(traj.phi0 + traj.opening), 0.0])
    return u1, u2


def test_v_corner_and_end():
    traj = VTrajectory()
    assert (traj.length, traj.duration, traj.phi0, traj.timing) == (3.5, 20.0, math.pi / 3, "stop")
    assert traj.breakpoints == ()
    ref = traj.reference(R0)
    L, D = traj.length, traj.duration
    u1, u2 = _v_dirs(traj)
    corner, v_corner = ref(D / 2)
    np.testing.assert_allclose(corner, R0 + L * u1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v_corner, 0.0, atol=1e-12)  # stops for an instant at the turning point
    np.testing.assert_allclose(ref(D / 2, -1)[1], 0.0, atol=1e-12)
    np.testing.assert_allclose(ref(D)[0], R0 + L * u1 + L * u2, atol=1e-12)
    for t in np.linspace(0.01, D / 2, 25):
        d = ref(t)[0] - R0
        np.testing.assert_allclose(d, (d @ u1) * u1, atol=1e-12)
    for t in np.linspace(D / 2 + 0.01, D, 25):
        d = ref(t)[0] - corner
        np.testing.assert_allclose(d, (d @ u2) * u2, atol=1e-12)
        assert ref(t)[1] @ u2 >= 0
    np.testing.assert_allclose([ref(t)[0][2] for t in np.linspace(0, D, 50)], R0[2], atol=1e-15)
    assert math.degrees(math.acos(-u1 @ u2)) == pytest.approx(60.0)
    heading = np.array([math.cos(traj.phi0), math.sin(traj.phi0), 0])
    assert u1 @ heading == pytest.approx(u2 @ heading)


@pytest.mark.parametrize("scaling", TIME_SCALINGS)
def test_v_passed_at_speed(scaling):
    traj = VTrajectory(timing="corners", scaling=scaling, duration=12.0, length=2.0)
    (tb,) = traj.breakpoints
    assert tb == pytest.approx(6.0, abs=1e-12)  # the three laws are symmetric: half the length at D/2
    ref = traj.reference(R0)
    u1, u2 = _v_dirs(traj)
    speed = 2 * traj.length * time_scaling(scaling, 6.0, 12.0)[1]  # |v| = total length x s'(t)
    (r_l, v_l), (r_r, v_r) = ref(tb, -1), ref(tb, 1)
    np.testing.assert_allclose(r_l, R0 + 2.0 * u1, atol=1e-12)
    np.testing.assert_allclose(r_r, r_l, atol=1e-12)
    np.testing.assert_allclose(v_l, speed * u1, atol=1e-12)
    np.testing.assert_allclose(v_r, speed * u2, atol=1e-12)
    for t in (1.0, 3.0, 8.0, 11.0):  # arc length travelled = 2 L s(t)
        s = time_scaling(scaling, t, 12.0)[0]
        arc = 2 * traj.length * s
        expect = R0 + arc * u1 if arc <= 2.0 else R0 + 2.0 * u1 + (arc - 2.0) * u2
        np.testing.assert_allclose(ref(t)[0], expect, atol=1e-12)


@pytest.mark.parametrize("kind", TIME_SCALINGS)
def test_time_scaling(kind):
    T = 3.0
    assert time_scaling(kind, 0.0, T, -1) == (0.0, 0.0)
    assert time_scaling(kind, T, T) == (1.0, 0.0)
    assert time_scaling(kind, 0.0, T)[0] == 0.0 and time_scaling(kind, T, T, -1)[0] == pytest.approx(1.0)
    h = 1e-5
    for t in np.linspace(0.05, T - 0.05, 40):
        s, sd = time_scaling(kind, t, T)
        assert 0.0 < s < 1.0
        fd = (time_scaling(kind, t + h, T)[0] - time_scaling(kind, t - h, T)[0]) / (2 * h)
        assert sd == pytest.approx(fd, rel=1e-7, abs=1e-9)
        assert inverse_time_scaling(kind, s, T) == pytest.approx(t, abs=1e-12)
    if kind == "linear":  # the rate jumps at both ends: one-sided values
        assert time_scaling(kind, 0.0, T)[1] == pytest.approx(1 / T)
        assert time_scaling(kind, T, T, -1)[1] == pytest.approx(1 / T)
    else:  # rest to rest
        assert time_scaling(kind, 0.0, T)[1] == 0.0
        assert time_scaling(kind, 1e-6, T)[1] < 1e-5
        assert time_scaling(kind, T - 1e-6, T)[1] < 1e-5
    if kind == "sin2":
        assert time_scaling(kind, 1.0, T)[0] == pytest.approx(math.sin(math.pi / 6) ** 2)


def test_reference_path_is_the_nominal_motion():
    for traj in TRAJ.values():
        assert traj.has_path
        ref = traj.reference(R0)
        assert isinstance(ref, Reference) and ref.has_path and ref.breakpoints == traj.breakpoints
        for tau in np.linspace(0, traj.duration, 17):
            p, tangent = ref.path(tau)
            np.testing.assert_array_equal(p, ref(tau)[0])
            if 0 < tau < traj.duration:
                np.testing.assert_array_equal(tangent, ref(tau)[1])
        np.testing.assert_array_equal(ref.path(-5.0)[0], R0)  # clipped to [0, D]
        np.testing.assert_array_equal(traj.path(1.0, R0)[0], ref(1.0)[0])


def test_path_tangents_are_one_sided_at_the_ends():
    ref = CircleTrajectory(scaling="linear", duration=4.0, radius=0.5).reference(R0)
    speed = 2 * math.pi * 0.5 / 4.0
    assert np.linalg.norm(ref.path(0.0)[1]) == pytest.approx(speed)
    assert np.linalg.norm(ref.path(4.0)[1]) == pytest.approx(speed)
    assert np.linalg.norm(ref(4.0)[1]) == 0.0  # the motion itself is at rest from t = D on


def test_initial_state_and_make_trajectory():
    traj = make_trajectory("circle")
    np.testing.assert_allclose(traj.initial_p(6), np.r_[0, 0, 7 * math.pi / 8, math.pi / 12, 5 * math.pi / 12,
                                                        math.pi / 3, math.pi / 2, math.pi / 2, 0])
    v = make_trajectory("v", duration=5.0, xy0=[1.0, 2.0], theta0=[0.1] * 6)
    assert v.duration == 5.0 and v.name == "v" and v.theta0 == (0.1,) * 6
    np.testing.assert_allclose(v.initial_p(6)[:3], [1.0, 2.0, math.pi / 3])
    d = make_trajectory("circle", radius=0.5, sense="cw").to_dict()
    assert d["name"] == "circle" and d["radius"] == 0.5 and d["sense"] == "cw"
    assert make_trajectory(CircleTrajectory(), radius=0.7).radius == 0.7  # params replace a trajectory's fields


def test_old_names_are_aliases():
    assert Task is Trajectory and CircleTask is CircleTrajectory and VTask is VTrajectory
    assert make_task is make_trajectory
    assert make_task("v") == VTask() and CircleTask(duration=3.0).name == "circle"
    from wdcmm_qp.tasks import TIME_SCALINGS as old_scalings

    assert old_scalings == TIME_SCALINGS


def test_subclass_overriding_reference_still_runs():
    """A subclass that only gives ``reference(r0)`` (a plain closure) runs; it has no path."""

    @dataclass(frozen=True, kw_only=True)
    class Hover(Task):
        duration: float = 0.2

        def reference(self, r0):
            r0 = np.asarray(r0, dtype=float).copy()
            return lambda t: (r0 + [0.0, 0.0, 0.01 * t], np.array([0.0, 0.0, 0.01]))

    traj = Hover()
    assert not traj.has_path
    res = w.simulate("wmsdm", "wdcmm", traj, dt=0.05)
    assert len(res.t) == 5
    np.testing.assert_allclose(res.r_d[-1] - res.r_d[0], [0.0, 0.0, 0.002], atol=1e-15)
    assert res.metrics["max_position_error_m"] < 1e-6
