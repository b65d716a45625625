"""The suite definition file: trajectories with their initial states, the success criterion, validated.

A suite file (the shipped ``standard_v1.toml``, or a user's) holds ``name``, ``version``, ``dt``
[s], a ``[success]`` table (:class:`Success`), ``[home.<robot>]`` initial arm joints, a
``[quick]`` subset and one ``[[trajectory]]`` table per trajectory (:class:`TrajectoryEntry`). A
user's trajectory file holds ``[[trajectory]]`` tables (and optionally ``[home.<robot>]``) only.
Every table is a pydantic model that refuses unknown keys and takes numbers only as numbers
(``duration = "1"`` is refused, as on the command line); a bad file is a
:class:`~wdcmm_qp.errors.ConfigError` naming the file, the field and the value.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictFloat, StrictInt, ValidationError, field_validator

from ..errors import ConfigError

STANDARD = "standard_v1"
"""The default suite (``wdcmm_qp/suite/standard_v1.toml``)."""

_MODEL = ConfigDict(frozen=True, extra="forbid")


def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError("must be finite")
    return v


class Success(BaseModel):
    """When a run counts as a success: it completes, and all of these hold over the whole run.

    Attributes:
        max_position_error_m: bound on |r_d - r| [m].
        min_w_arm_ratio: bound from below on w_arm(t) / w_arm(0) [-].
        wheel_velocity_rad_s, joint_velocity_rad_s: bounds on |phi-dot| and |theta-dot| [rad/s].
        velocity_tolerance_rad_s: allowed excess over those bounds [rad/s].
    """

    model_config = _MODEL
    max_position_error_m: float = Field(strict=True, gt=0, allow_inf_nan=False)
    min_w_arm_ratio: float = Field(strict=True, ge=0, lt=1)
    wheel_velocity_rad_s: float = Field(strict=True, gt=0, allow_inf_nan=False)
    joint_velocity_rad_s: float = Field(strict=True, gt=0, allow_inf_nan=False)
    velocity_tolerance_rad_s: float = Field(strict=True, ge=0, allow_inf_nan=False)

    def velocity_bounds(self, robot: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """The wheel (2,) and joint (n,) velocity bounds a run of ``robot`` is judged against [rad/s]:
        the criterion's, except where a robot whose file says ``limits = "urdf"`` has a URDF limit
        (its wheel joints' [rad/s], its arm coordinates' [rad/s] or, prismatic, [m/s])."""
        if robot is None:
            return np.full(2, self.wheel_velocity_rad_s), np.array([self.joint_velocity_rad_s])
        wheel = np.full(2, self.wheel_velocity_rad_s)
        joint = np.full(robot.n_arm, self.joint_velocity_rad_s)
        if getattr(robot, "own_limits", False):
            wv, jv = robot.wheel_velocity_limit, robot.joint_velocity_limit
            wheel = np.where(np.isfinite(wv), wv, wheel)
            joint = np.where(np.isfinite(jv), jv, joint)
        return wheel, joint


class Home(BaseModel):
    """A robot's default initial arm joints [rad]."""

    model_config = _MODEL
    theta0: tuple[StrictFloat, ...] = Field(min_length=1)

    @field_validator("theta0")
    @classmethod
    def _finite_joints(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        return tuple(_finite(x) for x in v)


class TrajectoryEntry(BaseModel):
    """One trajectory of a suite, with its initial state and duration.

    Attributes:
        id: short name (lowercase letters, digits, ``_``, ``-``), unique in the suite.
        kind: a trajectory name (``circle``, ``v``, ``helix``, ``lissajous``, ``waypoints``), a CSV
            file, ``module:function``, or ``random_reach`` (:mod:`.reaching`).
        description, stress: what it is, and why it stresses a redundancy resolution scheme.
        duration: D [s]. phi0: initial heading [rad]. xy0: initial mount point [m].
        theta0: initial arm joints per robot name [rad] (else the suite's ``[home.<robot>]``).
        params: the kind's other parameters.
    """

    model_config = _MODEL
    id: str = Field(pattern=r"^[a-z0-9][a-z0-9_-]{0,39}$")
    kind: str = Field(min_length=1)
    description: str = ""
    stress: str = ""
    duration: float = Field(strict=True, gt=0, allow_inf_nan=False)
    phi0: float = Field(strict=True, allow_inf_nan=False)
    xy0: tuple[StrictFloat, StrictFloat] = (0.0, 0.0)
    theta0: dict[str, tuple[StrictFloat, ...]] = Field(default_factory=dict)
    params: dict[str, Any] = Field(default_factory=dict)

    @field_validator("params")
    @classmethod
    def _no_state(cls, v: dict[str, Any]) -> dict[str, Any]:
        given = sorted(set(v) & {"duration", "phi0", "xy0", "theta0"})
        if given:
            raise ValueError(f"{given} belong to the trajectory's table, not to its params")
        return v


class Quick(BaseModel):
    """The subset of ``--quick``: trajectory ids, formulations, robots, and the duration of each run [s]."""

    model_config = _MODEL
    trajectories: tuple[str, ...] = Field(min_length=1)
    formulations: tuple[str, ...] = Field(min_length=1)
    robots: tuple[str, ...] = Field(min_length=1)
    duration: float = Field(strict=True, gt=0, allow_inf_nan=False)


class TrajectoryFile(BaseModel):
    """A user's trajectory file: ``[[trajectory]]`` tables and optional ``[home.<robot>]`` tables."""

    model_config = _MODEL
    trajectory: tuple[TrajectoryEntry, ...] = Field(min_length=1)
    home: dict[str, Home] = Field(default_factory=dict)


class SuiteFile(TrajectoryFile):
    """A whole suite (module docstring)."""

    name: str = Field(min_length=1)
    version: StrictInt = Field(ge=1)
    description: str = ""
    dt: float = Field(strict=True, gt=0, allow_inf_nan=False)
    success: Success
    quick: Quick


def _read(path: Path, what: str) -> dict[str, Any]:
    from ..infra.inputs import read_input_text

    text = read_input_text(path, what=what)
    try:
        return tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise ConfigError(f"{what} {str(path)!r} is not valid TOML: {exc}", name=what, value=str(path)) from None


def _validate(model: type[TrajectoryFile], data: dict[str, Any], path: Path, what: str) -> Any:
    try:
        doc = model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err.get("loc", ())) or what
        raise ConfigError(f"{what} {str(path)!r}: {loc}: {err.get('msg')}, got {err.get('input')!r}",
                          name=loc, value=err.get("input")) from None
    ids = [t.id for t in doc.trajectory]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ConfigError(f"{what} {str(path)!r}: trajectory id {dup[0]!r} appears more than once",
                          name="id", value=dup[0])
    return doc


def standard_path(name: str = STANDARD) -> Path:
    """The shipped suite file ``name`` (``standard_v1``)."""
    return Path(str(resources.files(__package__).joinpath(f"{name}.toml")))


def load_suite(path: str | Path | None = None) -> SuiteFile:
    """The suite file at ``path`` (default: the shipped :data:`STANDARD`), validated.

    Raises:
        ConfigError: unreadable file, bad TOML, unknown key, bad value, duplicate id.
    """
    p = standard_path() if path is None else Path(path)
    return _validate(SuiteFile, _read(p, "suite file"), p, "suite file")  # type: ignore[no-any-return]


def load_trajectory_file(path: str | Path) -> TrajectoryFile:
    """A user's trajectory file, validated; relative CSV / ``.py`` kinds are resolved against its folder.

    Raises:
        ConfigError: unreadable file, bad TOML, unknown key, bad value, duplicate id.
    """
    p = Path(path)
    doc: TrajectoryFile = _validate(TrajectoryFile, _read(p, "trajectory file"), p, "trajectory file")
    entries = []
    for t in doc.trajectory:
        kind = t.kind
        head = kind.rsplit(":", 1)[0] if ":" in kind else kind
        if (head.endswith(".py") or kind.lower().endswith(".csv")) and not Path(head).is_absolute():
            kind = str(p.parent / kind)
        entries.append(t.model_copy(update={"kind": kind}))
    return doc.model_copy(update={"trajectory": tuple(entries)})
