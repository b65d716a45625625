"""Plants for the sampled control loop (:mod:`wdcmm_qp.sampled`): state in, commands applied, measurement out.

A plant is reset to an initial state ``p0 = [x_C, y_C, phi, theta]`` (wheel angles 0), holds a
velocity command ``qdot = [phi_l', phi_r', theta']`` [rad/s] for a control period with
:meth:`Plant.apply` (zero-order hold), and reports its state with :meth:`Plant.measure`. The laws
never see which plant runs.

* ``"kinematic"`` (:class:`KinematicPlant`): the project's model (docs/model.md) integrated exactly
  under the held command: with constant wheel rates the platform's forward speed v and turn rate
  omega are constant, so the axle midpoint moves on a circular arc, C stays d ahead of it along
  the heading, and the joints move linearly.
* ``"mujoco"``: :class:`wdcmm_qp.physics.plant.MujocoPlant`, the robot as a MuJoCo model (the
  optional extra ``physics``), imported only when asked for.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .errors import ConfigError
from .infra.suggest import unknown_name
from .kinematics import Kinematics
from .robot import Robot

#: The plants :func:`make_plant` builds.
PLANTS = ("kinematic", "mujoco")

#: The optional plants: name -> (module, class, settings module, the extra that installs its dependency).
#: Resolved on demand by module path: the optional plants sit above the core, which never imports them.
OPTIONAL_PLANTS = {"mujoco": ("wdcmm_qp.physics.plant", "MujocoPlant", "wdcmm_qp.physics.settings", "physics")}


@dataclass
class Measurement:
    """What a plant reports at a control instant.

    Attributes:
        p: (3+n,) measured ``[x_C, y_C, phi, theta]`` [m, m, rad, rad] (phi unwrapped).
        q: (2+n,) wheel angles and joints [rad].
        qdot: (2+n,) the plant's own wheel and joint velocities [rad/s].
        ee: (3,) the plant's end-effector position [m].
        extra: scalar or vector facts of the plant (``wheel_slip`` (2,) [m/s], ``axle_lateral_speed``
            [m/s], ``tilt`` [rad], ``platform_z`` [m]).
    """

    p: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    ee: np.ndarray
    extra: dict[str, Any] = field(default_factory=dict)


class Plant(Protocol):
    """What the sampled loop needs of a plant."""

    name: str

    def reset(self, p0: np.ndarray) -> None: ...

    def apply(self, qdot: np.ndarray, duration: float) -> None: ...

    def measure(self) -> Measurement: ...

    def describe(self) -> dict[str, Any]: ...


class KinematicPlant:
    """The kinematic model (docs/model.md) under a held command, integrated exactly (module docstring)."""

    name = "kinematic"

    def __init__(self, robot: Robot, *, kinematics: Kinematics | None = None) -> None:
        self.robot = robot
        self.kin = kinematics if kinematics is not None else Kinematics(robot)
        self._p = np.zeros(3 + robot.n_arm)
        self._wheels = np.zeros(2)
        self._qdot = np.zeros(2 + robot.n_arm)

    def describe(self) -> dict[str, Any]:
        """JSON-ready facts of the plant."""
        return {"name": self.name, "integration": "exact under the held command"}

    def reset(self, p0: np.ndarray) -> None:
        """At rest at ``p0``, wheel angles 0."""
        p0 = np.asarray(p0, dtype=float)
        if p0.shape != self._p.shape or not np.all(np.isfinite(p0)):
            raise ConfigError(f"initial state p0 must be {self._p.size} finite numbers, got {p0.tolist()!r}",
                              name="p0", value=p0.tolist())
        self._p = p0.copy()
        self._wheels = np.zeros(2)
        self._qdot = np.zeros_like(self._qdot)

    def apply(self, qdot: np.ndarray, duration: float) -> None:
        """Hold ``qdot`` [rad/s] for ``duration`` [s]: the arc of constant v, omega; joints linear."""
        pl = self.robot.platform
        r, b, d = pl.wheel_radius, pl.half_axle, pl.offset
        qdot = np.asarray(qdot, dtype=float)
        v = r / 2 * (qdot[0] + qdot[1])
        om = r / (2 * b) * (qdot[1] - qdot[0])
        x, y, phi = self._p[:3]
        half = om * duration / 2
        chord = v * duration * (math.sin(half) / half if half != 0.0 else 1.0)  # |M(T) - M(0)| along phi + half
        mx, my = x - d * math.cos(phi), y - d * math.sin(phi)
        mx += chord * math.cos(phi + half)
        my += chord * math.sin(phi + half)
        phi_new = phi + om * duration
        self._p[0] = mx + d * math.cos(phi_new)
        self._p[1] = my + d * math.sin(phi_new)
        self._p[2] = phi_new
        self._p[3:] += qdot[2:] * duration
        self._wheels += qdot[:2] * duration
        self._qdot = qdot.copy()

    def measure(self) -> Measurement:
        """The exact state; the model has no slip, no lateral speed of the axle midpoint and no tilt."""
        return Measurement(p=self._p.copy(), q=np.r_[self._wheels, self._p[3:]], qdot=self._qdot.copy(),
                           ee=self.kin.position(self._p),
                           extra={"wheel_slip": np.zeros(2), "axle_lateral_speed": 0.0, "tilt": 0.0,
                                  "platform_z": 0.0})


def check_plant(name: Any) -> str:
    """``name`` if it is one of :data:`PLANTS`.

    Raises:
        ConfigError: another value.
    """
    if not isinstance(name, str) or name not in PLANTS:
        raise unknown_name("plant", name, PLANTS)
    return name


def make_plant(name: str, robot: Robot, *, settings: Any = None, kinematics: Kinematics | None = None) -> Plant:
    """The plant ``name`` for ``robot`` (``settings``: the MuJoCo plant's ``[plant]`` table).

    Raises:
        ConfigError: unknown plant; settings given to the kinematic plant; MuJoCo not installed (the
            message says what to install).
    """
    check_plant(name)
    if name == "kinematic":
        if settings:
            raise ConfigError("plant settings apply to the mujoco plant, not the kinematic one", name="plant_settings",
                              value=settings)
        return KinematicPlant(robot, kinematics=kinematics)
    plant_cls, table = resolve_plant(name, settings)
    return plant_cls(robot, table, kinematics=kinematics)  # type: ignore[no-any-return]


def resolve_plant(name: str, settings: Any = None) -> tuple[Any, Any]:
    """The class of the optional plant ``name`` and its validated settings, imported by module path.

    Raises:
        ConfigError: unknown plant, bad settings, or its dependency not installed (the message says
            what to install).
    """
    if check_plant(name) not in OPTIONAL_PLANTS:
        raise ConfigError(f"plant {name!r} is not an optional plant", name="plant", value=name)
    module, cls, settings_module, extra = OPTIONAL_PLANTS[name]
    table = importlib.import_module(settings_module).plant_settings(settings)  # refused with or without MuJoCo
    try:
        plant_cls = getattr(importlib.import_module(module), cls)
    except ImportError as exc:
        raise ConfigError(f"the {name} plant needs a dependency that is not installed ({exc}); install the extra: "
                          f"pip install 'wdcmm-qp[{extra}]'", name="plant", value=name) from None
    return plant_cls, table


__all__ = ["OPTIONAL_PLANTS", "PLANTS", "KinematicPlant", "Measurement", "Plant", "check_plant", "make_plant",
           "resolve_plant"]
