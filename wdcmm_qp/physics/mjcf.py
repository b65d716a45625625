"""An MJCF model of a :class:`~wdcmm_qp.robot.Robot`, generated from its URDF and robot file.

The model (all lengths [m], masses [kg]):

* ``chassis``: a body on a free joint whose frame is the mounting point C on the floor (z = 0),
  x along the heading; a box of ``platform_mass`` (visual and inertial only, it does not collide).
* ``wheel_left`` / ``wheel_right``: wheels of radius r (a disc's inertia) on hinges about the
  chassis y axis at ``(-d, +-b, r)`` (the axle midpoint is d behind C), positive angle = rolling
  forward, each driven by a velocity actuator (gain ``wheel_kv``), sliding friction
  ``wheel_friction``. Their contact with the floor is one point under the wheel's centre (a sphere
  of radius r: the thin rolling disc of the kinematic model) or, with ``wheel_contact =
  "cylinder"``, a cylinder ``wheel_width`` wide (touching along a line, so it scrubs when turning).
* ``caster_front`` / ``caster_back``: spheres on the centre line, ``caster_offset`` ahead of and
  behind the axle midpoint, touching the floor; frictionless (contact dimension 1) unless
  ``caster_friction`` > 0.
* the arm: one body per URDF joint of the chain from ``base_frame`` (at C) to ``ee_frame``, the
  joint's origin as the body's position and orientation and its axis as a hinge, so the model's
  kinematics is the URDF's; each link's inertial from the URDF where given, else ``link_mass`` at
  the middle of the segment to the next joint with a thin rod's inertia; a velocity actuator
  (gain ``arm_kv``) on every joint; gravity compensated when ``gravity_compensation``.
* the site ``ee`` at the end-effector frame, and the site ``axle_mid`` on the floor under the
  axle midpoint.

:func:`build_model` compiles it with MuJoCo and checks that the model's end effector equals the
project's forward kinematics (:class:`~wdcmm_qp.kinematics.Kinematics`) at the initial state
before any physics step (:data:`EE_CHECK_TOLERANCE`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ModelError
from ..robot import Robot
from .settings import PlantSettings

#: The model's end effector must equal the forward kinematics to this [m] at the initial state.
EE_CHECK_TOLERANCE = 1e-12


def _num(x: float) -> str:
    return repr(float(x))


def _vec(v: Any) -> str:
    return " ".join(_num(x) for x in v)


def _quat_rpy(rpy: tuple[float, float, float]) -> np.ndarray:
    """URDF roll-pitch-yaw (R = Rz(y) Ry(p) Rx(r)) as a MuJoCo quaternion (w, x, y, z)."""
    x, y, z, w = Rotation.from_euler("xyz", rpy).as_quat()
    return np.array([w, x, y, z])


@dataclass(frozen=True)
class Inertial:
    """A link's mass [kg], centre of mass [m] and inertia about it [kg m^2] in the link frame."""

    mass: float
    pos: tuple[float, float, float]
    full: tuple[float, float, float, float, float, float]  # ixx iyy izz ixy ixz iyz
    from_urdf: bool


def urdf_inertials(robot: Robot) -> dict[str, Inertial]:
    """The ``<inertial>`` of every URDF link that has one (link frame; the inertia rotated into it).

    Raises:
        ModelError: a malformed inertial (non-numeric, non-positive mass).
    """
    root = ET.parse(robot.urdf_path).getroot()
    out: dict[str, Inertial] = {}
    for link in root.findall("link"):
        el = link.find("inertial")
        if el is None:
            continue
        name = str(link.get("name"))
        try:
            origin = el.find("origin")
            xyz = [float(t) for t in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
            rpy = [float(t) for t in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
            mass_el, inertia_el = el.find("mass"), el.find("inertia")
            mass = float(mass_el.get("value", "nan")) if mass_el is not None else math.nan
            ia = inertia_el.attrib if inertia_el is not None else {}
            I = np.array([[float(ia.get("ixx", 0)), float(ia.get("ixy", 0)), float(ia.get("ixz", 0))],
                          [float(ia.get("ixy", 0)), float(ia.get("iyy", 0)), float(ia.get("iyz", 0))],
                          [float(ia.get("ixz", 0)), float(ia.get("iyz", 0)), float(ia.get("izz", 0))]])
        except ValueError as exc:
            raise ModelError(f"{robot.urdf_path}: link {name!r} <inertial> is not numeric: {exc}") from None
        if not math.isfinite(mass) or mass < 0 or len(xyz) != 3 or len(rpy) != 3:
            raise ModelError(f"{robot.urdf_path}: link {name!r} <inertial> needs a mass >= 0 and 3-vectors")
        if mass == 0:  # a massless (virtual) link
            continue
        R = Rotation.from_euler("xyz", rpy).as_matrix()
        Il = R @ I @ R.T
        out[name] = Inertial(mass, (xyz[0], xyz[1], xyz[2]),
                             (Il[0, 0], Il[1, 1], Il[2, 2], Il[0, 1], Il[0, 2], Il[1, 2]), True)
    return out


def _default_inertial(segment: tuple[float, float, float], mass: float) -> Inertial:
    """``mass`` at the middle of ``segment`` (the link frame's offset to the next joint), a thin rod's
    inertia m L^2 / 12 about the axes across it (at least that of a 5 cm sphere)."""
    s = np.asarray(segment, dtype=float)
    L = float(np.linalg.norm(s))
    floor = 0.4 * mass * 0.05 ** 2
    u = s / L if L > 0 else np.array([0.0, 0.0, 1.0])
    I = mass * L ** 2 / 12 * (np.eye(3) - np.outer(u, u)) + floor * np.eye(3)
    return Inertial(mass, tuple(0.5 * s), (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]), False)


def link_inertials(robot: Robot, settings: PlantSettings) -> list[tuple[str, Inertial]]:
    """The inertial of each chain joint's child link, in chain order: the URDF's where given, else for a
    moving joint's link the default (:func:`_default_inertial`); a fixed joint's link without one is massless."""
    urdf = urdf_inertials(robot)
    chain = robot.chain
    child_of = _child_links(robot)
    out: list[tuple[str, Inertial]] = []
    for i, j in enumerate(chain):
        link = child_of.get(j.name, "")
        if link in urdf:
            out.append((link, urdf[link]))
        elif j.actuated:
            nxt = chain[i + 1].xyz if i + 1 < len(chain) else (0.0, 0.0, 0.0)
            out.append((link or j.name, _default_inertial(nxt, settings.link_mass)))
    return out


def mjcf(robot: Robot, settings: PlantSettings) -> str:
    """The MJCF text of ``robot`` on its platform under ``settings`` (module docstring)."""
    _check_names(robot)
    pl = robot.platform
    r, b, d = pl.wheel_radius, pl.half_axle, pl.offset
    s = settings
    length = s.platform_length if s.platform_length is not None else 2 * (b + abs(d))
    width = s.platform_width if s.platform_width is not None else max(2 * b - 2 * s.wheel_width - 0.02, 0.05)
    caster_x = s.caster_offset if s.caster_offset is not None else length / 2 - s.caster_radius
    solref = f"{_num(s.contact_timeconst)} 1"
    lines = [
        f'<mujoco model={quoteattr(robot.name + "_plant")}>',
        '  <compiler angle="radian" autolimits="true" balanceinertia="true" boundmass="1e-6" boundinertia="1e-9"/>',
        f'  <option timestep="{_num(s.timestep)}" integrator="{s.integrator}" gravity="0 0 -9.81"/>',
        '  <worldbody>',
        f'    <geom name="floor" type="plane" size="0 0 1" friction="{_num(s.wheel_friction)} 0.005 0.0001"'
        f' solref="{solref}"/>',
        '    <body name="chassis" pos="0 0 0">',
        '      <freejoint name="chassis"/>',
        f'      <geom name="chassis" type="box" size="{_vec((length / 2, width / 2, s.platform_height / 2))}"'
        f' pos="{_vec((-d, 0.0, s.platform_clearance + s.platform_height / 2))}" mass="{_num(s.platform_mass)}"'
        ' contype="0" conaffinity="0"/>',
        f'      <site name="axle_mid" pos="{_vec((-d, 0.0, 0.0))}" size="0.01"/>',
    ]
    iyy = s.wheel_mass * r ** 2 / 2  # a solid disc's inertia about its axle [kg m^2]
    ixx = s.wheel_mass * (3 * r ** 2 + s.wheel_width ** 2) / 12
    if s.wheel_contact == "point":
        shape = f'type="sphere" size="{_num(r)}"'
    else:
        shape = (f'type="cylinder" size="{_vec((r, s.wheel_width / 2))}"'
                 f' quat="{_vec((math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0))}"')
    for side, y in (("left", b), ("right", -b)):
        lines += [
            f'      <body name="wheel_{side}" pos="{_vec((-d, y, r))}">',
            f'        <joint name="wheel_{side}" type="hinge" axis="0 1 0" armature="{_num(s.armature)}"/>',
            f'        <inertial pos="0 0 0" mass="{_num(s.wheel_mass)}" diaginertia="{_vec((ixx, iyy, ixx))}"/>',
            f'        <geom name="wheel_{side}" {shape} contype="0" conaffinity="1" condim="3"'
            f' friction="{_num(s.wheel_friction)} 0.005 0.0001" solref="{solref}"/>',
            '      </body>',
        ]
    cdim, cfr = ("1", "0 0 0") if s.caster_friction == 0 else ("3", f"{_num(s.caster_friction)} 0.005 0.0001")
    for name, x in (("front", caster_x), ("back", -caster_x)):
        lines.append(f'      <geom name="caster_{name}" type="sphere" size="{_num(s.caster_radius)}"'
                     f' pos="{_vec((x - d, 0.0, s.caster_radius))}" mass="{_num(s.caster_mass)}"'
                     f' contype="0" conaffinity="1" priority="1" condim="{cdim}" friction="{cfr}" solref="{solref}"/>')
    lines += _arm_bodies(robot, settings)
    lines += ['    </body>', '  </worldbody>', '  <actuator>']
    for side in ("left", "right"):
        lines.append(f'    <velocity name="wheel_{side}" joint="wheel_{side}" kv="{_num(s.wheel_kv)}"/>')
    for j in robot.arm_joints:
        lines.append(f'    <velocity name={quoteattr(j.name)} joint={quoteattr(j.name)} kv="{_num(s.arm_kv)}"/>')
    lines.append('  </actuator>')
    mimics = [j for j in robot.chain if j.actuated and j.frozen is None and j.mimic is not None]
    if mimics:  # follower = multiplier * leader + offset, as an equality constraint
        lines.append('  <equality>')
        for j in mimics:
            leader, mult, off = j.mimic  # type: ignore[misc]
            lines.append(f'    <joint joint1={quoteattr(j.name)} joint2={quoteattr(leader)}'
                         f' polycoef="{_vec((off, mult, 0.0, 0.0, 0.0))}"/>')
        lines.append('  </equality>')
    lines.append('</mujoco>')
    return "\n".join(lines) + "\n"


def _arm_bodies(robot: Robot, s: PlantSettings) -> list[str]:
    """One body per chain joint (its origin as the pose; a frozen joint's value folded into it), a hinge
    for a revolute / continuous joint, a slide for a prismatic one, the link's inertial, the ee site."""
    gc = "1" if s.gravity_compensation else "0"
    inertials = dict(link_inertials(robot, s))
    child_of = _child_links(robot)
    used = {"chassis", "wheel_left", "wheel_right", robot.base_frame}
    lines = [f'      <body name={quoteattr(robot.base_frame)} pos="0 0 0" gravcomp="{gc}">']
    depth = 0
    for j in robot.chain:
        link = child_of.get(j.name, "")
        name = link if link and link not in used else f"{j.name}_frame"
        used.add(name)
        pos, quat = np.asarray(j.xyz, dtype=float), _quat_rpy(j.rpy)
        if j.actuated and j.frozen is not None:  # held at its value: part of the body's pose
            if j.kind == "prismatic":
                pos = pos + Rotation.from_euler("xyz", j.rpy).as_matrix() @ np.asarray(j.axis) * j.frozen
            else:
                w_, x_, y_, z_ = quat
                r_ = Rotation.from_quat([x_, y_, z_, w_]) * Rotation.from_rotvec(np.asarray(j.axis) * j.frozen)
                x_, y_, z_, w_ = r_.as_quat()
                quat = np.array([w_, x_, y_, z_])
        ind = "  " * (depth + 4)
        lines.append(f'{ind}<body name={quoteattr(name)} pos="{_vec(pos)}" quat="{_vec(quat)}" gravcomp="{gc}">')
        if j.actuated and j.frozen is None:
            kind = "slide" if j.kind == "prismatic" else "hinge"
            lines.append(f'{ind}  <joint name={quoteattr(j.name)} type="{kind}" axis="{_vec(j.axis)}"'
                         f' armature="{_num(s.armature)}"/>')
        ine = inertials.get(link) if link else inertials.get(j.name)
        if ine is not None:
            lines.append(f'{ind}  <inertial pos="{_vec(ine.pos)}" mass="{_num(ine.mass)}"'
                         f' fullinertia="{_vec(ine.full)}"/>')
        depth += 1
    lines.append(f'{"  " * (depth + 4)}<site name="ee" pos="0 0 0" size="0.01"/>')
    for k in range(depth, -1, -1):
        lines.append(f'{"  " * (k + 3)}</body>')
    return lines


def mimic_joints(robot: Robot) -> list[tuple[str, str, float, float]]:
    """(follower, leader, multiplier, offset) of every mimic joint of the chain."""
    return [(j.name, j.mimic[0], j.mimic[1], j.mimic[2]) for j in robot.chain
            if j.actuated and j.frozen is None and j.mimic is not None]


def arm_joint_names(robot: Robot) -> list[str]:
    """The model's arm hinge names, in the order of theta."""
    return [j.name for j in robot.arm_joints]


def _check_names(robot: Robot) -> None:
    """Refuse URDF joint or link names that the plant model uses for its own parts."""
    reserved = {"chassis", "wheel_left", "wheel_right", "floor", "axle_mid", "ee", "caster_front", "caster_back"}
    names = {j.name for j in robot.chain} | {robot.base_frame} | set(_child_links(robot).values())
    clash = sorted(names & reserved)
    if clash:
        raise ModelError(f"robot {robot.name!r}: URDF names {clash} clash with the plant model's own names")


def _child_links(robot: Robot) -> dict[str, str]:
    """URDF joint name -> its child link's name."""
    root = ET.parse(robot.urdf_path).getroot()
    out: dict[str, str] = {}
    for j in root.findall("joint"):
        child = j.find("child")
        if child is not None and child.get("link"):
            out[str(j.get("name"))] = str(child.get("link"))
    return out


__all__ = ["EE_CHECK_TOLERANCE", "Inertial", "arm_joint_names", "link_inertials", "mjcf", "urdf_inertials"]
