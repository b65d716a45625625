"""The ``[plant]`` table of the MuJoCo plant: gains, friction, timestep, masses (validated, with defaults).

Every value has a unit and a default; the defaults that do not come from the robot's URDF or robot
file are stated choices (docs/physics.md lists which). A table is read with :func:`plant_settings`
(from a mapping, e.g. a TOML file's ``[plant]`` table, or ``--plant-param KEY=VALUE`` items); an
unknown key, a wrong type or a value out of range is a :class:`~wdcmm_qp.errors.ConfigError` naming it.
This module does not import MuJoCo.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError, field_validator, model_validator

from ..errors import ConfigError
from ..infra.suggest import unknown_name

#: MuJoCo integrators the plant accepts (velocity actuators with large gains want an implicit one).
INTEGRATORS = ("implicitfast", "implicit", "Euler", "RK4")

#: How a driving wheel touches the floor: one point (a thin disc) or along a cylinder's width.
WHEEL_CONTACTS = ("point", "cylinder")

_LENGTHS = ("wheel_width", "caster_radius", "caster_offset", "platform_height", "platform_clearance")
_MASSES = ("platform_mass", "wheel_mass", "caster_mass", "link_mass")
_GAINS = ("wheel_kv", "arm_kv")


class PlantSettings(BaseModel):
    """Parameters of the generated MuJoCo model (:mod:`wdcmm_qp.physics.mjcf`).

    Attributes:
        timestep: physics step [s] (the control period must be a whole number of them).
        integrator: MuJoCo's integrator, one of :data:`INTEGRATORS`.
        wheel_kv, arm_kv: velocity-actuator gains, torque = kv (command - velocity) [N m s/rad].
        wheel_friction: sliding friction coefficient of the driving wheels on the floor [-].
        caster_friction: sliding friction of the casters [-] (0: frictionless spheres).
        gravity_compensation: cancel gravity on the arm's links (MuJoCo ``gravcomp``).
        contact_timeconst: time constant of the contacts' soft constraint [s] (>= 2 timestep).
        platform_mass: chassis mass [kg]. platform_length: chassis length along the heading [m]
            (None: 2 (b + |d|)). platform_width: chassis width [m] (None: 2 b - 2 wheel_width - 0.02).
        platform_height: chassis height [m]. platform_clearance: chassis bottom above the floor [m].
        wheel_mass: mass of each driving wheel [kg]. wheel_width: its width [m].
        wheel_contact: one of :data:`WHEEL_CONTACTS` (``"point"``: a thin disc, the kinematic
            model's wheel; ``"cylinder"``: a wheel ``wheel_width`` wide).
        caster_radius: caster sphere radius [m]. caster_mass: each caster's mass [kg].
        caster_offset: distance of the front and back casters from the axle midpoint along the
            heading [m] (None: the chassis half-length minus the caster radius).
        link_mass: mass of an arm link whose URDF has no ``<inertial>`` [kg].
        armature: rotor inertia added to every actuated joint [kg m^2].
        max_tilt: the run stops (the platform tipped over) when the chassis tilts more than this [rad].
    """

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)

    timestep: float = 0.001
    integrator: str = "implicitfast"
    wheel_kv: float = 100.0
    arm_kv: float = 200.0
    wheel_friction: float = 1.0
    caster_friction: float = 0.0
    gravity_compensation: bool = True
    contact_timeconst: float = 0.005
    platform_mass: float = 40.0
    platform_length: float | None = None
    platform_width: float | None = None
    platform_height: float = 0.2
    platform_clearance: float = 0.05
    wheel_mass: float = 2.0
    wheel_width: float = 0.05
    wheel_contact: str = "point"
    caster_radius: float = 0.04
    caster_mass: float = 0.5
    caster_offset: float | None = None
    link_mass: float = 2.0
    armature: float = 0.01
    max_tilt: float = 0.7853981633974483

    @field_validator("*", mode="before")
    @classmethod
    def _numbers(cls, v: Any, info: Any) -> Any:
        name = str(info.field_name)
        if name in ("integrator", "gravity_compensation", "wheel_contact"):
            return v
        if v is None and name in ("platform_length", "platform_width", "caster_offset"):
            return v
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"[plant] {name} must be a finite number, got {v!r}", name=name, value=v)
        positive = name not in ("wheel_friction", "caster_friction", "armature", "platform_clearance")
        if (positive and v <= 0) or v < 0:
            raise ConfigError(f"[plant] {name} must be {'positive' if positive else 'non-negative'}, got {v!r}",
                              name=name, value=v)
        return float(v)

    @field_validator("integrator", "wheel_contact")
    @classmethod
    def _choice(cls, v: str, info: Any) -> str:
        name = str(info.field_name)
        choices = INTEGRATORS if name == "integrator" else WHEEL_CONTACTS
        if v not in choices:
            raise ConfigError(f"[plant] {name} must be one of {list(choices)}, got {v!r}", name=name, value=v)
        return v

    @model_validator(mode="after")
    def _consistent(self) -> PlantSettings:
        if self.max_tilt > math.pi:  # a tilt is at most pi: a larger limit would never stop a run
            raise ConfigError(f"[plant] max_tilt must be at most pi rad, got {self.max_tilt!r}", name="max_tilt",
                              value=self.max_tilt)
        if self.contact_timeconst < 2 * self.timestep:
            raise ConfigError(f"[plant] contact_timeconst {self.contact_timeconst} s must be at least twice the "
                              f"timestep {self.timestep} s", name="contact_timeconst", value=self.contact_timeconst)
        return self

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values."""
        return self.model_dump()


KEYS = tuple(PlantSettings.model_fields)


def plant_settings(table: Mapping[str, Any] | PlantSettings | None = None) -> PlantSettings:
    """Validated :class:`PlantSettings` from a ``[plant]`` table (missing keys take their defaults).

    Raises:
        ConfigError: an unknown key (the closest known one suggested) or a bad value, naming it.
    """
    if isinstance(table, PlantSettings):
        return table
    if table is None:
        return PlantSettings()
    if not isinstance(table, Mapping):
        raise ConfigError(f"[plant] must be a table, got {table!r}", name="plant", value=table)
    for key in table:
        if key not in KEYS:
            raise unknown_name("[plant] key", key, KEYS, field=str(key))
    values = dict(table)
    for key in ("integrator", "wheel_contact"):
        if key in values and not isinstance(values[key], str):
            raise ConfigError(f"[plant] {key} must be a string, got {values[key]!r}", name=key, value=values[key])
    if "gravity_compensation" in values and not isinstance(values["gravity_compensation"], bool):
        v = values["gravity_compensation"]
        raise ConfigError(f"[plant] gravity_compensation must be true or false, got {v!r}",
                          name="gravity_compensation", value=v)
    try:
        return PlantSettings(**values)
    except ValidationError as exc:
        err = exc.errors()[0]
        cause = (err.get("ctx") or {}).get("error")
        if isinstance(cause, ConfigError):
            raise cause from None
        name = ".".join(str(p) for p in err.get("loc", ())) or "plant"
        raise ConfigError(f"[plant] {name}: {err.get('msg')}, got {err.get('input')!r}", name=name,
                          value=err.get("input")) from None


def load_plant_file(path: str | Path) -> dict[str, Any]:
    """The ``[plant]`` table of a TOML file (the file may hold other tables, which are ignored).

    Raises:
        ConfigError: the file cannot be read or parsed, or has no ``[plant]`` table.
    """
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read plant file {str(p)!r}: {type(exc).__name__}: {exc}", name="plant_file",
                          value=str(p)) from None
    table = doc.get("plant")
    if not isinstance(table, dict):
        raise ConfigError(f"plant file {str(p)!r} has no [plant] table", name="plant_file", value=str(p))
    return table


__all__ = ["INTEGRATORS", "KEYS", "WHEEL_CONTACTS", "PlantSettings", "load_plant_file", "plant_settings"]
