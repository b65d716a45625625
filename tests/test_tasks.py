"""Tasks of the paper (shared/MODEL.md): circle and V path, and the time scalings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wdcmm_qp import CircleTask, VTask, make_task
from wdcmm_qp.tasks import TIME_SCALINGS, time_scaling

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


TASKS = {
    "circle": CircleTask(),
    "circle_quintic": CircleTask(duration=7.0, radius=0.5, tilt=0.3, scaling="quintic"),
    "v": VTask(),
    "v_other": VTask(duration=8.0, length=1.0, opening=0.4, phi0=-1.0, scaling="quintic"),
}


@pytest.mark.parametrize("name", sorted(TASKS))
def test_velocity_is_derivative_of_position(name):
    task = TASKS[name]
    ref = task.reference(R0)
    D = task.duration
    kink = (D / 2,) if isinstance(task, VTask) else ()
    worst = 0.0
    scale = 0.0
    for t in interior_times(D, 301, avoid=kink):
        v = ref(t)[1]
        worst = max(worst, float(np.linalg.norm(v - fd_velocity(ref, t))))
        scale = max(scale, float(np.linalg.norm(v)))
    assert scale > 0.05  # the reference moves
    assert worst <= 1e-8 * scale, (worst, scale)


@pytest.mark.parametrize("name", sorted(TASKS))
def test_starts_at_r0_rest_to_rest(name):
    task = TASKS[name]
    ref = task.reference(R0)
    D = task.duration
    r, v = ref(0.0)
    np.testing.assert_allclose(r, R0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(v, 0.0, atol=1e-15)
    np.testing.assert_allclose(ref(D)[1], 0.0, atol=1e-12)
    # and it stays there outside [0, D] (clamped)
    np.testing.assert_allclose(ref(D + 1.0)[0], ref(D)[0], atol=1e-15)
    np.testing.assert_allclose(ref(-1.0)[0], R0, atol=1e-15)
    # velocity is continuous at the ends: small just inside
    assert np.linalg.norm(ref(1e-4 * D)[1]) < 1e-3 * np.linalg.norm(ref(D / 4)[1])
    assert np.linalg.norm(ref(D * (1 - 1e-4))[1]) < 1e-3 * np.linalg.norm(ref(D / 4)[1])


def test_circle_closes_and_geometry():
    task = CircleTask()
    assert (task.radius, task.tilt, task.duration) == (1.2, math.pi / 24, 30.0)
    ref = task.reference(R0)
    np.testing.assert_allclose(ref(task.duration)[0], R0, rtol=0, atol=1e-12)
    centre = R0 - np.array([task.radius, 0.0, 0.0])
    normal = np.array([0.0, -math.sin(task.tilt), math.cos(task.tilt)])  # plane tilted about world x
    ts = np.linspace(0, task.duration, 200)
    pts = np.array([ref(t)[0] for t in ts])
    np.testing.assert_allclose(np.linalg.norm(pts - centre, axis=1), task.radius, atol=1e-12)
    np.testing.assert_allclose((pts - centre) @ normal, 0.0, atol=1e-12)
    # a full turn: the point opposite r0 is reached half-way (sin^2 scaling: s(D/2) = 1/2)
    np.testing.assert_allclose(ref(task.duration / 2)[0], R0 - np.array([2 * task.radius, 0, 0]), atol=1e-12)
    # the tilt is the dihedral angle with the XY plane
    assert math.acos(normal[2]) == pytest.approx(math.pi / 24)


def test_v_corner_and_end():
    task = VTask()
    assert (task.length, task.duration, task.phi0) == (3.5, 20.0, math.pi / 3)
    ref = task.reference(R0)
    L, D = task.length, task.duration
    u1 = np.array([math.cos(task.phi0 - math.pi / 3), math.sin(task.phi0 - math.pi / 3), 0.0])
    u2 = np.array([math.cos(task.phi0 + math.pi / 3), math.sin(task.phi0 + math.pi / 3), 0.0])
    corner, v_corner = ref(D / 2)
    np.testing.assert_allclose(corner, R0 + L * u1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v_corner, 0.0, atol=1e-12)  # stops for an instant at the turning point
    np.testing.assert_allclose(ref(D)[0], R0 + L * u1 + L * u2, atol=1e-12)
    # each half is a straight segment along its direction, in a horizontal plane
    for t in np.linspace(0.01, D / 2, 25):
        d = ref(t)[0] - R0
        np.testing.assert_allclose(d, (d @ u1) * u1, atol=1e-12)
    for t in np.linspace(D / 2 + 0.01, D, 25):
        d = ref(t)[0] - corner
        np.testing.assert_allclose(d, (d @ u2) * u2, atol=1e-12)
        assert ref(t)[1] @ u2 >= 0
    zs = [ref(t)[0][2] for t in np.linspace(0, D, 50)]
    np.testing.assert_allclose(zs, R0[2], atol=1e-15)
    # the V opens by 60 degrees (angle at the turning point between the legs -u1 and u2),
    # symmetric about the initial heading
    assert math.degrees(math.acos(-u1 @ u2)) == pytest.approx(60.0)
    heading = np.array([math.cos(task.phi0), math.sin(task.phi0), 0])
    assert u1 @ heading == pytest.approx(u2 @ heading)


@pytest.mark.parametrize("kind", TIME_SCALINGS)
def test_time_scaling(kind):
    T = 3.0
    assert time_scaling(kind, 0.0, T) == (0.0, 0.0)
    assert time_scaling(kind, T, T) == (1.0, 0.0)
    h = 1e-5
    for t in np.linspace(0.05, T - 0.05, 40):
        s, sd = time_scaling(kind, t, T)
        assert 0.0 < s < 1.0
        fd = (time_scaling(kind, t + h, T)[0] - time_scaling(kind, t - h, T)[0]) / (2 * h)
        assert sd == pytest.approx(fd, rel=1e-7, abs=1e-9)
    if kind != "linear":  # rest to rest
        assert time_scaling(kind, 1e-6, T)[1] < 1e-5
        assert time_scaling(kind, T - 1e-6, T)[1] < 1e-5
    if kind == "sin2":
        assert time_scaling(kind, 1.0, T)[0] == pytest.approx(math.sin(math.pi / 6) ** 2)


def test_initial_state_and_make_task():
    task = make_task("circle")
    p0 = task.initial_p(6)
    np.testing.assert_allclose(p0, np.r_[0, 0, 7 * math.pi / 8, math.pi / 12, 5 * math.pi / 12, math.pi / 3,
                                         math.pi / 2, math.pi / 2, 0])
    v = make_task("v", duration=5.0, xy0=(1.0, 2.0))
    assert v.duration == 5.0 and v.name == "v"
    np.testing.assert_allclose(v.initial_p(6)[:3], [1.0, 2.0, math.pi / 3])
    np.testing.assert_allclose(v.initial_p(6)[3:], [math.pi / 6, math.pi / 2, math.pi / 3, -math.pi / 2,
                                                    -math.pi / 2, 0])
    d = make_task("circle", radius=0.5).to_dict()
    assert d["name"] == "circle" and d["radius"] == 0.5
