"""A trajectory through waypoints: smooth through them, stopping at each, or turning at speed.

Modes:

* ``"smooth"``: a C2 cubic spline through the points at their knot times, at rest at both ends
  (scipy ``CubicSpline`` with clamped ends); no breakpoints.
* ``"stop"``: straight legs, each with its own timing law, stopping at every waypoint (with a
  rest-to-rest law; with ``scaling="linear"`` the velocity jumps at every waypoint).
* ``"corners"``: straight legs, one timing law over the whole length, every inner waypoint
  passed at speed (the velocity changes direction there: breakpoints).

Timing: per-leg ``durations`` [s], an average ``speed`` [m/s] (leg k lasts length_k / speed) or a
total ``duration`` [s] (shared by the legs in proportion to their lengths). ``"corners"`` takes
a speed or a duration only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..infra.suggest import checked_keywords
from .base import AbsoluteTrajectory, Accelerator, Evaluator, check_choice, check_number
from .polyline import Polyline
from .timing import check_scaling

MODES = ("smooth", "stop", "corners")


def as_points(points: Any, name: str = "points", *, minimum: int = 2) -> np.ndarray:
    """``points`` as an (m, 3) array of finite floats with m >= ``minimum``, or a ConfigError naming the bad row."""
    try:
        rows = [tuple(float(v) for v in p) for p in points]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a list of [x, y, z] points [m], got {points!r}: {exc}",
                          name=name, value=points) from None
    for k, row in enumerate(rows):
        if len(row) != 3 or not all(math.isfinite(v) for v in row):
            raise ConfigError(f"{name}[{k}] must be 3 finite numbers [x, y, z] [m], got {list(row)}",
                              name=name, value=list(row))
    if len(rows) < minimum:
        raise ConfigError(f"{name} needs at least {minimum} points, got {len(rows)}", name=name, value=len(rows))
    return np.array(rows, dtype=float).reshape(len(rows), 3)


@checked_keywords
@dataclass(frozen=True, kw_only=True)
class WaypointTrajectory(AbsoluteTrajectory):
    """Through the given world points [m] (the first one is the start; see ``start``).

    Attributes:
        points: the waypoints [m], at least 2, consecutive ones distinct.
        mode: ``"smooth"``, ``"stop"`` or ``"corners"``.
        durations: per-leg durations [s] (not with ``"corners"``).
        speed: average speed [m/s].
        duration: total duration [s]; set to the total when the timing is given otherwise.
        scaling: timing law of ``"stop"`` and ``"corners"`` (:mod:`.timing`).
    """

    points: tuple[tuple[float, float, float], ...]
    mode: str = "smooth"
    durations: tuple[float, ...] | None = None
    speed: float | None = None
    duration: float | None = None  # type: ignore[assignment]  # a float after __post_init__
    scaling: str = "sin2"
    name: str = field(default="waypoints", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice("mode", self.mode, MODES)
        check_scaling(self.scaling)
        pts = as_points(self.points)
        self._set("points", tuple(tuple(p) for p in pts.tolist()))
        lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if np.any(lengths <= 0.0):
            k = int(np.argmin(lengths))
            raise ConfigError(f"waypoints {k} and {k + 1} coincide at {pts[k].tolist()}: every leg needs a "
                              "nonzero length", name="points", value=pts[k].tolist())
        legs = self._leg_durations(lengths)
        total = float(np.sum(legs))
        if self.duration is not None and abs(check_number("duration", self.duration) - total) > 1e-9 * total:
            raise ConfigError(f"duration {self.duration!r} s disagrees with the legs' timing ({total:.12g} s); "
                              "give one of durations, speed, duration", name="duration", value=self.duration)
        self._set("duration", total)
        self._set("_legs", legs)

    def _leg_durations(self, lengths: np.ndarray) -> np.ndarray:
        given = [k for k in ("durations", "speed") if getattr(self, k) is not None]
        if not given and self.duration is None:
            raise ConfigError("waypoints need a timing: durations (per leg) [s], speed [m/s] or duration [s]",
                              name="duration", value=None)
        if self.durations is not None:
            if self.mode == "corners":
                raise ConfigError("mode 'corners' runs one timing law over the whole path: give speed or "
                                  "duration, not per-leg durations", name="durations", value=self.durations)
            try:
                legs = np.array([check_number(f"durations[{k}]", v) for k, v in enumerate(self.durations)])
            except TypeError:
                raise ConfigError(f"durations must be a list of positive numbers [s], got {self.durations!r}",
                                  name="durations", value=self.durations) from None
            if len(legs) != len(lengths):
                raise ConfigError(f"durations has {len(legs)} entries for {len(lengths)} legs",
                                  name="durations", value=list(self.durations))
            self._set("durations", tuple(legs.tolist()))
            if self.speed is not None:
                raise ConfigError("give per-leg durations or a speed, not both", name="speed", value=self.speed)
            return legs
        if self.speed is not None:
            return lengths / check_number("speed", self.speed)
        return lengths / lengths.sum() * check_number("duration", self.duration)

    @property
    def knot_times(self) -> tuple[float, ...]:
        """Times at which the waypoints are reached [s]."""
        if self.mode == "smooth":
            return tuple(np.r_[0.0, np.cumsum(self._legs)].tolist())  # type: ignore[attr-defined]
        return tuple(self._polyline().knots.tolist())

    def _polyline(self) -> Polyline:
        return Polyline(np.array(self.points), self.mode, self._legs, self.scaling)  # type: ignore[attr-defined]

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return () if self.mode == "smooth" else self._polyline().breakpoints

    def _absolute_evaluator(self) -> Evaluator:
        if self.mode != "smooth":
            return self._polyline()
        spline = self._spline()
        dspline = spline.derivative()
        return lambda t, side: (spline(t), dspline(t))

    def _spline(self) -> Any:
        from scipy.interpolate import CubicSpline

        knots = np.r_[0.0, np.cumsum(self._legs)]  # type: ignore[attr-defined]
        return CubicSpline(knots, np.array(self.points), axis=0, bc_type="clamped")

    @property
    def acceleration_breakpoints(self) -> tuple[float, ...]:
        return () if self.mode == "smooth" else self._polyline().acceleration_breakpoints

    def _absolute_accelerator(self) -> Accelerator:
        """The spline's second derivative (``"smooth"``, C2: no jumps) or the legs' (analytic)."""
        if self.mode != "smooth":
            return self._polyline().acceleration
        d2 = self._spline().derivative(2)
        return lambda t, side: d2(t)

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        d.pop("_legs", None)
        return d
