"""The helix and Lissajous kinds: geometry from their definitions, velocity and acceleration
against central differences of position and velocity, bad parameters refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wdcmm_qp import ConfigError
from wdcmm_qp.trajectories import HelixTrajectory, LissajousTrajectory, make_trajectory

R0 = np.array([0.7, -0.2, 0.9])
KINDS = [
    HelixTrajectory(duration=8.0, radius=0.25, turns=1.5, rise=0.4, centre_angle=0.3),
    HelixTrajectory(duration=5.0, rise=-0.2, scaling="quintic"),
    LissajousTrajectory(duration=9.0, amplitudes=(0.4, 0.2), frequencies=(3, 2), tilt=0.5, axis_angle=1.0),
    LissajousTrajectory(duration=6.0, scaling="linear"),
]


@pytest.mark.parametrize("traj", KINDS, ids=lambda t: f"{t.name}-{t.scaling}")
def test_velocity_and_acceleration_are_the_derivatives(traj):
    ref = traj.reference(R0)
    h = 1e-5
    for t in np.linspace(0.05, traj.duration - 0.05, 23):
        (rm, vm), (rp, vp) = ref(t - h), ref(t + h)
        _, v = ref(t)
        assert np.allclose(v, (rp - rm) / (2 * h), atol=1e-8), t
        assert np.allclose(ref.acceleration(t), (vp - vm) / (2 * h), atol=1e-6), t


@pytest.mark.parametrize("traj", KINDS, ids=lambda t: f"{t.name}-{t.scaling}")
def test_starts_at_r0(traj):
    ref = traj.reference(R0)
    assert np.allclose(ref(0.0)[0], R0, atol=1e-15)
    assert ref.breakpoints == ()


def test_helix_geometry():
    tr = HelixTrajectory(duration=10.0, radius=0.3, turns=2.0, rise=0.5, centre_angle=math.pi / 2)
    ref = tr.reference(R0)
    axis = R0[:2] + 0.3 * np.array([0.0, 1.0])  # the axis lies at centre_angle from r0
    for t in np.linspace(0, 10, 41):
        r, _ = ref(t)
        assert math.isclose(np.linalg.norm(r[:2] - axis), 0.3, rel_tol=1e-12)
    end, v_end = ref(10.0, -1)
    assert np.allclose(end, R0 + [0, 0, 0.5], atol=1e-12)  # whole turns: back above r0
    assert np.allclose(v_end, 0.0, atol=1e-12)
    mid, _ = ref(5.0)
    assert math.isclose(mid[2], R0[2] + 0.25, rel_tol=1e-12)  # sin^2 law: half the rise at D/2


def test_lissajous_stays_in_its_plane_and_closes():
    tr = LissajousTrajectory(duration=12.0, amplitudes=(0.5, 0.3), frequencies=(1, 2), tilt=0.4, axis_angle=0.7)
    u, w = tr.plane()
    normal = np.cross(u, w)
    assert math.isclose(normal @ [0, 0, 1], math.cos(0.4), rel_tol=1e-12)
    ref = tr.reference(R0)
    pts = np.array([ref(t)[0] for t in np.linspace(0, 12, 97)])
    assert np.allclose((pts - R0) @ normal, 0.0, atol=1e-13)
    assert np.max(np.abs((pts - R0) @ u)) == pytest.approx(0.5, rel=1e-3)
    assert np.allclose(pts[-1], R0, atol=1e-12)


def test_by_name_and_bad_values():
    assert make_trajectory("helix", turns=3).turns == 3.0
    assert make_trajectory("lissajous", frequencies=[2, 3]).frequencies == (2, 3)
    for kind, params, name in [("helix", {"radius": -1}, "radius"), ("helix", {"turns": 0}, "turns"),
                               ("helix", {"rise": math.nan}, "rise"),
                               ("lissajous", {"frequencies": (1.5, 2)}, "frequencies"),
                               ("lissajous", {"amplitudes": (0.1,)}, "amplitudes"),
                               ("lissajous", {"scaling": "cubic"}, "scaling")]:
        with pytest.raises(ConfigError) as ei:
            make_trajectory(kind, **params)
        assert ei.value.name == name or ei.value.name.startswith(name)
