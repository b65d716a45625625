"""Robot description: a serial arm (URDF) on a differential-drive platform.

The arm is read from a URDF: the chain of joints from ``base_frame`` to ``ee_frame``. The chain
starts at the platform point C (on the ground plane); a robot file's ``mount`` (xyz [m], rpy
[rad]) places the arm's base frame on the platform at C. Revolute, continuous and prismatic
joints are coordinates ([rad], [m]) unless frozen (``freeze = {joint = value}``) or mimicking a
leader; fixed joints are constant. The platform is three numbers (r, b, d) of docs/model.md,
given in the robot file or read from the URDF's wheel joints (``[platform] wheels``).

A robot is described by a small TOML file (see ``wdcmm_qp/robots/wmsdm.toml``, docs/robots.md)
or built directly with :func:`load_robot` from a URDF path. The model classes :class:`Robot` and
:class:`Platform` live in :mod:`wdcmm_qp.robot_model` and are importable from here.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError, ModelError
from .infra.suggest import did_you_mean, unknown_name
from .robot_model import Platform, Robot  # the model classes, importable from here too
from .urdf_model import JointSpec, UrdfTree, compose, rpy_matrix

ROBOTS_DIR = Path(str(resources.files("wdcmm_qp") / "robots"))


def parse_chain(urdf_path: Path, base_frame: str, ee_frame: str, *, freeze: dict[str, float] | None = None,
                text: str | None = None) -> tuple[JointSpec, ...]:
    """Read the joint chain from ``base_frame`` to ``ee_frame`` out of a URDF file (or its ``text``).

    The path may climb from ``base_frame`` through fixed joints (inverted) before it descends.
    ``freeze`` holds joints of the chain at a value [rad] or [m] (within their limits); a mimic
    joint follows its leader, which must be a coordinate or a frozen joint of the chain.

    Raises:
        ModelError: the file cannot be parsed, a frame is missing, the frames are not connected,
            the path climbs through a moving joint, a joint type other than revolute / continuous /
            prismatic / fixed lies on the chain, a bad freeze or mimic, or no coordinate is left.
    """
    tree = UrdfTree(urdf_path, text)
    chain = tree.path_between(base_frame, ee_frame)
    by_name = {j.name: j for j in chain}
    for name, value in (freeze or {}).items():
        j = by_name.get(name)
        if j is None or not j.actuated:
            raise ModelError(f"{urdf_path}: freeze names {name!r}, which is no moving joint of the chain "
                             f"{base_frame!r} -> {ee_frame!r} (moving: {[k.name for k in chain if k.actuated]})")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or not j.lower <= value <= j.upper:
            raise ModelError(f"{urdf_path}: freeze {name} = {value!r} must be a finite number within the "
                             f"joint's limits [{j.lower}, {j.upper}]")
        by_name[name] = replace(j, frozen=float(value), mimic=None)
    for name, j in list(by_name.items()):
        if j.mimic is None or j.frozen is not None:
            continue
        leader = by_name.get(j.mimic[0])
        if leader is None or not leader.actuated or leader.mimic is not None and leader.frozen is None:
            raise ModelError(f"{urdf_path}: joint {name!r} mimics {j.mimic[0]!r}, which is not a coordinate "
                             "or frozen joint of the chain; freeze it (freeze = {" + name + " = value})")
        if leader.frozen is not None:
            by_name[name] = replace(j, frozen=j.mimic[1] * leader.frozen + j.mimic[2], mimic=None)
    out = tuple(by_name[j.name] for j in chain)
    if not any(j.coordinate for j in out):
        raise ModelError(f"{urdf_path}: no moving, unfrozen joint between {base_frame!r} and {ee_frame!r}")
    return out


def _vec3(value: Any, what: str, path: Path) -> tuple[float, float, float]:
    if isinstance(value, bool) or not isinstance(value, list) or len(value) != 3 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
        raise ModelError(f"robot file {str(path)!r}: {what} must be 3 finite numbers, got {value!r}")
    return (float(value[0]), float(value[1]), float(value[2]))


#: The largest offset of a ``mount`` from C [m]: far beyond it the kinematics lose the arm's
#: digits, and then overflow (NaN at the first step).
MOUNT_MAX_M = 1e3


def _mount(spec: Any, path: Path) -> JointSpec:
    """The ``mount`` table {xyz [m], rpy [rad]} as the chain's first, fixed, joint."""
    if not isinstance(spec, dict) or set(spec) - {"xyz", "rpy"}:
        raise ModelError(f"robot file {str(path)!r}: mount must be a table {{xyz = [x, y, z], rpy = [r, p, y]}}, "
                         f"got {spec!r}")
    xyz = _vec3(spec.get("xyz", [0, 0, 0]), "mount.xyz", path)
    rpy = _vec3(spec.get("rpy", [0, 0, 0]), "mount.rpy", path)
    if max(abs(v) for v in xyz) > MOUNT_MAX_M:
        raise ModelError(f"robot file {str(path)!r}: mount.xyz = {list(xyz)!r} is more than {MOUNT_MAX_M:g} m from C")
    return JointSpec("mount", "fixed", xyz, rpy, (1.0, 0.0, 0.0))


#: How far a wheel axle may be from height r above C, or off C's y axis [m] / [-].
GROUND_TOL = 1e-9


def wheel_platform(tree: UrdfTree, base_frame: str, wheels: Any, *, radius: float | None = None,
                   mount: JointSpec | None = None) -> tuple[Platform, tuple[float, float]]:
    """The platform (r, b, d) and wheel velocity limits read from the URDF's wheel joints.

    The wheels' joint frames are placed relative to C = ``base_frame`` (after ``mount``, if
    any, is undone); r is the wheel link's cylinder radius unless ``radius`` is given.

    Raises:
        ModelError: not two continuous/revolute wheel joints, the path to a wheel moves, the axles
            are not along C's y axis, or C is not on the ground plane (with what to set).
    """
    path = tree.path
    if not (isinstance(wheels, list) and len(wheels) == 2 and all(isinstance(w, str) for w in wheels)):
        raise ModelError(f"{path}: [platform] wheels must be [left_joint, right_joint], got {wheels!r}")
    found: list[tuple[np.ndarray, np.ndarray, float, float | None]] = []
    for wname in wheels:
        jel = tree.joints.get(wname)
        if jel is None or jel.get("type") not in ("continuous", "revolute"):
            raise ModelError(f"{path}: wheel joint {wname!r} is no continuous or revolute joint of the URDF")
        child = str(jel.find("child").get("link"))  # type: ignore[union-attr]
        chain = tree.path_between(base_frame, child)
        if any(j.actuated for j in chain[:-1]):
            raise ModelError(f"{path}: the path from {base_frame!r} to wheel {wname!r} moves")
        if mount is not None:
            R0, t0 = rpy_matrix(mount.rpy), np.array(mount.xyz)
        else:
            R0, t0 = np.eye(3), np.zeros(3)
        R, t = compose(chain)
        found.append((t0 + R0 @ t, R0 @ R @ np.array(chain[-1].axis), chain[-1].velocity,
                      tree.cylinder_radius(child)))
    (pl, al, vl, rl), (pr, ar, vr, rr) = found
    r = radius if radius is not None else rl
    if r is None:
        raise ModelError(f"{path}: wheel {wheels[0]!r} has no cylinder radius; set [platform] wheel_radius")
    for wname, pos, ax in ((wheels[0], pl, al), (wheels[1], pr, ar)):
        if np.abs(ax - [0.0, 1.0, 0.0]).max() > GROUND_TOL:
            raise ModelError(f"{path}: wheel joint {wname!r} turns about {np.round(ax, 6).tolist()} in "
                             f"{base_frame!r}; a driving wheel must turn about +y of C (forward = positive)")
        if abs(pos[2] - r) > GROUND_TOL:
            raise ModelError(f"{path}: the platform point C (base_frame {base_frame!r}) is not on the ground "
                             f"plane: wheel {wname!r}'s axle is {pos[2]:.6g} m above it, the wheel radius is "
                             f"{r:.6g} m; set base_frame to a link on the ground under the axle, or put the "
                             "arm's base above C with mount = {xyz = [...], rpy = [...]}")
    if abs(pl[0] - pr[0]) > GROUND_TOL or pl[1] <= pr[1]:
        raise ModelError(f"{path}: wheels {wheels} are not left (+y) and right (-y) on one axle in "
                         f"{base_frame!r}: {pl.round(6).tolist()}, {pr.round(6).tolist()}")
    mid_y = (pl[1] + pr[1]) / 2
    if abs(mid_y) > GROUND_TOL:
        raise ModelError(f"{path}: C (base_frame {base_frame!r}) is {mid_y:.6g} m off the wheels' midline")
    platform = Platform(wheel_radius=float(r), half_axle=float((pl[1] - pr[1]) / 2), offset=float(-pl[0]) + 0.0)
    return platform, (float(vl), float(vr))


#: The keys of a robot TOML file, and of its ``[platform]`` table.
ROBOT_KEYS = ("name", "description", "urdf", "base_frame", "ee_frame", "platform", "mount", "freeze", "home",
              "limits")
PLATFORM_KEYS = ("wheel_radius", "half_axle", "offset", "wheels")

#: What to install for a robot whose URDF comes from a package.
EXTRA_HINT = "pip install 'wdcmm-qp[robots]'"


def _check_spec(spec: dict[str, Any], path: Path) -> None:
    """Every key known (the closest one suggested), strings where strings belong, ``[platform]`` a table.

    Raises:
        ModelError: naming the file and the bad key or value.
    """
    for keys, table, where in ((ROBOT_KEYS, spec, ""), (PLATFORM_KEYS, spec.get("platform"), "[platform] ")):
        if not isinstance(table, dict):
            if table is not None:
                raise ModelError(f"robot file {str(path)!r}: [platform] must be a table, got {table!r}")
            continue
        for key in table:
            if key not in keys:
                raise ModelError(f"robot file {str(path)!r}: unknown {where}key {key!r}{did_you_mean(key, keys)}; "
                                 f"known: {list(keys)}")
    for key in ("name", "description", "base_frame", "ee_frame"):
        if key in spec and not isinstance(spec[key], str):
            raise ModelError(f"robot file {str(path)!r}: {key} must be a string, got {spec[key]!r}")
    u = spec.get("urdf")
    if u is not None and not isinstance(u, str) and not (
            isinstance(u, dict) and set(u) == {"package", "path"} and all(isinstance(v, str) for v in u.values())):
        raise ModelError(f"robot file {str(path)!r}: urdf must be a path (a string) or a table "
                         f"{{package = \"...\", path = \"...\"}}, got {u!r}")
    if "limits" in spec and spec["limits"] != "urdf":
        raise ModelError(f"robot file {str(path)!r}: limits must be \"urdf\" (the URDF's velocity limits are the "
                         f"robot's own), got {spec['limits']!r}")
    for key in ("freeze", "home"):
        if key in spec and not isinstance(spec[key], dict):
            raise ModelError(f"robot file {str(path)!r}: {key} must be a table {{joint = value}}, got {spec[key]!r}")


_PACKAGE_FILES: dict[tuple[str, str], tuple[Path, str]] = {}


def package_urdf(package: str, rel: str) -> tuple[Path, str]:
    """The installed file ``rel`` of the distribution ``package`` (read from its file list, never
    imported), and the distribution's version.

    Raises:
        ModelError: the package is not installed (what to install), or holds no such file.
    """
    from importlib import metadata

    if (package, rel) in _PACKAGE_FILES:
        return _PACKAGE_FILES[package, rel]
    try:
        dist = metadata.distribution(package)
    except metadata.PackageNotFoundError:
        raise ModelError(f"this robot's URDF comes from the package {package!r}, which is not installed: "
                         f"{EXTRA_HINT}") from None
    for f in dist.files or ():
        if str(f).replace("\\", "/").endswith("/" + rel.lstrip("/")):
            found = Path(str(dist.locate_file(f))), str(dist.version)
            if found[0].is_file():
                _PACKAGE_FILES[package, rel] = found
            return found
    raise ModelError(f"the package {package!r} {dist.version} has no file {rel!r}")


def _digest(*texts: str) -> str:
    import hashlib

    h = hashlib.sha256()
    for t in texts:
        h.update(hashlib.sha256(t.encode()).digest())
    return h.hexdigest()


def _home(spec: Any, chain: tuple[JointSpec, ...], path: Path) -> tuple[float, ...]:
    names = [j.name for j in chain if j.coordinate]
    if not isinstance(spec, dict) or set(spec) != set(names) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in spec.values()):
        raise ModelError(f"robot file {str(path)!r}: home must give every coordinate {names} a finite value, "
                         f"got {spec!r}")
    return tuple(float(spec[n]) for n in names)


def build_robot(spec: dict[str, Any], *, label: str, spec_path: Path, urdf_path: Path, urdf_text: str | None = None,
                base_frame: str | None = None, ee_frame: str | None = None, platform: Platform | None = None,
                source: dict[str, Any] | None = None) -> Robot:
    """A :class:`Robot` from a checked robot-file table and its URDF (a file, or its ``urdf_text``).

    Raises:
        ConfigError: no frames. ModelError: anything in the description that cannot be used.
    """
    base = base_frame or spec.get("base_frame")
    ee = ee_frame or spec.get("ee_frame")
    if not base or not ee:
        raise ConfigError("base_frame and ee_frame are required with a bare URDF (from the command line: a robot "
                          "file naming the URDF and both frames, docs/robots.md)", name="ee_frame", value=ee)
    if urdf_text is None:
        if not Path(urdf_path).is_file():
            raise ModelError(f"URDF file {str(urdf_path)!r} does not exist")
        try:
            urdf_text = Path(urdf_path).read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise ModelError(f"cannot parse URDF {str(urdf_path)!r}: {exc}") from None
    pl = spec.get("platform") or {}
    freeze = spec.get("freeze")
    chain = parse_chain(Path(urdf_path), str(base), str(ee), freeze=freeze, text=urdf_text)
    mount = _mount(spec["mount"], spec_path) if "mount" in spec else None
    if mount is not None:
        chain = (mount, *chain)
    wheels: tuple[str, str] | None = None
    wheel_vel = (math.inf, math.inf)
    if platform is None:
        if "wheels" in pl:
            extra = sorted(set(pl) - {"wheels", "wheel_radius"})
            if extra:
                raise ModelError(f"robot file {str(spec_path)!r}: [platform] {extra} are read from the URDF's "
                                 "wheels; give only wheels (and wheel_radius if the URDF has none)")
            r = pl.get("wheel_radius")
            if r is not None and (isinstance(r, bool) or not isinstance(r, (int, float))):
                raise ModelError(f"robot file {str(spec_path)!r}: [platform] wheel_radius must be a number, got {r!r}")
            platform, wheel_vel = wheel_platform(UrdfTree(Path(urdf_path), urdf_text), str(base), pl["wheels"],
                                                 radius=r, mount=mount)
            wheels = (str(pl["wheels"][0]), str(pl["wheels"][1]))
        else:
            try:
                platform = Platform(**pl) if pl else Platform()
            except TypeError as exc:
                raise ModelError(f"bad [platform] table {pl!r}: {exc}") from exc
    home = _home(spec["home"], chain, spec_path) if "home" in spec else None
    rob = Robot(label, Path(urdf_path), str(base), str(ee), chain, platform, wheels, wheel_vel, home,
                spec.get("limits") == "urdf", source)
    if home is not None:
        try:
            rob.check_state(home)
        except ConfigError as exc:
            raise ModelError(f"robot file {str(spec_path)!r}: home: {exc}") from None
    if source is None:
        given = {k: v for k, v in spec.items() if k != "urdf"}
        given.update(base_frame=str(base), ee_frame=str(ee), name=label)
        if platform is not None and "wheels" not in pl:
            given["platform"] = {"wheel_radius": platform.wheel_radius, "half_axle": platform.half_axle,
                                 "offset": platform.offset}
        rob = replace(rob, source={"spec": given, "urdf_text": urdf_text})
    return rob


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
        name_or_path: a shipped robot name (``"wmsdm"``, ``"iiwa7_like"``; with the ``robots``
            extra ``"tiago"``, ``"ur5_on_base"``, ``"panda_on_base"``), a robot TOML path, or a
            URDF path (then ``base_frame`` and ``ee_frame`` are required).
        urdf: override the URDF file named in the TOML.
        base_frame: URDF link at the start of the chain.
        ee_frame: URDF link of the end-effector.
        platform: platform geometry (r, b, d) [m]; default: the TOML's (or its URDF wheels'), else
            the WMSDM's (docs/model.md).

    Raises:
        ConfigError: unknown name. ModelError: unreadable or unsuitable description, or a robot
            whose URDF package is not installed (the message says what to install).
    """
    p = Path(name_or_path)
    spec: dict = {}
    spec_path = p
    source: dict[str, Any] | None = None
    if p.suffix == ".urdf":
        urdf_path = p
        label = p.stem
    else:
        toml_path = p if p.suffix == ".toml" else ROBOTS_DIR / f"{name_or_path}.toml"
        if not toml_path.is_file():
            known = sorted(f.stem for f in ROBOTS_DIR.glob("*.toml"))
            raise unknown_name("robot", name_or_path, known, listed="shipped robots",
                               tail=", or give a .toml / .urdf path")
        from .infra.inputs import read_input_text

        try:
            toml_text = read_input_text(toml_path, what="robot file")
        except ConfigError as exc:
            raise ModelError(f"cannot parse robot file: {exc}") from None
        try:
            spec = tomllib.loads(toml_text)
        except (tomllib.TOMLDecodeError, RecursionError) as exc:
            raise ModelError(f"cannot parse robot file {str(toml_path)!r}: {type(exc).__name__}: {exc}") from None
        spec_path = toml_path
        _check_spec(spec, toml_path)
        label = str(spec.get("name", toml_path.stem))
        if "urdf" not in spec:
            raise ModelError(f"robot file {str(toml_path)!r} names no urdf")
        u = spec["urdf"]
        if isinstance(u, dict):
            urdf_path, version = package_urdf(u["package"], u["path"])
            if urdf is None and toml_path.parent == ROBOTS_DIR and platform is None:
                try:
                    text = urdf_path.read_text()
                except (OSError, UnicodeDecodeError) as exc:
                    raise ModelError(f"cannot read URDF {str(urdf_path)!r}: {exc}") from None
                source = {"shipped": toml_path.stem, "package": u["package"], "version": version,
                          "sha256": _digest(toml_text, text)}
        else:
            urdf_path = (toml_path.parent / u).resolve()
    if urdf is not None:
        urdf_path = Path(urdf)
        source = None
    return build_robot(spec, label=label, spec_path=spec_path, urdf_path=Path(urdf_path).resolve(),
                       base_frame=base_frame, ee_frame=ee_frame, platform=platform, source=source)
