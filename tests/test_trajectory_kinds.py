"""User trajectories: waypoints, samples / CSV, callables, the start check, specifications, bad input."""

from __future__ import annotations

import math
import re
import textwrap

import numpy as np
import pytest

from wdcmm_qp import ConfigError, from_callable, from_csv, from_samples, from_waypoints, make_trajectory
from wdcmm_qp.trajectories import CallableTrajectory, SampledTrajectory, WaypointTrajectory, time_scaling, write_csv

P = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 2.0, 1.0], [0.0, 2.0, 1.5]])
LEGS = np.linalg.norm(np.diff(P, axis=0), axis=1)  # 1, 2, sqrt(1.25)


def raises(exc, *fragments):
    """pytest.raises whose message must contain every fragment."""
    return pytest.raises(exc, match="(?s)" + "".join(f"(?=.*{re.escape(f)})" for f in fragments))


# -- waypoints -----------------------------------------------------------------------------------
@pytest.mark.parametrize("timing", [{"durations": [2.0, 3.0, 1.5]}, {"speed": 0.5}, {"duration": 9.0}])
def test_waypoints_stop_at_each(timing):
    traj = from_waypoints(P, mode="stop", **timing)
    knots = np.array(traj.knot_times)
    if "speed" in timing:
        np.testing.assert_allclose(np.diff(knots), LEGS / 0.5)
    elif "duration" in timing:
        np.testing.assert_allclose(np.diff(knots), LEGS / LEGS.sum() * 9.0)
    else:
        np.testing.assert_allclose(np.diff(knots), timing["durations"])
    assert traj.duration == pytest.approx(knots[-1]) and traj.breakpoints == ()
    ref = traj.reference(P[0])
    for k, tk in enumerate(knots):
        np.testing.assert_allclose(ref(tk)[0], P[k], atol=1e-12)
        np.testing.assert_allclose(ref(tk, -1)[1], 0.0, atol=1e-12)  # at rest at every waypoint
        np.testing.assert_allclose(ref(tk, 1)[1], 0.0, atol=1e-12)
    for k in range(3):  # straight legs, each with the sin^2 law
        T = knots[k + 1] - knots[k]
        for u in (0.2, 0.5, 0.9):
            s, sd = time_scaling("sin2", u * T, T)
            r, v = ref(knots[k] + u * T)
            np.testing.assert_allclose(r, P[k] + s * (P[k + 1] - P[k]), atol=1e-12)
            np.testing.assert_allclose(v, sd * (P[k + 1] - P[k]), atol=1e-12)


def test_waypoints_stop_with_constant_speed_jumps_at_each():
    traj = from_waypoints(P, mode="stop", speed=0.5, scaling="linear")
    assert traj.breakpoints == pytest.approx(traj.knot_times[1:-1])
    ref = traj.reference(P[0])
    tb = traj.breakpoints[0]
    np.testing.assert_allclose(ref(tb, -1)[1], [0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(ref(tb, 1)[1], [0.0, 0.5, 0.0], atol=1e-12)


def test_waypoints_corners_at_speed():
    traj = from_waypoints(P, mode="corners", speed=0.4)
    total = LEGS.sum()
    assert traj.duration == pytest.approx(total / 0.4)
    D = traj.duration
    assert len(traj.breakpoints) == 2
    ref = traj.reference(P[0])
    for k, tb in enumerate(traj.breakpoints, start=1):
        s, sd = time_scaling("sin2", tb, D)
        assert s * total == pytest.approx(LEGS[:k].sum(), abs=1e-12)  # reached after its share of the length
        np.testing.assert_allclose(ref(tb, -1)[0], P[k], atol=1e-12)
        np.testing.assert_allclose(ref(tb, 1)[0], P[k], atol=1e-12)
        for side, leg in ((-1, k - 1), (1, k)):
            u = (P[leg + 1] - P[leg]) / LEGS[leg]
            np.testing.assert_allclose(ref(tb, side)[1], total * sd * u, atol=1e-12)
    with raises(ConfigError, "corners", "durations"):
        from_waypoints(P, mode="corners", durations=[1, 1, 1])


def test_waypoints_smooth_through_them():
    traj = from_waypoints(P, durations=[2.0, 3.0, 1.5])
    assert traj.mode == "smooth" and traj.breakpoints == ()
    ref = traj.reference(P[0])
    for k, tk in enumerate(traj.knot_times):
        np.testing.assert_allclose(ref(tk)[0], P[k], atol=1e-12)
    np.testing.assert_allclose(ref(0.0)[1], 0.0, atol=1e-14)
    np.testing.assert_allclose(ref(traj.duration, -1)[1], 0.0, atol=1e-14)
    # C2: velocity and acceleration continuous at the inner knots
    h = 1e-6
    for tk in traj.knot_times[1:-1]:
        np.testing.assert_allclose(ref(tk - h)[1], ref(tk + h)[1], atol=1e-5)
    # two points: the clamped cubic is the smoothstep 3u^2 - 2u^3
    ref2 = from_waypoints(P[:2], duration=2.0).reference(P[0])
    for u in (0.25, 0.5, 0.8):
        np.testing.assert_allclose(ref2(2 * u)[0], P[0] + (3 * u**2 - 2 * u**3) * (P[1] - P[0]), atol=1e-12)


@pytest.mark.parametrize(("kwargs", "fragments"), [
    ({"points": [[0, 0, 1]], "speed": 1.0}, ("at least 2", "1")),
    ({"points": [[0, 0, 1], [0, 0, math.nan]], "speed": 1.0}, ("points[1]", "nan")),
    ({"points": [[0, 0, 1], [0, 1]], "speed": 1.0}, ("points[1]", "[0.0, 1.0]")),
    ({"points": [[0, 0, 1], [0, 0, 1], [1, 0, 1]], "speed": 1.0}, ("coincide", "0 and 1")),
    ({"points": P.tolist()}, ("timing", "speed")),
    ({"points": P.tolist(), "speed": -1.0}, ("speed", "-1.0")),
    ({"points": P.tolist(), "durations": [1.0, 2.0]}, ("durations", "2 entries", "3 legs")),
    ({"points": P.tolist(), "durations": [1.0, 0.0, 1.0]}, ("durations[1]", "0.0")),
    ({"points": P.tolist(), "durations": [1.0, 1.0, 1.0], "speed": 2.0}, ("speed",)),
    ({"points": P.tolist(), "speed": 1.0, "duration": 3.0}, ("duration 3.0", "disagrees")),
    ({"points": P.tolist(), "speed": 1.0, "mode": "spline"}, ("mode", "'spline'")),
])
def test_bad_waypoints(kwargs, fragments):
    with raises(ConfigError, *fragments):
        WaypointTrajectory(**kwargs)


# -- samples and CSV -----------------------------------------------------------------------------
def cubic(t):
    """An exact cubic per coordinate: the not-a-knot spline reproduces it exactly."""
    t = np.asarray(t, dtype=float)
    return np.stack([0.1 + 0.2 * t - 0.03 * t**3, 0.5 * t**2 - 0.1 * t**3, 1.0 + 0.01 * t**3], axis=-1)


def dcubic(t):
    return np.array([0.2 - 0.09 * t**2, t - 0.3 * t**2, 0.03 * t**2])


def test_samples_spline_reproduces_a_cubic():
    t = np.sort(np.r_[0.0, np.random.default_rng(1).uniform(0, 4, 12), 4.0])
    traj = from_samples(t, cubic(t))
    assert traj.duration == 4.0 and traj.breakpoints == ()
    ref = traj.reference(cubic(0.0))
    for tt in np.linspace(0, 4, 23):
        np.testing.assert_allclose(ref(tt)[0], cubic(tt), atol=1e-12)
        if tt < 4:
            np.testing.assert_allclose(ref(tt)[1], dcubic(tt), atol=1e-11)


def test_samples_with_a_velocity_jump_are_split_there():
    t = np.linspace(0, 2, 21)
    pts = np.where(t[:, None] <= 1.0, np.c_[t, 0 * t, 0 * t], np.c_[1 + 0 * t, t - 1, 0 * t])  # an L at t = 1
    smooth = from_samples(t, pts).reference(pts[0])
    split = from_samples(t, pts, velocity_jumps=[1.0])
    assert split.breakpoints == (1.0,)
    ref = split.reference(pts[0])
    np.testing.assert_allclose(ref(1.0, -1)[1], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(ref(1.0, 1)[1], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(ref(0.55)[0], [0.55, 0, 0], atol=1e-12)  # each piece is exact
    assert np.linalg.norm(smooth(0.95)[0] - [0.95, 0, 0]) > 1e-4  # one spline through the corner rings
    with raises(ConfigError, "0.55", "not an inner sample time"):
        from_samples(t, pts, velocity_jumps=[0.55])


def test_csv_round_trip(tmp_path):
    t = np.linspace(0, 3, 31)
    f = write_csv(tmp_path / "path.csv", t, cubic(t))
    traj = from_csv(f)
    assert isinstance(traj, SampledTrajectory) and traj.source == str(f)
    np.testing.assert_array_equal(np.array(traj.t), t)
    np.testing.assert_array_equal(np.array(traj.points), cubic(t))
    d = traj.to_dict()
    assert d["n_samples"] == 31 and d["t_range"] == [0.0, 3.0] and "points" not in d and len(d["samples_sha256"]) == 16
    # header-less, with comments and blank lines
    g = tmp_path / "plain.csv"
    g.write_text("# my path\n\n" + "\n".join(f"{a}, {b}, {c}, {e}" for a, (b, c, e) in zip(t, cubic(t), strict=True)))
    np.testing.assert_array_equal(np.array(from_csv(g).points), np.array(traj.points))
    assert make_trajectory(str(f)) == traj


@pytest.mark.parametrize(("rows", "fragments"), [
    (["t,x,y,z", "0,0,0,1", "1,0,0,1", "2,0,0,1"], ("at least 4", "3")),
    (["0,0,0,1", "1,0,nan,1", "2,0,0,1", "3,0,0,1"], ("sample 1", "not finite", "nan")),
    (["0,0,0,1", "1,0,inf,1", "2,0,0,1", "3,0,0,1"], ("sample 1", "inf")),
    (["0,0,0,1", "1,0,0,1", "1,0,0,1", "3,0,0,1"], ("increase strictly", "sample 2", "t = 1.0")),
    (["0,0,0,1", "2,0,0,1", "1,0,0,1", "3,0,0,1"], ("increase strictly", "t = 1.0", "t = 2.0")),
    (["0.5,0,0,1", "1,0,0,1", "2,0,0,1", "3,0,0,1"], ("first sample time must be 0", "0.5")),
    (["0,0,0,1", "1,0,0", "2,0,0,1", "3,0,0,1"], (":2:", "4 values", "got 3")),
    (["0,0,0,1", "1,0,zero,1", "2,0,0,1", "3,0,0,1"], (":2:", "1,0,zero,1")),
])
def test_bad_csv(tmp_path, rows, fragments):
    f = tmp_path / "bad.csv"
    f.write_text("\n".join(rows) + "\n")
    with raises(ConfigError, str(f), *fragments):
        from_csv(f)


def test_missing_csv(tmp_path):
    with raises(ConfigError, "cannot read", "nope.csv"):
        make_trajectory(str(tmp_path / "nope.csv"))


# -- callables -----------------------------------------------------------------------------------
def helix(t):
    return np.array([0.3 * math.cos(t), 0.3 * math.sin(t), 1.0 + 0.05 * t])


def helix_pair(t):
    return helix(t), np.array([-0.3 * math.sin(t), 0.3 * math.cos(t), 0.05])


def test_callable_position_only_has_a_numeric_velocity():
    traj = from_callable(helix, duration=4.0)
    assert isinstance(traj, CallableTrajectory) and traj.breakpoints == ()
    ref = traj.reference(helix(0.0))
    for t in [0.0, 5e-4, 0.002, 1.3, 3.999, 4.0]:  # ends use one-sided differences (f only called on [0, D])
        np.testing.assert_allclose(ref(t, -1 if t == 4.0 else 1)[0], helix(t), atol=0)
        np.testing.assert_allclose(ref(t, -1 if t == 4.0 else 1)[1], helix_pair(t)[1], atol=1e-10)
    assert traj.to_dict()["function"].endswith(":helix")


def test_callable_pair_is_used_as_is():
    ref = from_callable(helix_pair, duration=4.0).reference(helix(0.0))
    for t in (0.3, 2.0):
        np.testing.assert_array_equal(ref(t)[1], helix_pair(t)[1])


def test_callable_velocity_jumps_are_one_sided():
    def corner(t):  # along x, then along y from t = 1
        return np.array([min(t, 1.0), max(t - 1.0, 0.0), 1.0])

    traj = from_callable(corner, duration=2.0, velocity_jumps=[1.0])
    ref = traj.reference(corner(0.0))
    np.testing.assert_allclose(ref(1.0, -1)[1], [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(ref(1.0, 1)[1], [0, 1, 0], atol=1e-9)
    np.testing.assert_allclose(ref(0.9995)[1], [1, 0, 0], atol=1e-9)  # near the jump: one-sided stencil
    with raises(ConfigError, "velocity_jumps", "(0, 2) s"):
        from_callable(corner, duration=2.0, velocity_jumps=[2.0])


@pytest.mark.parametrize(("fn", "fragments"), [
    (lambda t: [0.0, 1.0], ("must return a position", "[0.0, 1.0]")),
    (lambda t: np.zeros((3, 2)), ("must return a position",)),
    (lambda t: (np.zeros(3), np.zeros(2)), ("velocity",)),
    (lambda t: np.array([0.0, math.nan, 1.0]) if t > 1 else np.zeros(3), ("t=", "nan")),
    (lambda t: "abc", ("must return a position", "'abc'")),
    (lambda t: 1 / 0, ("raised ZeroDivisionError", "t=0.0")),
    (lambda t: np.zeros(3) if t < 1 else (np.zeros(3), np.zeros(3)), ("position at some times",)),
    ("not callable", ("function must be callable",)),
])
def test_bad_callable(fn, fragments):
    with raises(ConfigError, *fragments):
        from_callable(fn, duration=2.0)


# -- the start check -----------------------------------------------------------------------------
def test_absolute_trajectory_must_start_at_r0():
    traj = from_waypoints(P, speed=1.0)
    r0 = P[0] + [0.0, 0.3, 0.4]
    with raises(ConfigError, "0.5 m from", "start='shift'", "(0, 0, 1)") as ei:
        traj.reference(r0)
    assert ei.value.name == "start" and ei.value.value == pytest.approx(0.5)
    ref = from_waypoints(P, speed=1.0, start="shift").reference(r0)
    np.testing.assert_allclose(ref(0.0)[0], r0, atol=1e-15)
    np.testing.assert_allclose(ref(traj.duration)[0], P[-1] + [0.0, 0.3, 0.4], atol=1e-12)
    from_waypoints(P, speed=1.0, start_tol=0.6).reference(r0)  # within the tolerance
    with raises(ConfigError, "start", "'move'"):
        from_waypoints(P, speed=1.0, start="move")


# -- specifications ------------------------------------------------------------------------------
def test_module_function_spec(tmp_path, monkeypatch):
    src = textwrap.dedent("""
        import math
        import numpy as np
        from wdcmm_qp import VTrajectory

        def wave(t):
            return np.array([0.1 * t, 0.05 * math.sin(t), 1.0])

        FAST_V = VTrajectory(duration=4.0)
        CONST = 3
    """)
    (tmp_path / "my_paths.py").write_text(src)
    monkeypatch.syspath_prepend(str(tmp_path))
    traj = make_trajectory("my_paths:wave", duration=2.0, phi0=0.3)
    assert isinstance(traj, CallableTrajectory) and traj.duration == 2.0 and traj.phi0 == 0.3
    same = make_trajectory(f"{tmp_path / 'my_paths.py'}:wave", duration=2.0)
    np.testing.assert_array_equal(same.reference([0, 0, 1]).path(1.0)[0], [0.1, 0.05 * math.sin(1.0), 1.0])
    v = make_trajectory("my_paths:FAST_V", length=1.0)
    assert v.name == "v" and (v.duration, v.length) == (4.0, 1.0)
    assert make_trajectory("wdcmm_qp.trajectories:VTrajectory", duration=3.0).duration == 3.0
    with raises(ConfigError, "duration", "my_paths:wave"):
        make_trajectory("my_paths:wave")
    with raises(ConfigError, "no attribute", "nope"):
        make_trajectory("my_paths:nope", duration=1.0)
    with raises(ConfigError, "cannot import", "no_such_module"):
        make_trajectory("no_such_module:f", duration=1.0)
    with raises(ConfigError, "neither a function nor a Trajectory"):
        make_trajectory("my_paths:CONST")
    with raises(ConfigError, "no Python file"):
        make_trajectory(f"{tmp_path / 'missing.py'}:wave", duration=1.0)


def test_unknown_spec_and_parameter():
    with raises(ConfigError, "'square'", "circle", "v", "waypoints", ".csv", "module:function") as ei:
        make_trajectory("square")
    assert ei.value.name == "task" and ei.value.value == "square"
    with raises(ConfigError, "wobble"):
        make_trajectory("waypoints", points=P.tolist(), speed=1.0, wobble=2)
    with raises(ConfigError, "sense", "'left'", "'cw'"):
        make_trajectory("circle", sense="left")
    with raises(ConfigError, "timing", "'whole'"):
        make_trajectory("v", timing="whole")


@pytest.mark.parametrize("kw", [{}, {"sense": "ccw", "radius": 0.7, "duration": 11.0, "scaling": "quintic"}])
def test_circle_reference_is_its_vector_formula_to_the_bit(kw):
    """The circle's evaluator works on Python floats; it gives the very floats of the formula on
    numpy vectors, r_d = r0 + R ((cos a - 1) u + sin a w), v_d = R a' (cos a w - sin a u)."""

    from wdcmm_qp.trajectories import CircleTrajectory
    from wdcmm_qp.trajectories.timing import time_scaling

    task = CircleTrajectory(**kw)
    r0 = np.array([0.3, -0.2, 0.9])
    ref = task.reference(r0)
    R, D = task.radius, task.duration
    _, u, w = task.frame()
    turn = 2 * math.pi if task.sense == "ccw" else -2 * math.pi
    for t in np.r_[np.random.default_rng(0).uniform(0.0, D, 2000), 0.0, D]:
        for side in (1, -1):
            s, sd = time_scaling(task.scaling, float(t), D, side)
            ca, sa = math.cos(turn * s), math.sin(turn * s)
            r_d, v_d = ref(float(t), side)
            assert np.array_equal(r_d, r0 + R * ((ca - 1.0) * u + sa * w))
            assert np.array_equal(v_d, R * (turn * sd) * (ca * w - sa * u))
