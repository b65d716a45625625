"""The trajectory type: a desired end-effector motion with the robot's initial state.

A :class:`Trajectory` holds what a run needs besides the robot and the law: the duration D [s],
the initial arm joints ``theta0`` [rad], platform heading ``phi0`` [rad] and mount point ``xy0``
[m], and the desired end-effector position. Some trajectories are defined relative to the
initial end-effector position r0 (the paper's circle and V); the others are absolute and must
start at r0 (checked, or translated there with ``start="shift"``). :meth:`Trajectory.reference`
anchors a trajectory at r0 and returns a :class:`Reference`.

Jumps of the desired velocity. A trajectory lists the times in (0, D) where its desired velocity
jumps (:attr:`Trajectory.breakpoints`). At such a time the reference has two values, chosen
with ``side``: ``+1`` the right-hand limit (what holds just after t; the default), ``-1`` the
left-hand limit. The simulator lands on every breakpoint and uses the one-sided values there.

The geometric path (for path-preserving time scaling). ``Reference.path(tau)`` gives the point
r_d(tau) [m] and the tangent d r_d / d tau [m/s] at the nominal time ``tau`` in [0, D]; a law
that slows down along the path evaluates it at its own progress ``tau(t)``. Every built-in kind
has a path (``has_path``); a subclass that only overrides :meth:`Trajectory.reference` does not.

The desired acceleration (for acceleration-level laws). ``Reference.acceleration(t, side)`` gives
r_d''(t) [m/s^2]: analytic for the paper's paths and the waypoint kinds, the spline's second
derivative for samples, and otherwise (a plain callable, a subclass's own reference) a
fourth-order finite difference of the velocity inside each smooth stretch (:mod:`.differences`).
Where the velocity jumps the acceleration is a Dirac impulse, which is not represented: the
one-sided values are those of the neighbouring stretches. ``acceleration_breakpoints`` lists the
times in (0, D) where the acceleration may jump (the velocity breakpoints included).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError
from ..infra.suggest import did_you_mean
from .batch import BatchEvaluator

Evaluator = Callable[[float, int], tuple[np.ndarray, np.ndarray]]
"""``(t, side) -> (r_d [m], v_d [m/s])`` on [0, D], ``side`` choosing the limit at a breakpoint."""
Accelerator = Callable[[float, int], np.ndarray]
"""``(t, side) -> a_d [m/s^2]`` on [0, D], ``side`` choosing the limit where the acceleration jumps."""
#: Step of the finite-difference acceleration of a reference without an analytic one [s].
ACCELERATION_FD_STEP = 1e-3

DEFAULT_THETA0 = (math.pi / 12, 5 * math.pi / 12, math.pi / 3, math.pi / 2, math.pi / 2, 0.0)
"""Initial arm joints of the paper's circle [rad]: the default for every kind but the V."""
DEFAULT_PHI0 = 7 * math.pi / 8
"""Initial platform heading of the paper's circle [rad]."""
START_POLICIES = ("check", "shift")


def check_number(name: str, value: Any, *, positive: bool = True) -> float:
    """``value`` as a float, or ConfigError naming ``name`` if it is not a finite (positive) number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or (positive and value <= 0):
        raise ConfigError(f"trajectory parameter {name} must be a finite{' positive' if positive else ''} "
                          f"number, got {value!r}", name=name, value=value)
    return float(value)


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    """ConfigError naming ``name`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ConfigError(f"trajectory parameter {name} must be one of {list(choices)}, got {value!r}"
                          f"{did_you_mean(value, choices)}",
                          name=name, value=value)


def float_tuple(values: Any) -> tuple[float, ...]:
    """``values`` as a tuple of floats, or ``(nan,)`` if it is not a sequence of numbers (booleans
    and strings are no numbers: ``[true, 0]`` or ``["1", 0]`` is refused, as ``phi0 = true`` is)."""
    try:
        if isinstance(values, (str, bytes)) or any(isinstance(v, (bool, np.bool_, str, bytes)) for v in values):
            return (math.nan,)
        return tuple(float(v) for v in values)
    except (TypeError, ValueError):
        return (math.nan,)


class Reference:
    """A trajectory anchored at the initial end-effector position: ``ref(t) -> (r_d, v_d)``.

    Outside [0, D] the reference holds its end points at rest (position of t = 0 before, of
    t = D after, zero velocity).

    Attributes:
        duration: D [s].
        breakpoints: sorted times in (0, D) where the desired velocity jumps [s].
        has_path: whether :meth:`path` is the trajectory's geometric path.
    """

    def __init__(self, evaluate: Evaluator, duration: float, *, breakpoints: tuple[float, ...] = (),
                 has_path: bool = True, accelerate: Accelerator | None = None,
                 acceleration_breakpoints: tuple[float, ...] = (),
                 evaluate_many: BatchEvaluator | None = None) -> None:
        self._evaluate = evaluate
        self._evaluate_many = evaluate_many
        self.duration = float(duration)
        self.breakpoints = tuple(sorted({float(b) for b in breakpoints if 0.0 < b < duration}))
        self.has_path = has_path
        self._accelerate = accelerate
        self.acceleration_breakpoints = tuple(sorted({*self.breakpoints, *(
            float(b) for b in acceleration_breakpoints if 0.0 < b < duration)}))

    def __call__(self, t: float, side: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Desired position r_d [m] and velocity v_d [m/s] at time t [s] (``side``: limit at a jump)."""
        if t < 0.0 or (t == 0.0 and side < 0):
            return self._evaluate(0.0, 1)[0], np.zeros(3)
        if t > self.duration or (t == self.duration and side > 0):
            return self._evaluate(self.duration, -1)[0], np.zeros(3)
        return self._evaluate(t, side)

    def many(self, t: np.ndarray, side: np.ndarray | int = 1) -> tuple[np.ndarray, np.ndarray]:
        """r_d (N, 3) [m] and v_d (N, 3) [m/s] at the times t (N,) [s] with the sides ``side`` (N,, or
        one for all): the values of ``self(t[i], side[i])``, from the trajectory's batch evaluator
        where it has one (:mod:`.batch`), else one call per time."""
        t = np.asarray(t, dtype=float).reshape(-1)
        side = np.broadcast_to(np.asarray(side, dtype=np.int64), t.shape)
        if self._evaluate_many is None:
            rv = [self(ti, si) for ti, si in zip(t.tolist(), side.tolist(), strict=True)]
            return (np.array([r for r, _ in rv], dtype=float).reshape(-1, 3),
                    np.array([v for _, v in rv], dtype=float).reshape(-1, 3))
        D = self.duration
        before = (t < 0.0) | ((t == 0.0) & (side < 0))
        after = ~before & ((t > D) | ((t == D) & (side > 0)))
        inside = ~(before | after)  # outside [0, D] the ends at rest, as __call__ holds them
        r, v = np.empty((t.size, 3)), np.zeros((t.size, 3))
        if inside.any():
            r[inside], v[inside] = self._evaluate_many(t[inside], side[inside])
        r[before] = self._evaluate(0.0, 1)[0]
        r[after] = self._evaluate(D, -1)[0]
        return r, v

    def acceleration(self, t: float, side: int = 1) -> np.ndarray:
        """Desired acceleration r_d''(t) [m/s^2] (``side``: limit at a jump; zero outside [0, D]).

        Analytic where the trajectory gives it, else a finite difference of the velocity within the
        smooth stretch that holds on ``side`` of t (module docstring).
        """
        if t < 0.0 or (t == 0.0 and side < 0) or t > self.duration or (t == self.duration and side > 0):
            return np.zeros(3)
        if self._accelerate is not None:
            return np.asarray(self._accelerate(t, side), dtype=float)
        from .differences import stretch_derivative

        knots = [0.0, *self.acceleration_breakpoints, self.duration]
        k = (bisect.bisect_right if side > 0 else bisect.bisect_left)(knots, t) - 1
        k = min(max(k, 0), len(knots) - 2)
        a, b = knots[k], knots[k + 1]
        return stretch_derivative(lambda s: self._evaluate(s, 1 if s <= a else -1)[1], t, a, b,
                                  h=ACCELERATION_FD_STEP)

    def path(self, tau: float, side: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Point r_d(tau) [m] and tangent d r_d / d tau [m/s] at nominal time tau, clipped to [0, D].

        At tau = 0 the tangent is the right-hand one, at tau = D the left-hand one.
        """
        tau = min(max(float(tau), 0.0), self.duration)
        if tau == 0.0:
            side = 1
        elif tau == self.duration:
            side = -1
        return self._evaluate(tau, side)


@dataclass(frozen=True, kw_only=True)
class Trajectory:
    """A desired end-effector motion and the robot's initial state.

    Subclasses define ``duration`` [s] (a field or set in ``__post_init__``) and
    :meth:`_evaluator`. Construct the built-in kinds with :class:`CircleTrajectory`,
    :class:`VTrajectory`, :func:`from_waypoints`, :func:`from_csv`, :func:`from_samples`,
    :func:`from_callable`, or by name with :func:`make_trajectory`.

    Attributes:
        theta0: initial arm joints [rad] (length n, the arm's joint count).
        phi0: initial platform heading [rad].
        xy0: initial mount point C (x_C, y_C) [m].
        name: the kind's name (``circle``, ``v``, ``waypoints``, ``samples``, ``callable``).
    """

    if TYPE_CHECKING:
        duration: float  # D [s]: a field of each subclass, or set in its __post_init__

    theta0: tuple[float, ...] = DEFAULT_THETA0
    phi0: float = DEFAULT_PHI0
    xy0: tuple[float, float] = (0.0, 0.0)
    name: str = field(default="trajectory", init=False)

    def __post_init__(self) -> None:
        check_number("phi0", self.phi0, positive=False)
        th, xy = float_tuple(self.theta0), float_tuple(self.xy0)
        if not th or not all(math.isfinite(v) for v in th):
            raise ConfigError(f"theta0 must be a list of finite numbers [rad], got {self.theta0!r}",
                              name="theta0", value=self.theta0)
        if len(xy) != 2 or not all(math.isfinite(v) for v in xy):
            raise ConfigError(f"xy0 must be two finite numbers (x_C, y_C) [m], got {self.xy0!r}",
                              name="xy0", value=self.xy0)
        self._set("theta0", th)
        self._set("xy0", xy)
        self._set("phi0", float(self.phi0))

    def _set(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)

    def initial_p(self, n: int) -> np.ndarray:
        """p(0) = [x_C, y_C, phi, theta] for an arm of n joints.

        Raises:
            ConfigError: theta0 does not have n entries.
        """
        if len(self.theta0) != n:
            raise ConfigError(f"theta0 has {len(self.theta0)} entries but the arm has n = {n} joints",
                              name="theta0", value=list(self.theta0))
        return np.r_[self.xy0, self.phi0, self.theta0]

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Sorted times in (0, D) where the desired velocity jumps [s] (none by default)."""
        return ()

    @property
    def has_path(self) -> bool:
        """Whether the anchored reference's ``path`` is this trajectory's geometric path."""
        return type(self).reference is Trajectory.reference

    @property
    def acceleration_breakpoints(self) -> tuple[float, ...]:
        """Sorted times in (0, D) where the desired acceleration may jump [s] (the velocity breakpoints
        by default)."""
        return self.breakpoints

    def _evaluator(self, r0: np.ndarray) -> Evaluator:  # pragma: no cover - abstract
        """``(t, side) -> (r_d, v_d)`` on [0, D] for the initial end-effector position r0 [m]."""
        raise NotImplementedError(f"{type(self).__name__} defines neither _evaluator nor reference")

    def _accelerator(self, r0: np.ndarray) -> Accelerator | None:
        """``(t, side) -> a_d`` on [0, D] [m/s^2], or None: the reference differentiates its velocity."""
        return None

    def _batch_evaluator(self, r0: np.ndarray) -> BatchEvaluator | None:
        """The evaluator of many times at once (:mod:`.batch`), or None: :meth:`Reference.many` calls
        the evaluator once per time."""
        return None

    def reference(self, r0: np.ndarray) -> Reference:
        """The desired motion anchored at the initial end-effector position r0 [m].

        Raises:
            ConfigError: an absolute trajectory does not start at r0 (``start="check"``).
        """
        r0 = np.array(r0, dtype=float).reshape(3)
        mro = type(self).__mro__  # a batch form only beside its own evaluator (not under a subclass's override)
        same = next(c for c in mro if "_batch_evaluator" in vars(c)) is next(c for c in mro if "_evaluator" in vars(c))
        return Reference(self._evaluator(r0), self.duration, breakpoints=self.breakpoints,
                         accelerate=self._accelerator(r0), acceleration_breakpoints=self.acceleration_breakpoints,
                         evaluate_many=self._batch_evaluator(r0) if same else None)

    def path(self, tau: float, r0: np.ndarray, side: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """``self.reference(r0).path(tau, side)``: point [m] and tangent [m/s] at nominal time tau [s]."""
        return self.reference(r0).path(tau, side)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready parameters (recorded with every run)."""
        d = asdict(self)
        d["name"] = self.name
        return d


@dataclass(frozen=True, kw_only=True)
class AbsoluteTrajectory(Trajectory):
    """A trajectory given in world coordinates, which must start at the initial end-effector position.

    Attributes:
        start: ``"check"`` (default): a first point farther than ``start_tol`` from r0 is a
            ConfigError stating the distance; ``"shift"``: the whole path is translated so that it
            starts at r0 (then a path whose first point is the origin is a path relative to r0).
        start_tol: tolerance of the check [m].
    """

    start: str = "check"
    start_tol: float = 1e-6

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice("start", self.start, START_POLICIES)
        check_number("start_tol", self.start_tol)

    def _absolute_evaluator(self) -> Evaluator:  # pragma: no cover - abstract
        raise NotImplementedError

    def _absolute_accelerator(self) -> Accelerator | None:
        """The acceleration in world coordinates (a shift does not change it), or None."""
        return None

    def _accelerator(self, r0: np.ndarray) -> Accelerator | None:
        return self._absolute_accelerator()

    def _evaluator(self, r0: np.ndarray) -> Evaluator:
        ev = self._absolute_evaluator()
        first = ev(0.0, 1)[0]
        offset = r0 - first
        dist = float(np.linalg.norm(offset))
        if self.start == "shift":
            return lambda t, side: _shifted(ev(t, side), offset)
        if dist > self.start_tol:
            raise ConfigError(
                f"the {self.name} trajectory starts at {_fmt(first)} m, {dist:.6g} m from the robot's initial "
                f"end-effector position {_fmt(r0)} m (tolerance {self.start_tol:g} m); start it there, change "
                "theta0/phi0/xy0, or pass start='shift' (CLI: --task-param start=shift) to translate it by "
                f"{_fmt(offset)} m", name="start", value=dist)
        return ev


def _shifted(rv: tuple[np.ndarray, np.ndarray], offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return rv[0] + offset, rv[1]


def _fmt(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:.6g}" for x in v) + ")"


def velocity_jumps(ev: Evaluator, times: Any, *, rtol: float = 1e-9) -> tuple[float, ...]:
    """The times among ``times`` where the one-sided velocities of ``ev`` differ (relative to their size)."""
    out = []
    for t in times:
        vl, vr = ev(float(t), -1)[1], ev(float(t), 1)[1]
        if np.linalg.norm(vl - vr) > rtol * max(1.0, float(np.linalg.norm(vl)), float(np.linalg.norm(vr))):
            out.append(float(t))
    return tuple(out)
