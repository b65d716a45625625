"""``Reference.many`` and the batch schedule of the compiled RK4 runs: bit for bit the values of the
one-time calls ``ref(t, side)`` (the reference of the Python loop), at every time and side."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wdcmm_qp.kernels.trajectory import schedule
from wdcmm_qp.paper.readings import READINGS
from wdcmm_qp.simulator import _grid
from wdcmm_qp.trajectories import CircleTrajectory, VTrajectory, time_scaling
from wdcmm_qp.trajectories.batch import time_scaling_many

R0 = np.array([0.31, -0.27, 0.93])


def _times(D: float, extra: tuple[float, ...] = ()) -> np.ndarray:
    """Random times in [0, D], the ends, the breakpoints, and times outside [0, D]."""
    rng = np.random.default_rng(7)
    return np.r_[rng.uniform(0.0, D, 4000), 0.0, D, -1.0, D + 0.5, np.nextafter(D, 0), 5e-324, extra,
                 np.arange(0.0, D, D / 997)]


def _one_by_one(ref, t, side):
    rv = [ref(float(a), int(b)) for a, b in zip(t, side, strict=True)]
    return np.array([r for r, _ in rv]), np.array([v for _, v in rv])


@pytest.mark.parametrize("kind", ["sin2", "quintic", "linear"])
def test_time_scaling_many_is_bit_identical(kind):
    t = _times(7.5)
    for side in (1, -1):
        s, sd = time_scaling_many(kind, t, 7.5, np.full(t.shape, side))
        one = np.array([time_scaling(kind, float(x), 7.5, side) for x in t])
        assert np.array_equal(s, one[:, 0]) and np.array_equal(sd, one[:, 1])


CASES = [
    CircleTrajectory(),
    CircleTrajectory(sense="cw", centre_frame="platform", tilt_axis="tangent", scaling="quintic", duration=12.0),
    CircleTrajectory(scaling="linear", radius=0.4, tilt=-0.3, centre_angle=1.1),
    VTrajectory(),
    VTrajectory(timing="corners"),
    VTrajectory(timing="corners", scaling="linear", opening=0.4),
    VTrajectory(scaling="quintic", duration=9.0),
]


@pytest.mark.parametrize("task", CASES, ids=lambda c: f"{c.name}-{c.scaling}-{getattr(c, 'timing', '')}")
def test_reference_many_is_bit_identical(task):
    ref = task.reference(R0)
    assert ref._evaluate_many is not None  # the batch form, not the per-call fallback
    t = _times(task.duration, ref.breakpoints)
    for side in (np.ones(t.size, dtype=int), -np.ones(t.size, dtype=int)):
        r, v = ref.many(t, side)
        r1, v1 = _one_by_one(ref, t, side)
        assert np.array_equal(r, r1) and np.array_equal(v, v1)


def test_reference_many_without_batch_form_calls_each_time():
    task = CircleTrajectory()
    ref = task.reference(R0)
    calls = []
    plain = type(ref)(lambda t, side: (calls.append(t) or ref(t, side)), task.duration)
    t = _times(task.duration)[:50]
    r, v = plain.many(t, np.ones(t.size, dtype=int))
    r1, v1 = _one_by_one(ref, t, np.ones(t.size, dtype=int))
    assert np.array_equal(r, r1) and np.array_equal(v, v1) and calls


def _schedules(task, dt):
    ref = task.reference(R0)
    times, inner = _grid(task.duration, max(1, int(round(task.duration / dt))), ref.breakpoints)
    fast = schedule(ref, times, inner, ref.breakpoints)
    slow = schedule(lambda t, side=1: ref(t, side), times, inner, ref.breakpoints)  # one call a time
    return fast, slow, inner


@pytest.mark.parametrize("dt", [0.01, 0.03, 0.7])
@pytest.mark.parametrize("task", [*CASES, *(rd.trajectory(k) for rd in READINGS.values() for k in ("circle", "v"))])
def test_schedule_batch_equals_one_call_a_time(task, dt):
    fast, slow, _ = _schedules(task, dt)
    assert np.array_equal(fast.H, slow.H) and np.array_equal(fast.ROW, slow.ROW) and fast.n_rows == slow.n_rows
    assert np.array_equal(fast.REF, slow.REF)


def test_schedule_splits_at_a_breakpoint_inside_a_step():
    task = VTrajectory(timing="corners", duration=20.0)
    fast, slow, inner = _schedules(task, 0.03)  # the corner at 10 s falls inside a step
    assert inner and np.count_nonzero(fast.ROW < 0) == sum(len(v) for v in inner.values())
    assert np.array_equal(fast.REF, slow.REF) and np.array_equal(fast.H, slow.H)
    j = int(np.flatnonzero(fast.ROW < 0)[0])  # the sub-step that starts at the corner
    ref = task.reference(R0)
    bp = ref.breakpoints[0]
    assert math.isclose(bp, float(np.sum(fast.H[:j])), rel_tol=0, abs_tol=1e-12)
    assert np.array_equal(fast.REF[j, 3:6], ref(bp, 1)[1]) and np.array_equal(fast.REF[j - 1, 15:18], ref(bp, -1)[1])
    assert not np.allclose(ref(bp, 1)[1], ref(bp, -1)[1])  # the velocity jumps there


def test_a_subclass_with_its_own_evaluator_is_not_batched_as_its_parent():
    from dataclasses import dataclass

    @dataclass(frozen=True, kw_only=True)
    class Slower(CircleTrajectory):
        def _evaluator(self, r0):
            ev = super()._evaluator(r0)
            return lambda t, side: ev(0.5 * t, side)

    task = Slower()
    ref = task.reference(R0)
    assert ref._evaluate_many is None
    t = _times(task.duration)[:200]
    r, v = ref.many(t, np.ones(t.size, dtype=int))
    r1, v1 = _one_by_one(ref, t, np.ones(t.size, dtype=int))
    assert np.array_equal(r, r1) and np.array_equal(v, v1)
    assert not np.array_equal(r, CircleTrajectory().reference(R0).many(t, np.ones(t.size, dtype=int))[0])


def test_reference_many_takes_one_side_for_all_times():
    ref = VTrajectory(timing="corners").reference(R0)
    t = _times(20.0, ref.breakpoints)
    for side in (1, -1):
        r, v = ref.many(t, side)
        r1, v1 = _one_by_one(ref, t, np.full(t.size, side))
        assert np.array_equal(r, r1) and np.array_equal(v, v1)
    r, v = ref.many(t)
    assert np.array_equal(v, _one_by_one(ref, t, np.ones(t.size, dtype=int))[1])
