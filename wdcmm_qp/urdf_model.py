"""The kinematic tree of a URDF file: joints, the path between two links, wheel geometry.

A path from ``base_frame`` to ``ee_frame`` may climb through fixed joints before it descends
(REP-103 frames such as UR5's ``base``, a child of ``base_link``): each climbed joint becomes a
fixed joint with the inverse origin. Lengths [m], angles [rad].
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ModelError

#: Joint types a chain may hold.
KINDS = ("revolute", "continuous", "prismatic", "fixed")


@dataclass(frozen=True)
class JointSpec:
    """One URDF joint of the chain: origin, axis and limits (angles [rad], lengths [m]).

    Attributes:
        kind: "revolute", "continuous" (angle [rad]), "prismatic" (displacement [m]) or "fixed".
        lower, upper: position limits [rad] or [m] (infinite where none).
        velocity: velocity limit [rad/s] or [m/s] (+inf where none).
        frozen: a value held fixed (the robot file's ``freeze``), or None.
        mimic: ``(leader, multiplier, offset)``: the value is ``multiplier * leader + offset``.
    """

    name: str
    kind: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float = -math.inf
    upper: float = math.inf
    velocity: float = math.inf
    frozen: float | None = None
    mimic: tuple[str, float, float] | None = None

    @property
    def actuated(self) -> bool:
        """The joint moves (not a fixed joint); it may still be frozen or mimic another."""
        return self.kind != "fixed"

    @property
    def coordinate(self) -> bool:
        """The joint is a coordinate of q: it moves, is not frozen and follows no leader."""
        return self.actuated and self.frozen is None and self.mimic is None


def rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(y) Ry(p) Rx(r)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def matrix_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] of a rotation matrix (inverse of :func:`rpy_matrix`)."""
    sp = -float(R[2, 0])
    if abs(sp) >= 1.0 - 1e-15:  # gimbal lock: roll folded into yaw
        pitch = math.copysign(math.pi / 2, sp)
        return 0.0, pitch, math.atan2(-float(R[0, 1]), float(R[1, 1]))
    return (math.atan2(float(R[2, 1]), float(R[2, 2])), math.asin(sp),
            math.atan2(float(R[1, 0]), float(R[0, 0])))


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


class UrdfTree:
    """The links and joints of a URDF file (or of URDF text), indexed by child link.

    Raises:
        ModelError: the text cannot be parsed or its root is not ``<robot>``.
    """

    def __init__(self, path: Path, text: str | None = None) -> None:
        self.path = path
        try:
            root = ET.fromstring(text) if text is not None else ET.parse(path).getroot()
        except (ET.ParseError, OSError) as exc:
            raise ModelError(f"cannot parse URDF {str(path)!r}: {exc}") from exc
        if root.tag != "robot":
            raise ModelError(f"{path}: root element is <{root.tag}>, not <robot>")
        self.links = {str(ln.get("name")): ln for ln in root.findall("link") if ln.get("name")}
        self.joints = {str(j.get("name")): j for j in root.findall("joint")}
        self.by_child: dict[str, ET.Element] = {}
        for j in root.findall("joint"):
            child = j.find("child")
            if child is not None and child.get("link"):
                self.by_child[str(child.get("link"))] = j

    def check_link(self, label: str, frame: str) -> None:
        if frame not in self.links:
            raise ModelError(f"{self.path}: {label} {frame!r} is not a link of the URDF "
                             f"(links: {sorted(self.links)})")

    def ancestors(self, link: str) -> list[tuple[str, ET.Element]]:
        """``(link, joint above it)`` from ``link`` up to the root (a cycle is refused)."""
        out: list[tuple[str, ET.Element]] = []
        seen = {link}
        while link in self.by_child:
            jel = self.by_child[link]
            out.append((link, jel))
            parent = jel.find("parent")
            link = str(parent.get("link")) if parent is not None else ""
            if link in seen:
                raise ModelError(f"{self.path}: the joints above link {link!r} form a cycle")
            seen.add(link)
        return out

    def joint(self, el: ET.Element) -> JointSpec:
        """The :class:`JointSpec` of a ``<joint>`` element (limits of revolute, continuous, prismatic)."""
        path = self.path
        name = str(el.get("name"))
        kind = str(el.get("type"))
        if kind not in KINDS:
            raise ModelError(f"{path}: joint {name!r} has type {kind!r}; only revolute, continuous, "
                             "prismatic and fixed joints are supported")
        origin = el.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, (0.0, 0.0, 0.0),
                      f"joint {name!r} origin xyz", path)
        rpy = _floats(origin.get("rpy") if origin is not None else None, (0.0, 0.0, 0.0),
                      f"joint {name!r} origin rpy", path)
        axis_el = el.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, (1.0, 0.0, 0.0),
                       f"joint {name!r} axis", path)
        if kind != "fixed":
            norm = math.sqrt(sum(a * a for a in axis))
            if norm < 1e-12:
                raise ModelError(f"{path}: joint {name!r} has a zero axis")
            axis = tuple(a / norm for a in axis)
        lower, upper, vel = -math.inf, math.inf, math.inf
        lim = el.find("limit")
        if lim is not None and kind != "fixed":
            try:
                if kind != "continuous":
                    lower = float(lim.get("lower", "-inf"))
                    upper = float(lim.get("upper", "inf"))
                vel = float(lim.get("velocity", "inf"))
            except ValueError as exc:
                raise ModelError(f"{path}: joint {name!r} <limit> {dict(lim.attrib)!r} is not numeric") from exc
            if not lower <= upper:
                raise ModelError(f"{path}: joint {name!r} has lower limit {lower} > upper {upper}")
            if not vel > 0:
                raise ModelError(f"{path}: joint {name!r} has velocity limit {vel}, not > 0")
        mimic = None
        mel = el.find("mimic")
        if mel is not None and kind != "fixed":
            try:
                mimic = (str(mel.get("joint")), float(mel.get("multiplier", "1")), float(mel.get("offset", "0")))
            except ValueError as exc:
                raise ModelError(f"{path}: joint {name!r} <mimic> {dict(mel.attrib)!r} is not numeric") from exc
            if not all(math.isfinite(v) for v in mimic[1:]):
                raise ModelError(f"{path}: joint {name!r} <mimic> {dict(mel.attrib)!r} is not finite")
        return JointSpec(name, kind, xyz, rpy, axis, lower, upper, vel,  # type: ignore[arg-type]
                         mimic=mimic)

    def path_between(self, base: str, tip: str) -> list[JointSpec]:
        """Joints from link ``base`` to link ``tip``; the climbed ones (fixed only) inverted.

        Raises:
            ModelError: a frame is missing, the links are not connected, or the path climbs
                through a moving joint (``tip`` not below ``base``).
        """
        self.check_link("base_frame", base)
        self.check_link("ee_frame", tip)
        up_tip = self.ancestors(tip)
        up_base = self.ancestors(base)
        tip_links = [tip] + [str(j.find("parent").get("link")) for _, j in up_tip]  # type: ignore[union-attr]
        base_links = [base] + [str(j.find("parent").get("link")) for _, j in up_base]  # type: ignore[union-attr]
        common = next((ln for ln in base_links if ln in tip_links), None)
        if common is None:
            raise ModelError(f"{self.path}: ee_frame {tip!r} and base_frame {base!r} are not connected")
        out: list[JointSpec] = []
        for _, jel in up_base[:base_links.index(common)]:
            j = self.joint(jel)
            if j.kind != "fixed":
                raise ModelError(f"{self.path}: ee_frame {tip!r} is not below base_frame {base!r}: the "
                                 f"path climbs through the {j.kind} joint {j.name!r}")
            R = rpy_matrix(j.rpy).T
            out.append(JointSpec(f"{j.name} (inverted)", "fixed", tuple(-R @ np.array(j.xyz)),  # type: ignore[arg-type]
                                 matrix_rpy(R), (1.0, 0.0, 0.0)))
        down = [self.joint(jel) for _, jel in up_tip[:tip_links.index(common)]]
        return out + down[::-1]

    def cylinder_radius(self, link: str) -> float | None:
        """Radius [m] of the first collision (else visual) cylinder of ``link``, or None."""
        el = self.links.get(link)
        if el is None:
            return None
        for tag in ("collision", "visual"):
            for part in el.findall(tag):
                cyl = part.find("geometry/cylinder")
                if cyl is not None and cyl.get("radius"):
                    try:
                        r = float(str(cyl.get("radius")))
                    except ValueError:
                        continue
                    if math.isfinite(r) and r > 0:
                        return r
        return None


def compose(chain: list[JointSpec] | tuple[JointSpec, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation of the frame after the origins of ``chain`` (joints at zero)."""
    R, t = np.eye(3), np.zeros(3)
    for j in chain:
        t = t + R @ np.array(j.xyz)
        R = R @ rpy_matrix(j.rpy)
    return R, t
