"""Limits of a QP formulation, each a box on x = qdot [rad/s] (or nothing when switched off).

Declared in a formulation's ``[limits]`` table; every entry is independent and off when absent or
``false``::

    [limits]
    wheel_velocity = 4.0          # |phidot_l|, |phidot_r| <= 4 [rad/s]   (scalar or list of 2)
    joint_velocity = 0.3          # |thetadot_i| <= 0.3 [rad/s]            (scalar, list of n, or "urdf")
    joint_position = { gain = 5.0, lower = "urdf", upper = "urdf" }
                                  # gain [1/s] * (limit - theta) as velocity bounds, capped by the
                                  # joint velocity bound (lower/upper: "urdf" or lists of n [rad])
    acceleration = 2.0            # |qdot_k - qdot_{k-1}| <= a_max dt [rad/s^2] (scalar or list of 2+n)
    initial_velocity = "zero"     # qdot_{-1} for the acceleration bound: "zero" (start at rest) or "free"

A limit gives ``(lb, ub)`` on qdot; :class:`LimitSet` intersects them. When the intersection is
empty (lb > ub) the step is infeasible, which the QP law reports (and, by its fallback policy,
relaxes the acceleration bound, the only soft one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError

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
        wheel_vmax: (2,) [rad/s]. joint_vmax: (n,) [rad/s].
        pos_gain: [1/s]; pos_lower, pos_upper: (n,) [rad].
        acc_max: (2+n,) [rad/s^2]. initial_velocity: "zero" or "free".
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

    def box(self, q: np.ndarray, qdot_prev: np.ndarray | None, dt: float | None, *,
            with_acceleration: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub) on qdot at joint state q = [phi_l, phi_r, theta] [rad] (may be empty: lb > ub)."""
        lb, ub = self.velocity_box()
        if self.pos_gain is not None:
            th = q[2:]
            lo = self.pos_gain * (self.pos_lower - th)  # type: ignore[operator]
            hi = self.pos_gain * (self.pos_upper - th)  # type: ignore[operator]
            lb[2:] = np.maximum(lb[2:], lo)
            ub[2:] = np.minimum(ub[2:], hi)
        if with_acceleration and self.acc_max is not None and dt is not None:
            prev = qdot_prev
            if prev is None and self.initial_velocity == "zero":
                prev = np.zeros(2 + self.n)
            if prev is not None:
                lb = np.maximum(lb, prev - self.acc_max * dt)
                ub = np.minimum(ub, prev + self.acc_max * dt)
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
        raise ConfigError(f"unknown limits {sorted(unknown)}; known: {sorted(KNOWN)}", name="limits",
                          value=sorted(unknown))
    ls = LimitSet(n)

    def urdf(attr: str, what: str) -> np.ndarray:
        if robot is None:
            raise ConfigError(f"limit {what} = 'urdf' needs the robot model", name=what, value="urdf")
        arr = np.asarray(getattr(robot, attr), dtype=float)
        if arr.shape != (n,):
            raise ConfigError(f"robot gives {arr.size} {what} values, expected {n}", name=what, value=arr)
        return arr

    def on(key: str) -> bool:
        v = table.get(key)
        return v is not None and v is not False

    if on("wheel_velocity"):
        ls.wheel_vmax = _vector("wheel_velocity", table["wheel_velocity"], 2)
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
