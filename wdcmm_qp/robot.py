"""Robot description: a serial arm (URDF) on a differential-drive platform.

The arm is read from a URDF: the chain of joints from ``base_frame`` (the mounting point C on
the platform, on the ground plane) to ``ee_frame``. The platform is three numbers (r, b, d) of
docs/model.md. Nothing here is specific to one arm: any chain of revolute / continuous / fixed
joints works, of any length.

A robot is described by a small TOML file (see ``wdcmm_qp/robots/wmsdm.toml``) or built directly
with :func:`load_robot` from a URDF path.
"""

from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError, ModelError

ROBOTS_DIR = Path(str(resources.files("wdcmm_qp") / "robots"))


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
        for name in ("wheel_radius", "half_axle"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"platform {name} must be a finite positive length [m], got {v!r}",
                                  name=name, value=v)
        if isinstance(self.offset, bool) or not (isinstance(self.offset, (int, float))
                                                 and math.isfinite(self.offset)):
            raise ConfigError(f"platform offset must be a finite length [m], got {self.offset!r}",
                              name="offset", value=self.offset)


@dataclass(frozen=True)
class JointSpec:
    """One URDF joint of the chain: origin, axis and limits (angles [rad], lengths [m])."""

    name: str
    kind: str  # "revolute", "continuous" or "fixed"
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float = -math.inf
    upper: float = math.inf
    velocity: float = math.inf

    @property
    def actuated(self) -> bool:
        return self.kind != "fixed"


@dataclass(frozen=True)
class Robot:
    """A wheeled mobile manipulator: the arm chain and the platform.

    Attributes:
        name: a label.
        urdf_path: the URDF file the chain was read from.
        base_frame: URDF link at the mounting point C.
        ee_frame: URDF link of the end-effector.
        chain: joints from base to end-effector, in order (fixed joints included).
        platform: the differential-drive geometry.
    """

    name: str
    urdf_path: Path
    base_frame: str
    ee_frame: str
    chain: tuple[JointSpec, ...]
    platform: Platform = field(default_factory=Platform)

    @property
    def arm_joints(self) -> tuple[JointSpec, ...]:
        """The actuated joints of the arm, in chain order."""
        return tuple(j for j in self.chain if j.actuated)

    @property
    def n_arm(self) -> int:
        """n, the number of arm joints."""
        return len(self.arm_joints)

    @property
    def n_q(self) -> int:
        """2 + n: the length of q = [phi_l, phi_r, theta]."""
        return 2 + self.n_arm

    @property
    def joint_lower(self) -> np.ndarray:
        """Arm joint lower limits from the URDF [rad] (-inf where none)."""
        return np.array([j.lower for j in self.arm_joints])

    @property
    def joint_upper(self) -> np.ndarray:
        """Arm joint upper limits from the URDF [rad] (+inf where none)."""
        return np.array([j.upper for j in self.arm_joints])

    @property
    def joint_velocity_limit(self) -> np.ndarray:
        """Arm joint velocity limits from the URDF [rad/s] (+inf where none)."""
        return np.array([j.velocity for j in self.arm_joints])

    def with_platform(self, platform: Platform) -> Robot:
        """The same arm on another platform geometry."""
        return replace(self, platform=platform)


def _floats(text: str | None, default: tuple[float, ...], what: str, path: Path) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        vals = tuple(float(t) for t in text.split())
    except ValueError as exc:
        raise ModelError(f"{path}: {what} {text!r} is not a list of numbers") from exc
    if len(vals) != len(default) or not all(math.isfinite(v) for v in vals):
        raise ModelError(f"{path}: {what} {text!r} must be {len(default)} finite numbers")
    return vals


def parse_chain(urdf_path: Path, base_frame: str, ee_frame: str) -> tuple[JointSpec, ...]:
    """Read the joint chain from ``base_frame`` to ``ee_frame`` out of a URDF file.

    Raises:
        ModelError: the file cannot be parsed, a frame is missing, the frames are not connected,
            the joints above ``ee_frame`` form a cycle, or a joint type other than revolute /
            continuous / fixed lies on the chain.
    """
    try:
        root = ET.parse(urdf_path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise ModelError(f"cannot parse URDF {str(urdf_path)!r}: {exc}") from exc
    if root.tag != "robot":
        raise ModelError(f"{urdf_path}: root element is <{root.tag}>, not <robot>")
    links = {ln.get("name") for ln in root.findall("link")}
    for label, frame in (("base_frame", base_frame), ("ee_frame", ee_frame)):
        if frame not in links:
            raise ModelError(f"{urdf_path}: {label} {frame!r} is not a link of the URDF "
                             f"(links: {sorted(n for n in links if n)})")
    by_child: dict[str, ET.Element] = {}
    for j in root.findall("joint"):
        child = j.find("child")
        if child is not None and child.get("link"):
            by_child[str(child.get("link"))] = j
    chain_el: list[ET.Element] = []
    link = ee_frame
    seen = {link}
    while link != base_frame:
        jel = by_child.get(link)
        if jel is None:
            raise ModelError(f"{urdf_path}: ee_frame {ee_frame!r} is not below base_frame {base_frame!r}")
        parent = jel.find("parent")
        up = str(parent.get("link")) if parent is not None else ""
        if up in seen:
            raise ModelError(f"{urdf_path}: the joints above ee_frame {ee_frame!r} form a cycle (joint "
                             f"{jel.get('name')!r} leads back to link {up!r}); a URDF is a tree")
        seen.add(up)
        chain_el.append(jel)
        link = up
    chain: list[JointSpec] = []
    for j in reversed(chain_el):
        name = str(j.get("name"))
        kind = str(j.get("type"))
        if kind not in ("revolute", "continuous", "fixed"):
            raise ModelError(f"{urdf_path}: joint {name!r} has type {kind!r}; only revolute, "
                             "continuous and fixed joints are supported")
        origin = j.find("origin")
        o_xyz = origin.get("xyz") if origin is not None else None
        o_rpy = origin.get("rpy") if origin is not None else None
        xyz = _floats(o_xyz, (0.0, 0.0, 0.0), f"joint {name!r} origin xyz", urdf_path)
        rpy = _floats(o_rpy, (0.0, 0.0, 0.0), f"joint {name!r} origin rpy", urdf_path)
        axis_el = j.find("axis")
        a_xyz = axis_el.get("xyz") if axis_el is not None else None
        axis = _floats(a_xyz, (1.0, 0.0, 0.0), f"joint {name!r} axis", urdf_path)
        norm = math.sqrt(sum(a * a for a in axis))
        if kind != "fixed" and norm < 1e-12:
            raise ModelError(f"{urdf_path}: joint {name!r} has a zero axis")
        if kind != "fixed":
            axis = tuple(a / norm for a in axis)
        lower, upper, vel = -math.inf, math.inf, math.inf
        lim = j.find("limit")
        if lim is not None and kind == "revolute":
            try:
                lower = float(lim.get("lower", "-inf"))
                upper = float(lim.get("upper", "inf"))
                vel = float(lim.get("velocity", "inf"))
            except ValueError as exc:
                raise ModelError(f"{urdf_path}: joint {name!r} <limit> {dict(lim.attrib)!r} is not numeric") from exc
            if not lower <= upper:
                raise ModelError(f"{urdf_path}: joint {name!r} has lower limit {lower} > upper {upper}")
        chain.append(JointSpec(name, kind, xyz, rpy, axis, lower, upper, vel))  # type: ignore[arg-type]
    if not any(j.actuated for j in chain):
        raise ModelError(f"{urdf_path}: no actuated joint between {base_frame!r} and {ee_frame!r}")
    return tuple(chain)


#: The keys of a robot TOML file, and of its ``[platform]`` table.
ROBOT_KEYS = ("name", "description", "urdf", "base_frame", "ee_frame", "platform")
PLATFORM_KEYS = ("wheel_radius", "half_axle", "offset")


def _check_spec(spec: dict[str, Any], path: Path) -> None:
    """Every key known (the closest one suggested), strings where strings belong, ``[platform]`` a table.

    Raises:
        ModelError: naming the file and the bad key or value.
    """
    import difflib

    for keys, table, where in ((ROBOT_KEYS, spec, ""), (PLATFORM_KEYS, spec.get("platform"), "[platform] ")):
        if not isinstance(table, dict):
            if table is not None:
                raise ModelError(f"robot file {str(path)!r}: [platform] must be a table, got {table!r}")
            continue
        for key in table:
            if key not in keys:
                close = difflib.get_close_matches(str(key), keys, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise ModelError(f"robot file {str(path)!r}: unknown {where}key {key!r}{hint}; known: {list(keys)}")
    for key in ("name", "description", "urdf", "base_frame", "ee_frame"):
        if key in spec and not isinstance(spec[key], str):
            raise ModelError(f"robot file {str(path)!r}: {key} must be a string, got {spec[key]!r}")


def load_robot(
    name_or_path: str | Path = "wmsdm",
    *,
    urdf: str | Path | None = None,
    base_frame: str | None = None,
    ee_frame: str | None = None,
    platform: Platform | None = None,
) -> Robot:
    """Load a robot by name (a TOML file shipped in ``wdcmm_qp/robots``), by TOML path, or from a URDF.

    Args:
        name_or_path: a shipped robot name (``"wmsdm"``, ``"iiwa7_like"``), a robot TOML path,
            or a URDF path (then ``base_frame`` and ``ee_frame`` are required).
        urdf: override the URDF file named in the TOML.
        base_frame: URDF link at the mounting point C.
        ee_frame: URDF link of the end-effector.
        platform: platform geometry (r, b, d) [m]; default: the TOML's, else the WMSDM's (docs/model.md).

    Raises:
        ConfigError: unknown name. ModelError: unreadable or unsuitable description.
    """
    p = Path(name_or_path)
    spec: dict = {}
    spec_dir = ROBOTS_DIR
    if p.suffix == ".urdf":
        urdf_path = p
        label = p.stem
    else:
        toml_path = p if p.suffix == ".toml" else ROBOTS_DIR / f"{name_or_path}.toml"
        if not toml_path.is_file():
            known = sorted(f.stem for f in ROBOTS_DIR.glob("*.toml"))
            raise ConfigError(f"unknown robot {str(name_or_path)!r}; shipped robots: {known}, "
                              "or give a .toml / .urdf path", name="robot", value=name_or_path)
        from .infra.inputs import read_input_text

        try:
            text = read_input_text(toml_path, what="robot file")
        except ConfigError as exc:
            raise ModelError(f"cannot parse robot file: {exc}") from None
        try:
            spec = tomllib.loads(text)
        except (tomllib.TOMLDecodeError, RecursionError) as exc:
            raise ModelError(f"cannot parse robot file {str(toml_path)!r}: {type(exc).__name__}: {exc}") from None
        spec_dir = toml_path.parent
        _check_spec(spec, toml_path)
        label = str(spec.get("name", toml_path.stem))
        if "urdf" not in spec:
            raise ModelError(f"robot file {str(toml_path)!r} names no urdf")
        urdf_path = spec_dir / str(spec["urdf"])
    if urdf is not None:
        urdf_path = Path(urdf)
    base = base_frame or spec.get("base_frame")
    ee = ee_frame or spec.get("ee_frame")
    if not base or not ee:
        raise ConfigError("base_frame and ee_frame are required with a bare URDF",
                          name="ee_frame", value=ee)
    if not Path(urdf_path).is_file():
        raise ModelError(f"URDF file {str(urdf_path)!r} does not exist")
    if platform is None:
        pl = spec.get("platform", {})
        try:
            platform = Platform(**pl) if pl else Platform()
        except TypeError as exc:
            raise ModelError(f"bad [platform] table {pl!r}: {exc}") from exc
    chain = parse_chain(Path(urdf_path), str(base), str(ee))
    return Robot(label, Path(urdf_path), str(base), str(ee), chain, platform)
