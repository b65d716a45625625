"""The paper's two paths (section IV), anchored at the initial end-effector position r0.

The paper prints the size, duration and initial state of each path but not where the circle
lies relative to the robot, which way it is traversed, about which line its plane is tilted,
nor how the V is timed; these are parameters here (docs/trajectories.md, docs/readings.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..infra.suggest import checked_keywords
from .base import Accelerator, Evaluator, Trajectory, check_choice, check_number
from .batch import BatchEvaluator, circle_many
from .polyline import TIMINGS, Polyline
from .timing import check_scaling, time_scaling, time_scaling_acceleration

CENTRE_FRAMES = ("world", "platform")
SENSES = ("ccw", "cw")
TILT_AXES = ("radial", "tangent")


@checked_keywords
@dataclass(frozen=True, kw_only=True)
class CircleTrajectory(Trajectory):
    """The paper's circle (section IV-A): radius R, plane tilted by ``tilt``, one turn from r0 in D.

    With e_r the horizontal unit vector from the centre to r0, e_t = e_z x e_r, the tilt alpha and
    ``a = +/- 2 pi s(t)`` (``sense`` ``"ccw"`` / ``"cw"`` seen from above; both senses run along the
    same circle):

    * ``tilt_axis="radial"`` (the plane turned about the line through r0 and the centre):
      ``r_d = c + R (cos a e_r + sin a (cos alpha e_t + sin alpha e_z))``, ``c = r0 - R e_r``;
    * ``tilt_axis="tangent"`` (turned about the horizontal tangent at r0):
      ``r_d = c + R (cos a (cos alpha e_r + sin alpha e_z) + sin a e_t)``, ``c`` such that r_d(0) = r0.

    The defaults reproduce ``r_d = r0 + [R cos a - R, R cos(alpha) sin a, R sin(alpha) sin a]``:
    centre at r0 - [R, 0, 0], counter-clockwise, plane tilted about world x.

    Attributes:
        duration: D [s].
        radius: R [m].
        tilt: alpha, the angle between the circle's plane and the XY plane [rad].
        scaling: timing law of the angle (:mod:`.timing`).
        centre_angle: direction from r0 to the centre (horizontal), measured from world x
            (``centre_frame="world"``) or from the initial heading phi0 (``"platform"``) [rad];
            the default, pi in the world frame, puts the centre at r0 - [R, 0, 0].
        centre_frame: ``"world"`` or ``"platform"``.
        sense: ``"ccw"`` or ``"cw"``, seen from above.
        tilt_axis: ``"radial"`` or ``"tangent"``.
    """

    duration: float = 30.0
    theta0: tuple[float, ...] = (math.pi / 12, 5 * math.pi / 12, math.pi / 3, math.pi / 2, math.pi / 2, 0.0)
    phi0: float = 7 * math.pi / 8
    radius: float = 1.2
    tilt: float = math.pi / 24
    scaling: str = "sin2"
    centre_angle: float = math.pi
    centre_frame: str = "world"
    sense: str = "ccw"
    tilt_axis: str = "radial"
    name: str = field(default="circle", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        self._set("duration", check_number("duration", self.duration))
        self._set("radius", check_number("radius", self.radius))
        self._set("tilt", check_number("tilt", self.tilt, positive=False))
        self._set("centre_angle", check_number("centre_angle", self.centre_angle, positive=False))
        check_scaling(self.scaling)
        check_choice("centre_frame", self.centre_frame, CENTRE_FRAMES)
        check_choice("sense", self.sense, SENSES)
        check_choice("tilt_axis", self.tilt_axis, TILT_AXES)

    def frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(c - r0, u, w): the centre relative to r0 [m] and the unit vectors with r_d = c + R (cos a u + sin a w)."""
        ang = self.centre_angle + (self.phi0 if self.centre_frame == "platform" else 0.0)
        e_r = -np.array([math.cos(ang), math.sin(ang), 0.0])
        e_t = np.array([-e_r[1], e_r[0], 0.0])
        e_z = np.array([0.0, 0.0, 1.0])
        ca, sa = math.cos(self.tilt), math.sin(self.tilt)
        if self.tilt_axis == "radial":
            u, w = e_r, ca * e_t + sa * e_z
        else:
            u, w = ca * e_r + sa * e_z, e_t
        return -self.radius * u, u, w

    def _evaluator(self, r0: np.ndarray) -> Evaluator:
        R, D, sc = self.radius, self.duration, self.scaling
        _, u, w = self.frame()
        turn = 2 * math.pi if self.sense == "ccw" else -2 * math.pi

        (x0, y0, z0), (u0, u1, u2), (w0, w1, w2) = r0.tolist(), u.tolist(), w.tolist()

        def ev(t: float, side: int) -> tuple[np.ndarray, np.ndarray]:
            # r_d = c + R (cos a u + sin a w), written per component on Python floats (the same
            # operations in the same order as on numpy vectors, so the same floats, ~4x cheaper)
            s, sd = time_scaling(sc, t, D, side)
            a, ad = turn * s, turn * sd
            ca, sa = math.cos(a), math.sin(a)
            c1, Rad = ca - 1.0, R * ad
            return (np.array((x0 + R * (c1 * u0 + sa * w0), y0 + R * (c1 * u1 + sa * w1),
                              z0 + R * (c1 * u2 + sa * w2))),
                    np.array((Rad * (ca * w0 - sa * u0), Rad * (ca * w1 - sa * u1), Rad * (ca * w2 - sa * u2))))

        return ev

    def _batch_evaluator(self, r0: np.ndarray) -> BatchEvaluator:
        _, u, w = self.frame()
        turn = 2 * math.pi if self.sense == "ccw" else -2 * math.pi
        return circle_many(r0, u, w, self.radius, turn, self.duration, self.scaling)

    def _accelerator(self, r0: np.ndarray) -> Accelerator:
        """``r_d'' = R a'' (cos a w - sin a u) - R a'^2 (cos a u + sin a w)`` [m/s^2]."""
        R, D, sc = self.radius, self.duration, self.scaling
        _, u, w = self.frame()
        turn = 2 * math.pi if self.sense == "ccw" else -2 * math.pi

        def acc(t: float, side: int) -> np.ndarray:
            s, sd = time_scaling(sc, t, D, side)
            a, ad, add = turn * s, turn * sd, turn * time_scaling_acceleration(sc, t, D, side)
            ca, sa = math.cos(a), math.sin(a)
            return R * add * (ca * w - sa * u) - R * ad * ad * (ca * u + sa * w)

        return acc


@checked_keywords
@dataclass(frozen=True, kw_only=True)
class VTrajectory(Trajectory):
    """The paper's V path (section IV-B): two straight legs of length L in a horizontal plane.

    Leg k runs along ``[cos(phi0 -/+ opening), sin(phi0 -/+ opening), 0]`` (minus for the first):
    with the default opening pi/3 the V opens by 60 degrees, symmetric about the initial heading.

    Attributes:
        duration: D [s].
        length: L, each leg's length [m].
        opening: angle of each leg from the initial heading [rad].
        scaling: timing law (:mod:`.timing`).
        timing: ``"stop"`` (default): each leg in D/2 with its own law, so the end-effector stops for
            an instant at the turning point; ``"corners"``: one law over the whole 2 L, so the turning
            point is passed at speed and the desired velocity jumps there (a breakpoint, at D/2 for
            the symmetric laws).
    """

    duration: float = 20.0
    theta0: tuple[float, ...] = (math.pi / 6, math.pi / 2, math.pi / 3, -math.pi / 2, -math.pi / 2, 0.0)
    phi0: float = math.pi / 3
    length: float = 3.5
    opening: float = math.pi / 3
    scaling: str = "sin2"
    timing: str = "stop"
    name: str = field(default="v", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        self._set("duration", check_number("duration", self.duration))
        self._set("length", check_number("length", self.length))
        self._set("opening", check_number("opening", self.opening, positive=False))
        check_scaling(self.scaling)
        check_choice("timing", self.timing, TIMINGS)

    def polyline(self, r0: np.ndarray) -> Polyline:
        """The V as a timed polyline from r0 [m]."""
        L, a, p = self.length, self.opening, self.phi0
        u1 = np.array([math.cos(p - a), math.sin(p - a), 0.0])
        u2 = np.array([math.cos(p + a), math.sin(p + a), 0.0])
        pts = np.array([r0, r0 + L * u1, r0 + L * u1 + L * u2])
        return Polyline(pts, self.timing, np.array([self.duration / 2] * 2), self.scaling)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return self.polyline(np.zeros(3)).breakpoints

    @property
    def acceleration_breakpoints(self) -> tuple[float, ...]:
        return self.polyline(np.zeros(3)).acceleration_breakpoints

    def _evaluator(self, r0: np.ndarray) -> Evaluator:
        return self.polyline(r0)

    def _batch_evaluator(self, r0: np.ndarray) -> BatchEvaluator:
        return self.polyline(r0).many

    def _accelerator(self, r0: np.ndarray) -> Accelerator:
        return self.polyline(r0).acceleration
