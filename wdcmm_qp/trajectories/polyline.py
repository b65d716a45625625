"""Straight legs between points, timed leg by leg or as one motion along the whole polyline.

Two timings (``s`` a timing law of :mod:`.timing`):

* ``"stop"``: leg k runs from P_k to P_k+1 in its own duration T_k with ``s``; with a rest-to-rest
  law the motion stops for an instant at every inner point.
* ``"corners"``: one law over the total length L and the total duration D: the arc length
  travelled is ``L s(t)``, so the inner points are passed at speed and the desired velocity
  changes direction there (a jump: a breakpoint).
"""

from __future__ import annotations

import bisect

import numpy as np

from ..errors import ConfigError
from .base import velocity_jumps
from .batch import polyline_many
from .timing import inverse_time_scaling, time_scaling, time_scaling_acceleration

TIMINGS = ("stop", "corners")


class Polyline:
    """Evaluator ``(t, side) -> (r_d, v_d)`` of a timed polyline.

    Args:
        points: (m + 1, 3) corner points [m], consecutive ones distinct.
        timing: ``"stop"`` or ``"corners"``.
        leg_durations: (m,) durations of the legs [s] (``"stop"``); for ``"corners"`` only their sum is used.
        scaling: the timing law's name.
    """

    def __init__(self, points: np.ndarray, timing: str, leg_durations: np.ndarray, scaling: str) -> None:
        self.points = np.asarray(points, dtype=float)
        self.timing = timing
        self.scaling = scaling
        legs = np.diff(self.points, axis=0)
        self.lengths = np.linalg.norm(legs, axis=1)
        if np.any(self.lengths <= 0.0):
            k = int(np.argmin(self.lengths))
            raise ConfigError(f"points {k} and {k + 1} coincide at {self.points[k].tolist()}: every leg "
                              "needs a nonzero length", name="points", value=self.points[k].tolist())
        self.legs = legs
        self.units = legs / self.lengths[:, None]
        self.cum = np.r_[0.0, np.cumsum(self.lengths)]
        self.duration = float(np.sum(leg_durations))
        if timing == "stop":
            self.knots = np.r_[0.0, np.cumsum(leg_durations)]
        else:
            total = self.cum[-1]
            self.knots = np.array([inverse_time_scaling(scaling, c / total, self.duration) for c in self.cum])
            self.knots[0], self.knots[-1] = 0.0, self.duration
        self.knot_list = self.knots.tolist()

    def leg(self, t: float, side: int) -> int:
        """Index of the leg that holds at t (the later one at an inner point for side +1)."""
        k = (bisect.bisect_right if side > 0 else bisect.bisect_left)(self.knot_list, t) - 1
        return min(max(k, 0), len(self.lengths) - 1)

    def __call__(self, t: float, side: int = 1) -> tuple[np.ndarray, np.ndarray]:
        k = self.leg(t, side)
        if self.timing == "stop":
            T = self.knots[k + 1] - self.knots[k]
            s, sd = time_scaling(self.scaling, t - self.knots[k], T, side)
            return self.points[k] + s * self.legs[k], sd * self.legs[k]
        s, sd = time_scaling(self.scaling, t, self.duration, side)
        arc = s * self.cum[-1] - self.cum[k]
        return self.points[k] + arc * self.units[k], sd * self.cum[-1] * self.units[k]

    def many(self, t: np.ndarray, side: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """r_d (N, 3) [m] and v_d (N, 3) [m/s] at the times t (N,) with sides ``side`` (N,): the values
        of the one-time calls (:mod:`.batch`)."""
        return polyline_many(self.points, self.legs, self.units, self.cum, self.knots, self.timing,
                             self.duration, self.scaling)(np.asarray(t, dtype=float), np.asarray(side))

    def acceleration(self, t: float, side: int = 1) -> np.ndarray:
        """r_d''(t) [m/s^2]: ``s'' P_k P_k+1`` (``"stop"``), ``s'' L u_k`` (``"corners"``)."""
        k = self.leg(t, side)
        if self.timing == "stop":
            T = self.knots[k + 1] - self.knots[k]
            return time_scaling_acceleration(self.scaling, t - self.knots[k], T, side) * self.legs[k]
        return time_scaling_acceleration(self.scaling, t, self.duration, side) * self.cum[-1] * self.units[k]

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Inner knot times where the one-sided velocities differ [s]."""
        return velocity_jumps(self, self.knots[1:-1])

    @property
    def acceleration_breakpoints(self) -> tuple[float, ...]:
        """Inner knot times where the one-sided accelerations (or velocities) differ [s]."""
        return velocity_jumps(lambda t, side: (self.points[0], self.acceleration(t, side)), self.knots[1:-1])
