"""End-effector tasks of the paper (section IV) as desired position/velocity functions of t.

Geometry and initial states follow shared/MODEL.md; the choices the paper leaves open (where the
circle sits, the V's directions) are MODEL.md's defaults and are parameters here.

Time scaling ``s(t)`` on [0, T] goes from 0 to 1; ``"sin2"`` (default, MODEL.md) is
``sin^2(pi t / (2 T))``, rest to rest; ``"quintic"`` is 10u^3 - 15u^4 + 6u^5; ``"linear"`` is t/T.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .errors import ConfigError

Reference = Callable[[float], tuple[np.ndarray, np.ndarray]]
TIME_SCALINGS = ("sin2", "quintic", "linear")


def time_scaling(kind: str, t: float, T: float) -> tuple[float, float]:
    """s(t) and s'(t) [1/s] of the named scaling on [0, T] (clamped outside)."""
    if t <= 0.0:
        return 0.0, 0.0
    if t >= T:
        return 1.0, 0.0
    if kind == "sin2":
        return math.sin(math.pi * t / (2 * T)) ** 2, math.pi / (2 * T) * math.sin(math.pi * t / T)
    u = t / T
    if kind == "quintic":
        return 10 * u**3 - 15 * u**4 + 6 * u**5, (30 * u**2 - 60 * u**3 + 30 * u**4) / T
    return u, 1.0 / T


def _check(name: str, value: Any, *, positive: bool = True) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or (positive and value <= 0):
        raise ConfigError(f"task parameter {name} must be a finite{' positive' if positive else ''} "
                          f"number, got {value!r}", name=name, value=value)


def _floats(values: Any) -> tuple[float, ...]:
    """``values`` as a tuple of floats, or ``(nan,)`` if it is not a sequence of numbers."""
    try:
        return tuple(float(v) for v in values)
    except (TypeError, ValueError):
        return (math.nan,)


@dataclass(frozen=True)
class Task:
    """Common part of a task: duration, initial state, time scaling.

    Attributes:
        duration: D [s].
        theta0: initial arm joints [rad] (length n).
        phi0: initial platform heading [rad].
        xy0: initial mount point C (x_C, y_C) [m].
        scaling: time scaling name (``sin2``, ``quintic``, ``linear``).
    """

    duration: float
    theta0: tuple[float, ...]
    phi0: float
    xy0: tuple[float, float] = (0.0, 0.0)
    scaling: str = "sin2"
    name: str = field(default="task", init=False)

    def __post_init__(self) -> None:
        _check("duration", self.duration)
        _check("phi0", self.phi0, positive=False)
        if self.scaling not in TIME_SCALINGS:
            raise ConfigError(f"unknown time scaling {self.scaling!r}; known: {list(TIME_SCALINGS)}",
                              name="scaling", value=self.scaling)
        th, xy = _floats(self.theta0), _floats(self.xy0)
        if not th or not all(math.isfinite(v) for v in th):
            raise ConfigError(f"theta0 must be a list of finite numbers [rad], got {self.theta0!r}",
                              name="theta0", value=self.theta0)
        if len(xy) != 2 or not all(math.isfinite(v) for v in xy):
            raise ConfigError(f"xy0 must be two finite numbers (x_C, y_C) [m], got {self.xy0!r}",
                              name="xy0", value=self.xy0)
        object.__setattr__(self, "theta0", th)
        object.__setattr__(self, "xy0", xy)

    def initial_p(self, n: int) -> np.ndarray:
        """p(0) = [x_C, y_C, phi, theta] for an arm of n joints.

        Raises:
            ConfigError: theta0 does not have n entries.
        """
        if len(self.theta0) != n:
            raise ConfigError(f"theta0 has {len(self.theta0)} entries but the arm has n = {n} joints",
                              name="theta0", value=list(self.theta0))
        return np.r_[self.xy0, self.phi0, self.theta0]

    def reference(self, r0: np.ndarray) -> Reference:  # pragma: no cover - abstract
        """The desired path through the initial end-effector position r0 [m]: t -> (r_d [m], rdot_d [m/s])."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["name"] = self.name
        return d


@dataclass(frozen=True)
class CircleTask(Task):
    """Paper's circle (section IV-A): radius R, plane tilted by ``tilt`` about world x, starting at r0.

    ``r_d(t) = r0 + [R cos a - R, R cos(tilt) sin a, R sin(tilt) sin a]``, ``a = 2 pi s(t)``.
    """

    duration: float = 30.0
    theta0: tuple[float, ...] = (math.pi / 12, 5 * math.pi / 12, math.pi / 3, math.pi / 2, math.pi / 2, 0.0)
    phi0: float = 7 * math.pi / 8
    radius: float = 1.2
    tilt: float = math.pi / 24
    name: str = field(default="circle", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        _check("radius", self.radius)
        _check("tilt", self.tilt, positive=False)

    def reference(self, r0: np.ndarray) -> Reference:
        R, al, D, sc = self.radius, self.tilt, self.duration, self.scaling
        r0 = np.asarray(r0, dtype=float).copy()
        ca_, sa_ = math.cos(al), math.sin(al)

        def ref(t: float) -> tuple[np.ndarray, np.ndarray]:
            s, sd = time_scaling(sc, t, D)
            a, ad = 2 * math.pi * s, 2 * math.pi * sd
            c, sn = math.cos(a), math.sin(a)
            rd = r0 + np.array([R * c - R, R * ca_ * sn, R * sa_ * sn])
            vd = np.array([-R * sn, R * ca_ * c, R * sa_ * c]) * ad
            return rd, vd

        return ref


@dataclass(frozen=True)
class VTask(Task):
    """Paper's V path (section IV-B): two straight segments of length L, each in D/2, in a horizontal plane.

    Segment k runs along ``[cos(phi0 -/+ opening), sin(phi0 -/+ opening), 0]`` (MODEL.md: opening
    pi/3, minus first) with the rest-to-rest scaling on each half, so the end-effector stops for
    an instant at the turning point t = D/2.
    """

    duration: float = 20.0
    theta0: tuple[float, ...] = (math.pi / 6, math.pi / 2, math.pi / 3, -math.pi / 2, -math.pi / 2, 0.0)
    phi0: float = math.pi / 3
    length: float = 3.5
    opening: float = math.pi / 3
    name: str = field(default="v", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        _check("length", self.length)
        _check("opening", self.opening, positive=False)

    def reference(self, r0: np.ndarray) -> Reference:
        L, D, sc = self.length, self.duration, self.scaling
        r0 = np.asarray(r0, dtype=float).copy()
        u1 = np.array([math.cos(self.phi0 - self.opening), math.sin(self.phi0 - self.opening), 0.0])
        u2 = np.array([math.cos(self.phi0 + self.opening), math.sin(self.phi0 + self.opening), 0.0])
        corner = r0 + L * u1
        half = D / 2

        def ref(t: float) -> tuple[np.ndarray, np.ndarray]:
            if t <= half:
                s, sd = time_scaling(sc, t, half)
                return r0 + L * s * u1, L * sd * u1
            s, sd = time_scaling(sc, t - half, half)
            return corner + L * s * u2, L * sd * u2

        return ref


TASKS: dict[str, type[Task]] = {"circle": CircleTask, "v": VTask}


def make_task(name: str, **params: Any) -> Task:
    """A task by name (``circle`` or ``v``) with parameters overriding the paper's defaults.

    Raises:
        ConfigError: unknown name or parameter, or a bad value.
    """
    cls = TASKS.get(name)
    if cls is None:
        raise ConfigError(f"unknown task {name!r}; known tasks: {sorted(TASKS)}", name="task", value=name)
    try:
        return cls(**params)
    except TypeError as exc:
        raise ConfigError(f"bad parameters for task {name!r}: {exc}", name="task", value=params) from exc
