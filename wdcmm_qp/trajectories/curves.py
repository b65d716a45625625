"""Two closed-form curves relative to r0: a helix and a Lissajous figure in a tilted plane.

Both are driven by a phase ``a(t) = 2 pi s(t)`` with a timing law s(t) (:mod:`.timing`), so they
start and end at rest and have analytic velocity and acceleration (no breakpoints). Like the
paper's circle they start at the initial end-effector position r0 by construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..infra.suggest import checked_keywords
from .base import Accelerator, Evaluator, Trajectory, check_number
from .timing import check_scaling, time_scaling, time_scaling_acceleration


def _horizontal(angle: float) -> tuple[np.ndarray, np.ndarray]:
    """The horizontal unit vector at ``angle`` from world x [rad] and its left normal."""
    e = np.array([math.cos(angle), math.sin(angle), 0.0])
    return e, np.array([-e[1], e[0], 0.0])


def _phase(scaling: str, t: float, D: float, side: int, cycles: float) -> tuple[float, float, float]:
    """a, a' [rad/s], a'' [rad/s^2] of ``a = 2 pi cycles s(t)``."""
    s, sd = time_scaling(scaling, t, D, side)
    k = 2 * math.pi * cycles
    return k * s, k * sd, k * time_scaling_acceleration(scaling, t, D, side)


@checked_keywords
@dataclass(frozen=True, kw_only=True)
class HelixTrajectory(Trajectory):
    """A helix with a vertical axis: ``turns`` turns of radius R while rising by ``rise`` [m].

    With e_r the horizontal unit vector from the axis to r0 (at ``centre_angle`` + pi from world x),
    e_t = e_z x e_r and ``a = 2 pi turns s(t)``:
    ``r_d = r0 + R ((cos a - 1) e_r + sin a e_t) + rise s(t) e_z``.

    Attributes:
        duration: D [s].
        radius: R [m].
        turns: number of turns (> 0).
        rise: height gained over the path [m] (negative: descending).
        centre_angle: direction from r0 to the axis, from world x [rad].
        scaling: timing law (:mod:`.timing`).
    """

    duration: float = 30.0
    radius: float = 0.3
    turns: float = 2.0
    rise: float = 0.6
    centre_angle: float = math.pi
    scaling: str = "sin2"
    name: str = field(default="helix", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        for key in ("duration", "radius", "turns"):
            self._set(key, check_number(key, getattr(self, key)))
        for key in ("rise", "centre_angle"):
            self._set(key, check_number(key, getattr(self, key), positive=False))
        check_scaling(self.scaling)

    def _axes(self) -> tuple[np.ndarray, np.ndarray]:
        to_axis, left = _horizontal(self.centre_angle)
        return -to_axis, -left  # e_r (axis -> r0) and e_t = e_z x e_r

    def _evaluator(self, r0: np.ndarray) -> Evaluator:
        R, h, D, sc, n = self.radius, self.rise, self.duration, self.scaling, self.turns
        e_r, e_t = self._axes()
        e_z = np.array([0.0, 0.0, 1.0])

        def ev(t: float, side: int) -> tuple[np.ndarray, np.ndarray]:
            a, ad, _ = _phase(sc, t, D, side, n)
            ca, sa = math.cos(a), math.sin(a)
            s = a / (2 * math.pi * n)
            sd = ad / (2 * math.pi * n)
            return (r0 + R * ((ca - 1.0) * e_r + sa * e_t) + h * s * e_z,
                    R * ad * (-sa * e_r + ca * e_t) + h * sd * e_z)

        return ev

    def _accelerator(self, r0: np.ndarray) -> Accelerator:
        """``r_d'' = R a'' (-sin a e_r + cos a e_t) - R a'^2 (cos a e_r + sin a e_t) + rise s'' e_z``."""
        R, h, D, sc, n = self.radius, self.rise, self.duration, self.scaling, self.turns
        e_r, e_t = self._axes()
        e_z = np.array([0.0, 0.0, 1.0])

        def acc(t: float, side: int) -> np.ndarray:
            a, ad, add = _phase(sc, t, D, side, n)
            ca, sa = math.cos(a), math.sin(a)
            return (R * add * (-sa * e_r + ca * e_t) - R * ad * ad * (ca * e_r + sa * e_t)
                    + h * add / (2 * math.pi * n) * e_z)

        return acc


@checked_keywords
@dataclass(frozen=True, kw_only=True)
class LissajousTrajectory(Trajectory):
    """A Lissajous figure in a tilted plane through r0.

    With u the horizontal unit vector at ``axis_angle`` from world x, w = cos(tilt) (e_z x u) +
    sin(tilt) e_z (the plane turned by ``tilt`` about u) and ``a = 2 pi s(t)``:
    ``r_d = r0 + A_u sin(f_u a) u + A_w sin(f_w a) w``, one period of the figure in D.

    Attributes:
        duration: D [s].
        amplitudes: (A_u, A_w) [m].
        frequencies: (f_u, f_w), positive integers (the figure closes).
        tilt: angle between the plane and the horizontal [rad].
        axis_angle: direction of u from world x [rad].
        scaling: timing law (:mod:`.timing`).
    """

    duration: float = 30.0
    amplitudes: tuple[float, float] = (0.5, 0.3)
    frequencies: tuple[int, int] = (1, 2)
    tilt: float = math.pi / 6
    axis_angle: float = 0.0
    scaling: str = "sin2"
    name: str = field(default="lissajous", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        self._set("duration", check_number("duration", self.duration))
        amps = tuple(self.amplitudes) if isinstance(self.amplitudes, (list, tuple)) else ()
        if len(amps) != 2:
            raise ConfigError(f"amplitudes must be two numbers (A_u, A_w) [m], got {self.amplitudes!r}",
                              name="amplitudes", value=self.amplitudes)
        self._set("amplitudes", tuple(check_number(f"amplitudes[{k}]", v) for k, v in enumerate(amps)))
        freqs = tuple(self.frequencies) if isinstance(self.frequencies, (list, tuple)) else ()
        if len(freqs) != 2 or not all(isinstance(f, int) and not isinstance(f, bool) and f >= 1 for f in freqs):
            raise ConfigError(f"frequencies must be two integers >= 1 (f_u, f_w), got {self.frequencies!r}",
                              name="frequencies", value=self.frequencies)
        self._set("frequencies", freqs)
        for key in ("tilt", "axis_angle"):
            self._set(key, check_number(key, getattr(self, key), positive=False))
        check_scaling(self.scaling)

    def plane(self) -> tuple[np.ndarray, np.ndarray]:
        """The unit vectors (u, w) spanning the figure's plane."""
        u, left = _horizontal(self.axis_angle)
        return u, math.cos(self.tilt) * left + math.sin(self.tilt) * np.array([0.0, 0.0, 1.0])

    def _evaluator(self, r0: np.ndarray) -> Evaluator:
        (Au, Aw), (fu, fw), D, sc = self.amplitudes, self.frequencies, self.duration, self.scaling
        u, w = self.plane()

        def ev(t: float, side: int) -> tuple[np.ndarray, np.ndarray]:
            a, ad, _ = _phase(sc, t, D, side, 1.0)
            return (r0 + Au * math.sin(fu * a) * u + Aw * math.sin(fw * a) * w,
                    ad * (Au * fu * math.cos(fu * a) * u + Aw * fw * math.cos(fw * a) * w))

        return ev

    def _accelerator(self, r0: np.ndarray) -> Accelerator:
        """``r_d'' = sum_k A_k f_k (a'' cos(f_k a) - f_k a'^2 sin(f_k a)) e_k`` over (u, w)."""
        (Au, Aw), (fu, fw), D, sc = self.amplitudes, self.frequencies, self.duration, self.scaling
        u, w = self.plane()

        def acc(t: float, side: int) -> np.ndarray:
            a, ad, add = _phase(sc, t, D, side, 1.0)
            return sum((A * f * (add * math.cos(f * a) - f * ad * ad * math.sin(f * a)) * e
                        for A, f, e in ((Au, fu, u), (Aw, fw, w))), np.zeros(3))

        return acc
