"""The paper's references at many times in one call, bit for bit the values of the one-time calls.

A compiled RK4 run needs the reference at every stage of every step (:func:`wdcmm_qp.kernels.trajectory.schedule`,
three per step); calling :class:`~.base.Reference` once per stage costs more than the compiled loop
itself. :func:`time_scaling_many`, :func:`circle_many` and :func:`polyline_many` evaluate arrays of
times with the same floating-point operations in the same order as :func:`.timing.time_scaling`,
:class:`.paper.CircleTrajectory`'s evaluator and :class:`.polyline.Polyline`: the elementwise
``+ - * /`` of numpy are the IEEE operations of Python floats, while ``sin``, ``cos`` and ``**`` are
taken from :mod:`math` and Python's ``float.__pow__`` element by element (numpy's own ``sin`` and
``square`` may round differently), so a run's arrays do not change.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

BatchEvaluator = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""``(t (N,), side (N,)) -> (r_d (N, 3) [m], v_d (N, 3) [m/s])`` on [0, D]."""


def _each(fn: Callable[[float], float], x: np.ndarray) -> np.ndarray:
    """``fn`` of :mod:`math` applied to every entry (the values of the one-time calls)."""
    return np.fromiter(map(fn, x.tolist()), dtype=float, count=x.size)


def time_scaling_many(kind: str, t: np.ndarray, T: float | np.ndarray, side: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """s(t) and s'(t) [1/s] of :func:`.timing.time_scaling` at every t [s] (``T`` [s] a scalar or per entry)."""
    t = np.asarray(t, dtype=float)
    Tt = np.broadcast_to(np.asarray(T, dtype=float), t.shape)
    if kind == "sin2":
        s = _each(lambda x: math.sin(x) ** 2, math.pi * t / (2 * Tt))
        sd = math.pi / (2 * Tt) * _each(math.sin, math.pi * t / Tt)
    else:
        u = t / Tt
        if kind == "quintic":
            s = _each(lambda v: 10 * v**3 - 15 * v**4 + 6 * v**5, u)
            sd = _each(lambda v: 30 * v**2 - 60 * v**3 + 30 * v**4, u) / Tt
        else:
            s, sd = u, 1.0 / Tt
    before = (t < 0.0) | ((t == 0.0) & (side < 0))
    after = ~before & ((t > Tt) | ((t == Tt) & (side > 0)))
    s = np.where(before, 0.0, np.where(after, 1.0, s))
    sd = np.where(before | after, 0.0, sd)
    return s, sd


def circle_many(r0: np.ndarray, u: np.ndarray, w: np.ndarray, radius: float, turn: float, duration: float,
                scaling: str) -> BatchEvaluator:
    """The batch form of the circle's evaluator ``r_d = c + R (cos a u + sin a w)``, ``a = turn s(t)``."""
    R, D = radius, duration
    x0, u0, w0 = (np.asarray(v, dtype=float).reshape(3, 1) for v in (r0, u, w))

    def many(t: np.ndarray, side: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s, sd = time_scaling_many(scaling, t, D, side)
        a, ad = turn * s, turn * sd
        ca, sa = _each(math.cos, a), _each(math.sin, a)
        c1, Rad = ca - 1.0, R * ad
        return (x0 + R * (c1 * u0 + sa * w0)).T, (Rad * (ca * w0 - sa * u0)).T

    return many


def polyline_many(points: np.ndarray, legs: np.ndarray, units: np.ndarray, cum: np.ndarray, knots: np.ndarray,
                  timing: str, duration: float, scaling: str) -> BatchEvaluator:
    """The batch form of :class:`.polyline.Polyline` (the leg of each t chosen as its ``leg`` does)."""
    n_legs = len(legs)
    total = cum[-1]

    def many(t: np.ndarray, side: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = np.where(side > 0, np.searchsorted(knots, t, side="right"), np.searchsorted(knots, t, side="left")) - 1
        k = np.clip(k, 0, n_legs - 1)
        if timing == "stop":
            s, sd = time_scaling_many(scaling, t - knots[k], knots[k + 1] - knots[k], side)
            return points[k] + s[:, None] * legs[k], sd[:, None] * legs[k]
        s, sd = time_scaling_many(scaling, t, duration, side)
        arc = s * total - cum[k]
        return points[k] + arc[:, None] * units[k], (sd * total)[:, None] * units[k]

    return many
