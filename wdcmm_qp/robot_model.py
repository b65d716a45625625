"""The robot model: a serial arm chain on a differential-drive platform (docs/model.md).

:class:`Platform` holds the platform geometry (r, b, d) [m]; :class:`Robot` the arm's joint
chain from the platform point C to the end-effector, the platform and the robot's own limits.
Robots are read from URDF and robot files by :mod:`wdcmm_qp.robot` (``load_robot``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError
from .urdf_model import JointSpec

#: The range of the platform's lengths r and b, and the largest abs(d) [m]: outside it the wheel
#: rates or the kinematics overflow (NaN) or lose every digit of the path.
PLATFORM_LENGTHS_M = (1e-6, 1e3)


@dataclass(frozen=True)
class Platform:
    """Differential-drive platform geometry (docs/model.md).

    Attributes:
        wheel_radius: r, driving-wheel radius [m].
        half_axle: b, half the distance between the two driving wheels [m].
        offset: d, distance from the wheel-axle midpoint forward to the arm mount C [m].
    """

    wheel_radius: float = 0.1025
    half_axle: float = 0.32
    offset: float = 0.1

    def __post_init__(self) -> None:
        lo, hi = PLATFORM_LENGTHS_M
        for name in ("wheel_radius", "half_axle"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"platform {name} must be a finite positive length [m], got {v!r}",
                                  name=name, value=v)
            if not lo <= v <= hi:
                raise ConfigError(f"platform {name} = {v!r} m is outside [{lo:g}, {hi:g}] m", name=name, value=v)
        if isinstance(self.offset, bool) or not (isinstance(self.offset, (int, float))
                                                 and math.isfinite(self.offset)):
            raise ConfigError(f"platform offset must be a finite length [m], got {self.offset!r}",
                              name="offset", value=self.offset)
        if abs(self.offset) > hi:
            raise ConfigError(f"platform offset = {self.offset!r} m is more than {hi:g} m from the axle",
                              name="offset", value=self.offset)


@dataclass(frozen=True)
class Robot:
    """A wheeled mobile manipulator: the arm chain and the platform.

    Attributes:
        name: a label.
        urdf_path: the URDF file the chain was read from.
        base_frame: URDF link at the start of the chain (the mounting point C, or the arm's base
            frame placed on the platform by ``mount``).
        ee_frame: URDF link of the end-effector.
        chain: joints from C to the end-effector, in order (fixed, frozen and mimic joints included;
            a ``mount`` is the first, fixed, joint).
        platform: the differential-drive geometry.
        wheel_joints: the URDF's (left, right) wheel joints, when the platform was read from them.
        wheel_velocity: |phidot_l|, |phidot_r| limits of the URDF's wheel joints [rad/s] (+inf: none).
        home: the arm coordinates of the robot's home pose [rad] or [m] (None: none given).
        own_limits: the URDF's velocity limits are the robot's real ones (robot file
            ``limits = "urdf"``): the suite judges its runs against them.
        source: where the description came from, for a run's record (see :func:`robot_record`).
    """

    name: str
    urdf_path: Path
    base_frame: str
    ee_frame: str
    chain: tuple[JointSpec, ...]
    platform: Platform = field(default_factory=Platform)
    wheel_joints: tuple[str, str] | None = None
    wheel_velocity: tuple[float, float] = (math.inf, math.inf)
    home: tuple[float, ...] | None = None
    own_limits: bool = False
    source: dict[str, Any] | None = field(default=None, compare=False, repr=False)

    @property
    def arm_joints(self) -> tuple[JointSpec, ...]:
        """The arm's coordinates (moving joints, neither frozen nor mimicking), in chain order."""
        return tuple(j for j in self.chain if j.coordinate)

    @property
    def n_arm(self) -> int:
        """n, the number of arm coordinates."""
        return len(self.arm_joints)

    @property
    def n_q(self) -> int:
        """2 + n: the length of q = [phi_l, phi_r, theta]."""
        return 2 + self.n_arm

    @property
    def coordinates(self) -> tuple[str, ...]:
        """Names of q's entries: the wheel joints (``phi_l``, ``phi_r`` without URDF wheels), then the arm's."""
        return (*(self.wheel_joints or ("phi_l", "phi_r")), *(j.name for j in self.arm_joints))

    @property
    def prismatic(self) -> np.ndarray:
        """Per arm coordinate: True for a prismatic joint (units [m], [m/s]), False for an angle [rad]."""
        return np.array([j.kind == "prismatic" for j in self.arm_joints], dtype=bool)

    @property
    def joint_lower(self) -> np.ndarray:
        """Arm coordinate lower limits from the URDF [rad] or [m] (-inf where none)."""
        return np.array([j.lower for j in self.arm_joints])

    @property
    def joint_upper(self) -> np.ndarray:
        """Arm coordinate upper limits from the URDF [rad] or [m] (+inf where none)."""
        return np.array([j.upper for j in self.arm_joints])

    @property
    def joint_velocity_limit(self) -> np.ndarray:
        """Arm coordinate velocity limits from the URDF [rad/s] or [m/s] (+inf where none)."""
        return np.array([j.velocity for j in self.arm_joints])

    @property
    def wheel_velocity_limit(self) -> np.ndarray:
        """|phidot_l|, |phidot_r| limits from the URDF's wheel joints [rad/s] (+inf where none)."""
        return np.array(self.wheel_velocity, dtype=float)

    def with_platform(self, platform: Platform) -> Robot:
        """The same arm on another platform geometry."""
        return replace(self, platform=platform)

    def check_state(self, theta: np.ndarray | list[float] | tuple[float, ...], *, tol: float = 1e-12) -> None:
        """Refuse arm coordinates outside the URDF's position limits.

        Raises:
            ConfigError: naming the first joint outside its limits, the value and the limits.
        """
        for j, v in zip(self.arm_joints, theta, strict=False):
            if not j.lower - tol <= float(v) <= j.upper + tol:
                unit = "m" if j.kind == "prismatic" else "rad"
                raise ConfigError(f"initial joint {j.name!r} = {float(v):.6g} {unit} is outside its URDF limits "
                                  f"[{j.lower:.6g}, {j.upper:.6g}] {unit} (robot {self.name!r}); allow it "
                                  "explicitly (allow_outside_limits=True, CLI --allow-outside-limits)",
                                  name=j.name, value=float(v))
