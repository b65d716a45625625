"""A robot as a run records it, and the robot rebuilt from that record (for a replay anywhere).

The record names q's coordinates (``coordinates``: the wheel joints, then the chain's) and
carries what a replay needs under ``source``:

* a shipped robot whose URDF comes from a package: its name, the package, its version and a
  content hash (SHA-256 of the robot file and the URDF text); the replay loads the shipped robot
  and refuses one whose description changed;
* any other robot: the robot-file table and the URDF text, rebuilt with the same parser and guards
  as a URDF file. Nothing the record names is imported.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .errors import ConfigError, ModelError
from .robot import Platform, Robot, build_robot, load_robot


def robot_record(robot: Robot) -> dict[str, Any]:
    """The JSON-ready record of ``robot`` (lengths [m])."""
    pl = robot.platform
    rec: dict[str, Any] = {
        "name": robot.name, "urdf": str(robot.urdf_path), "ee_frame": robot.ee_frame,
        "base_frame": robot.base_frame, "n_arm": robot.n_arm, "coordinates": list(robot.coordinates),
        "platform": {"wheel_radius_m": pl.wheel_radius, "half_axle_m": pl.half_axle, "offset_m": pl.offset},
    }
    src = robot.source
    if src is not None:
        src = dict(src)
        if "spec" in src and robot.wheel_joints is None:  # the platform in use (with_platform included)
            src["spec"] = {**src["spec"], "platform": {"wheel_radius": pl.wheel_radius, "half_axle": pl.half_axle,
                                                       "offset": pl.offset}}
        rec["source"] = src
    return rec


def robot_from_record(rec: dict[str, Any]) -> Robot:
    """The robot of a run's record (see the module docstring).

    Raises:
        ModelError: the record is malformed, the shipped robot is not installed or its description
            differs from the run's (hash), or the recorded description cannot be used.
    """
    src = rec.get("source")
    if not isinstance(src, dict):
        raise ModelError(f"the run's robot record has no usable source: {src!r}")
    if "shipped" in src:
        name = src.get("shipped")
        if not isinstance(name, str):
            raise ModelError(f"the run's shipped robot name {name!r} is not a string")
        try:
            robot = load_robot(name)
        except ConfigError as exc:
            raise ModelError(f"the run's robot {name!r} is not shipped here: {exc}") from None
        here = robot.source or {}
        if here.get("sha256") != src.get("sha256"):
            raise ModelError(f"the run's robot {name!r} came from {src.get('package')} {src.get('version')}; the "
                             f"installed {here.get('package')} {here.get('version')} describes it differently "
                             "(content hash); install the run's version to replay it")
        pl = rec.get("platform")
        if robot.wheel_joints is None and isinstance(pl, dict):  # the platform in use (with_platform)
            try:
                used = Platform(pl["wheel_radius_m"], pl["half_axle_m"], pl["offset_m"])
            except (KeyError, TypeError, ConfigError) as exc:
                raise ModelError(f"the run's platform {pl!r} cannot be used: {exc}") from None
            robot = robot.with_platform(used)
        return robot
    spec, text = src.get("spec"), src.get("urdf_text")
    if not isinstance(spec, dict) or not isinstance(text, str):
        raise ModelError("the run's robot record holds no robot-file table and URDF text")
    from .robot import _check_spec

    label = Path("<the run's robot record>")
    _check_spec(spec, label)
    spl = spec.get("platform")
    platform: Platform | None = None
    if isinstance(spl, dict) and "wheels" not in spl and spl:
        try:
            platform = Platform(**spl)
        except (TypeError, ConfigError) as exc:
            raise ModelError(f"the run's platform {spl!r} cannot be used: {exc}") from None
    return build_robot(spec, label=str(spec.get("name", rec.get("name", "robot"))), spec_path=label,
                       urdf_path=Path(str(rec.get("urdf", "robot.urdf"))), urdf_text=text, platform=platform,
                       source=src)
