"""The limit objects of the per-step API: each is one ``[limits]`` table entry and the box it alone
gives on qdot (:class:`~wdcmm_qp.controller.Controller` intersects them through
:class:`~wdcmm_qp.qp.limits.LimitSet`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ConfigError
from .infra.suggest import checked_keywords
from .qp.limits import parse_limits
from .robot import Robot


class _Limit:
    """Base of the limit objects: a ``[limits]`` table entry, and the box it alone gives."""

    def table(self) -> dict[str, Any]:  # pragma: no cover - abstract
        raise NotImplementedError

    def box(self, q: np.ndarray, *, dt: float | None = None, qdot_prev: np.ndarray | None = None,
            robot: Robot | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub) on qdot [rad/s] that this limit alone imposes at joint state q [rad]."""
        q = np.asarray(q, dtype=float)
        return parse_limits(self.table(), q.size - 2, robot=robot).box(q, qdot_prev, dt)


@checked_keywords
@dataclass(frozen=True)
class VelocityLimit(_Limit):
    """``|phidot| <= wheel`` [rad/s], ``|thetadot| <= joint`` [rad/s] ([m/s] for a prismatic joint)
    (scalars or per-coordinate lists; either may be ``"urdf"``, the robot's own URDF limits); None
    leaves that side free."""

    wheel: float | list[float] | str | None = None
    joint: float | list[float] | str | None = None

    def table(self) -> dict[str, Any]:
        return {k: v for k, v in (("wheel_velocity", self.wheel), ("joint_velocity", self.joint)) if v is not None}


@checked_keywords
@dataclass(frozen=True)
class JointPositionLimit(_Limit):
    """Joint positions as velocity bounds ``gain (limit - theta)`` [1/s * rad] (or [1/s * m]), clamped
    into the velocity limits; lower/upper [rad] or [m] lists of n, or ``"urdf"`` (the URDF's limits)."""

    gain: float = 5.0
    lower: list[float] | str = "urdf"
    upper: list[float] | str = "urdf"

    def table(self) -> dict[str, Any]:
        return {"joint_position": {"gain": self.gain, "lower": self.lower, "upper": self.upper}}


@checked_keywords
@dataclass(frozen=True)
class AccelerationLimit(_Limit):
    """``|qdot_k - qdot_{k-1}| <= a_max dt`` [rad/s^2]; ``initial_velocity``: ``"zero"`` (start at
    rest) or ``"free"``."""

    a_max: float | list[float] = 1.0
    initial_velocity: str = "zero"

    def table(self) -> dict[str, Any]:
        return {"acceleration": self.a_max, "initial_velocity": self.initial_velocity}


def limits_table(limits: list[_Limit] | tuple[_Limit, ...]) -> dict[str, Any]:
    """The ``[limits]`` table of limit objects (the same kind twice refused)."""
    table: dict[str, Any] = {}
    for lim in limits:
        if not isinstance(lim, _Limit):
            raise ConfigError(f"limits must be limit objects (VelocityLimit, ...), got {lim!r}", name="limits",
                              value=lim)
        part = lim.table()
        clash = set(part) & set(table) - {"initial_velocity"}
        if clash:
            raise ConfigError(f"limit {sorted(clash)} given twice", name="limits", value=sorted(clash))
        table.update(part)
    return table
