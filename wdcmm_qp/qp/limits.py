"""Limits of a QP formulation, each a box on x = qdot [rad/s] (or nothing when switched off).

Declared in a formulation's ``[limits]`` table; every entry is independent and off when absent or
``false``::

    [limits]
    wheel_velocity = 4.0          # |phidot_l|, |phidot_r| <= 4 [rad/s]   (scalar, list of 2, or "urdf")
    joint_velocity = 0.3          # |thetadot_i| <= 0.3 [rad/s]            (scalar, list of n, or "urdf")
    joint_position = { gain = 5.0, lower = "urdf", upper = "urdf" }
                                  # gain [1/s] * (limit - theta) as velocity bounds, capped by the
                                  # joint velocity bound (lower/upper: "urdf" or lists of n [rad])
    acceleration = 2.0            # |qdot_k - qdot_{k-1}| <= a_max dt [rad/s^2] (scalar or list of 2+n)
    initial_velocity = "zero"     # qdot_{-1} for the acceleration bound: "zero" (start at rest) or "free"

``"urdf"`` takes the robot's own limits: the velocity limits of its URDF's wheel joints (a robot
whose platform is read from them, ``[platform] wheels``), of its arm coordinates ([rad/s], a
prismatic joint's [m/s]), and its position limits ([rad] or [m]).

A limit gives ``(lb, ub)`` on qdot; :class:`LimitSet` intersects them. The velocity limits are
hard: the joint-position bounds are clamped into them, and the acceleration bound always meets
them, so the intersection can only be empty (lb > ub) where a position bound and the acceleration
bound conflict. The QP law reports such a step as infeasible and, by its fallback policy, raises or
uses :meth:`LimitSet.relaxed_box` (never a velocity outside the velocity limits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..formulation import Formulation
from ..infra.suggest import did_you_mean

KNOWN = {"wheel_velocity", "joint_velocity", "joint_position", "acceleration", "initial_velocity"}


def _vector(name: str, value: Any, length: int, *, positive: bool = True) -> np.ndarray:
    """A scalar or list of ``length`` finite numbers (> 0 if positive) as an array."""
    if isinstance(value, bool):
        raise ConfigError(f"limit {name} must be a number or a list, got {value!r}", name=name, value=value)
    if isinstance(value, (int, float)):
        arr = np.full(length, float(value))
    elif isinstance(value, (list, tuple, np.ndarray)):
        try:
            arr = np.array([float(v) for v in value])
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"limit {name} must be numbers, got {value!r}", name=name, value=value) from exc
        if arr.shape != (length,):
            raise ConfigError(f"limit {name} has {arr.size} entries, expected {length}", name=name,
                              value=list(value))
    else:
        raise ConfigError(f"limit {name} must be a number or a list, got {value!r}", name=name, value=value)
    if np.any(np.isnan(arr)):
        raise ConfigError(f"limit {name} contains NaN: {value!r}", name=name, value=value)
    if positive and np.any(arr <= 0):
        raise ConfigError(f"limit {name} must be > 0, got {value!r}", name=name, value=value)
    return arr


@dataclass
class LimitSet:
    """The switched-on limits of a formulation, for a robot with n arm joints.

    Attributes (None = off):
        wheel_vmax: (2,) [rad/s].
        joint_vmax: (n,) [rad/s].
        pos_gain: [1/s].
        pos_lower: (n,) [rad].
        pos_upper: (n,) [rad].
        acc_max: (2+n,) [rad/s^2].
        initial_velocity: "zero" or "free".
    """

    n: int
    wheel_vmax: np.ndarray | None = None
    joint_vmax: np.ndarray | None = None
    pos_gain: float | None = None
    pos_lower: np.ndarray | None = None
    pos_upper: np.ndarray | None = None
    acc_max: np.ndarray | None = None
    initial_velocity: str = "zero"

    @property
    def any(self) -> bool:
        return any(v is not None for v in (self.wheel_vmax, self.joint_vmax, self.pos_gain, self.acc_max))

    @property
    def stateful(self) -> bool:
        """True when a step depends on the previous one (acceleration bound)."""
        return self.acc_max is not None

    def velocity_box(self) -> tuple[np.ndarray, np.ndarray]:
        """The velocity limits alone, (lb, ub) [rad/s] (+-inf where none)."""
        nq = 2 + self.n
        ub = np.full(nq, np.inf)
        if self.wheel_vmax is not None:
            ub[:2] = self.wheel_vmax
        if self.joint_vmax is not None:
            ub[2:] = self.joint_vmax
        return -ub, ub

    def position_box(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Joint angles as velocity bounds ``gain (limit - theta)`` [rad/s], clamped into the
        velocity box (a joint outside its window returns at the speed limit), or None when off."""
        if self.pos_gain is None:
            return None
        lb, ub = self.velocity_box()
        th = q[2:]
        lo = np.full(2 + self.n, -np.inf)
        hi = np.full(2 + self.n, np.inf)
        lo[2:] = self.pos_gain * (self.pos_lower - th)  # type: ignore[operator]
        hi[2:] = self.pos_gain * (self.pos_upper - th)  # type: ignore[operator]
        return np.clip(lo, lb, ub), np.clip(hi, lb, ub)

    def acceleration_box(self, qdot_prev: np.ndarray | None, dt: float | None
                         ) -> tuple[np.ndarray, np.ndarray] | None:
        """``qdot_{k-1} -+ a_max dt`` [rad/s], or None when off (or no previous velocity)."""
        if self.acc_max is None or dt is None:
            return None
        prev = qdot_prev
        if prev is None and self.initial_velocity == "zero":
            prev = np.zeros(2 + self.n)
        if prev is None:
            return None
        return prev - self.acc_max * dt, prev + self.acc_max * dt

    def box(self, q: np.ndarray, qdot_prev: np.ndarray | None, dt: float | None, *,
            with_acceleration: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub) on qdot at joint state ``q = [phi_l, phi_r, theta]`` [rad]: the intersection of
        every limit's box; may be empty (lb > ub) when the position and acceleration bounds conflict."""
        lb, ub = self.velocity_box()
        for part in (self.position_box(q), self.acceleration_box(qdot_prev, dt) if with_acceleration else None):
            if part is not None:
                lb, ub = np.maximum(lb, part[0]), np.minimum(ub, part[1])
        return lb, ub

    def relaxed_box(self, q: np.ndarray, qdot_prev: np.ndarray | None, dt: float | None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """A non-empty box for a step whose limits conflict: the velocity limits (hard) and the
        acceleration bound are kept (they always intersect: the previous velocity lies in the
        velocity box), and each coordinate's position bound is replaced, where it misses that
        interval, by the interval's nearest end (decelerate toward the window as fast as allowed)."""
        lb, ub = self.velocity_box()
        acc = self.acceleration_box(qdot_prev, dt)
        if acc is not None:
            lb, ub = np.clip(acc[0], lb, ub), np.clip(acc[1], lb, ub)
        pos = self.position_box(q)
        if pos is not None:
            lo, hi = np.clip(pos[0], lb, ub), np.clip(pos[1], lb, ub)
            lb, ub = np.maximum(lb, lo), np.minimum(ub, hi)
        return lb, ub

    def to_dict(self) -> dict[str, Any]:
        def v(a: np.ndarray | None) -> Any:
            return None if a is None else a.tolist()

        return {"wheel_velocity": v(self.wheel_vmax), "joint_velocity": v(self.joint_vmax),
                "joint_position_gain": self.pos_gain, "joint_position_lower": v(self.pos_lower),
                "joint_position_upper": v(self.pos_upper), "acceleration": v(self.acc_max),
                "initial_velocity": self.initial_velocity}


def parse_limits(table: dict[str, Any] | None, n: int, *, robot: Any = None) -> LimitSet:
    """Build a :class:`LimitSet` from a formulation's ``[limits]`` table (see module docstring).

    Args:
        table: the TOML table (None or {} = no limits).
        n: number of arm joints.
        robot: the :class:`~wdcmm_qp.robot.Robot`, needed for ``"urdf"`` values.

    Raises:
        ConfigError: unknown key, wrong length, NaN, non-positive bound, lower > upper, or "urdf"
            without a robot / with a URDF that gives no finite limit.
    """
    table = dict(table or {})
    unknown = set(table) - KNOWN
    if unknown:
        raise ConfigError(f"unknown limits {sorted(unknown)}{did_you_mean(sorted(unknown)[0], KNOWN)}; known: "
                          f"{sorted(KNOWN)}", name="limits", value=sorted(unknown))
    ls = LimitSet(n)

    def urdf(attr: str, what: str) -> np.ndarray:
        if robot is None:
            raise ConfigError(f"limit {what} = 'urdf' needs the robot model", name=what, value="urdf")
        arr = np.asarray(getattr(robot, attr), dtype=float)
        size = 2 if attr == "wheel_velocity_limit" else n
        if arr.shape != (size,):
            raise ConfigError(f"robot gives {arr.size} {what} values, expected {size}", name=what, value=arr)
        if attr.endswith("velocity_limit") and not np.all(np.isfinite(arr)):
            names = robot.coordinates[:2] if size == 2 else robot.coordinates[2:]
            bad = [nm for nm, v in zip(names, arr, strict=True) if not np.isfinite(v)]
            hint = (" (the platform is not read from URDF wheel joints: [platform] wheels)"
                    if size == 2 and robot.wheel_joints is None else "")
            raise ConfigError(f"limit {what} = 'urdf': robot {robot.name!r} has no URDF velocity limit for "
                              f"{bad}{hint}", name=what, value="urdf")
        return arr

    def on(key: str) -> bool:
        v = table.get(key)
        return v is not None and v is not False

    if on("wheel_velocity"):
        v = table["wheel_velocity"]
        ls.wheel_vmax = urdf("wheel_velocity_limit", "wheel_velocity") if v == "urdf" else _vector(
            "wheel_velocity", v, 2)
    if on("joint_velocity"):
        v = table["joint_velocity"]
        ls.joint_vmax = urdf("joint_velocity_limit", "joint_velocity") if v == "urdf" else _vector(
            "joint_velocity", v, n)
    if on("joint_position"):
        jp = table["joint_position"]
        if not isinstance(jp, dict):
            raise ConfigError("limit joint_position must be a table {gain, lower, upper}",
                              name="joint_position", value=jp)
        extra = set(jp) - {"gain", "lower", "upper"}
        if extra:
            raise ConfigError(f"unknown joint_position keys {sorted(extra)}", name="joint_position",
                              value=sorted(extra))
        gain = jp.get("gain", 5.0)
        if isinstance(gain, bool) or not isinstance(gain, (int, float)) or not math.isfinite(gain) or gain <= 0:
            raise ConfigError(f"joint_position gain must be a finite number > 0 [1/s], got {gain!r}",
                              name="joint_position.gain", value=gain)
        lo = jp.get("lower", "urdf")
        hi = jp.get("upper", "urdf")
        lower = urdf("joint_lower", "joint_position.lower") if lo == "urdf" else _vector(
            "joint_position.lower", lo, n, positive=False)
        upper = urdf("joint_upper", "joint_position.upper") if hi == "urdf" else _vector(
            "joint_position.upper", hi, n, positive=False)
        if np.any(lower > upper):
            i = int(np.argmax(lower - upper))
            raise ConfigError(f"joint_position lower[{i}] = {lower[i]} > upper[{i}] = {upper[i]}",
                              name="joint_position", value=(float(lower[i]), float(upper[i])))
        if not (np.all(np.isfinite(lower)) or np.all(np.isfinite(upper))) and lo == hi == "urdf":
            raise ConfigError("the URDF gives no finite joint position limits", name="joint_position",
                              value="urdf")
        ls.pos_gain, ls.pos_lower, ls.pos_upper = float(gain), lower, upper
    if on("acceleration"):
        ls.acc_max = _vector("acceleration", table["acceleration"], 2 + n)
    iv = table.get("initial_velocity", "zero")
    if iv not in ("zero", "free"):
        raise ConfigError(f"initial_velocity must be 'zero' or 'free', got {iv!r}", name="initial_velocity",
                          value=iv)
    ls.initial_velocity = iv
    return ls


class BoxLaw:
    """What QP and clipped laws share: parameters, limits, the step size, event counters."""

    stateful: bool

    def __init__(self, formulation: Formulation, n_q: int, robot: Any = None) -> None:
        self.formulation = formulation
        self.nu, self.eta = formulation.nu, formulation.eta
        self.Lambda = formulation.Lambda_diag(n_q)
        self.n_q = n_q
        self.limits: LimitSet = parse_limits(formulation.tables.get("limits"), n_q - 2, robot=robot)
        self.stateful = self.limits.stateful
        self.dt: float | None = None
        self.events: dict[str, int] = {"fallbacks": 0, "solver_failures": 0, "infeasible_steps": 0}
        self.last_info: dict[str, Any] = {}

    @staticmethod
    def check_inputs(ks: Any, **vectors: Any) -> None:
        """Raise ConfigError if the kinematic state or a command is not finite (before any solver
        sees it: a NaN would otherwise run some solvers to their iteration cap)."""
        for name, v in (("J", ks.J), ("xi", ks.xi), *vectors.items()):
            if v is not None and not np.all(np.isfinite(v)):
                raise ConfigError(f"law input {name} is not finite: {np.asarray(v).tolist()}", name=name, value=v)

    def bind(self, *, dt: float) -> None:
        """Called by the simulator with its step [s] (used by the acceleration bound)."""
        self.dt = dt

    def box(self, q: np.ndarray | None, qdot_prev: np.ndarray | None
            ) -> tuple[np.ndarray | None, np.ndarray | None, bool]:
        """(lb, ub, infeasible); None, None when no limit is on."""
        if not self.limits.any:
            return None, None, False
        if q is None:
            raise ConfigError("this formulation has limits; the law needs the joint state q", name="q", value=None)
        lb, ub = self.limits.box(q, qdot_prev, self.dt)
        return lb, ub, bool(np.any(lb > ub))
