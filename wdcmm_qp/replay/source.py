"""What a replay is made from, checked before anything is written: the run, its robot, the output file."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, ModelError, OutputError
from ..infra.files import check_out_dir
from ..infra.manifest import check_target
from ..result import SimulationResult
from ..robot import ROBOTS_DIR, Platform, Robot, load_robot
from ..robot_record import robot_from_record

#: The output kinds, by file suffix.
FORMATS = {".html": "html", ".gif": "gif", ".mp4": "mp4"}

_BASE = ("t", "q", "pose", "r", "r_d", "w_arm")


def load_run(path: str | Path) -> SimulationResult:
    """The run saved at ``path`` (``<run>.npz``, with ``<run>.json`` beside it if present), checked.

    Raises:
        ConfigError: the file is missing, is not a ``.npz`` written by :meth:`SimulationResult.save`
            (a ``.npy`` renamed, a JSON beside it that is no object), its arrays disagree in length or
            shape, hold no real finite numbers, its time does not increase, or it has no recorded step.
    """
    p = Path(path)
    if p.suffix != ".npz":
        raise ConfigError(f"run {str(p)!r} is not a .npz file (give the <run>.npz a simulation wrote)",
                          name="RUN", value=str(p))
    if not p.is_file():
        raise ConfigError(f"run {str(p)!r} does not exist", name="RUN", value=str(p))
    try:
        z = np.load(p, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ConfigError(f"run {str(p)!r} is not a readable .npz archive: {type(exc).__name__}: {exc}",
                          name="RUN", value=str(p)) from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise ConfigError(f"run {str(p)!r} is a single .npy array, not the .npz archive of a run", name="RUN",
                          value=str(p))
    with z:
        missing = [k for k in _BASE if k not in z.files]
    if missing:
        raise ConfigError(f"run {str(p)!r} is not a wdcmm-qp run: arrays {missing} are missing",
                          name="RUN", value=str(p))
    try:
        res = SimulationResult.load(p)
    except (OSError, ValueError, KeyError, RecursionError, zipfile.BadZipFile) as exc:
        raise ConfigError(f"run {str(p)!r} cannot be read as a wdcmm-qp run: {type(exc).__name__}: {exc}",
                          name="RUN", value=str(p)) from None
    _check_shapes(res, str(p))
    return res


def _check_shapes(res: SimulationResult, label: str) -> None:
    n = len(res.t)
    if n == 0:
        raise ConfigError(f"run {label!r} has no recorded step", name="RUN", value=label)
    want = {"t": (n,), "pose": (n, 3), "r": (n, 3), "r_d": (n, 3), "w_arm": (n,)}
    for key, shape in want.items():
        got = np.shape(getattr(res, key))
        if got != shape:
            raise ConfigError(f"run {label!r}: array {key} has shape {got}, expected {shape}", name="RUN",
                              value=label)
    if res.q.ndim != 2 or res.q.shape[0] != n or res.q.shape[1] < 3:
        raise ConfigError(f"run {label!r}: array q has shape {res.q.shape}, expected ({n}, 2 + n_arm)",
                          name="RUN", value=label)
    for key in ("t", "q", "pose", "r", "r_d", "w_arm"):
        a = getattr(res, key)
        if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
            raise ConfigError(f"run {label!r}: array {key} holds {a.dtype} values, not real numbers", name="RUN",
                              value=label)
        if not np.isfinite(a).all():
            raise ConfigError(f"run {label!r}: array {key} is not finite", name="RUN", value=label)
    if n > 1 and not np.all(np.diff(res.t) > 0):
        k = int(np.flatnonzero(np.diff(res.t) <= 0)[0])
        raise ConfigError(f"run {label!r}: time does not increase at sample {k + 1} (t = {res.t[k]:g} s, then "
                          f"{res.t[k + 1]:g} s)", name="RUN", value=label)


def robot_of_run(res: SimulationResult, default: str | Path = "wmsdm", *, override: bool = False) -> Robot:
    """The robot a run was made with, rebuilt from its parameters (``params["robot"]``).

    A run whose record carries its robot's ``source`` is rebuilt from it, from any directory
    (:func:`~wdcmm_qp.robot_record.robot_from_record`). A run without robot parameters (no
    ``.json`` beside it) uses ``default``. An older record's URDF that is no longer where the run
    says is taken from the shipped robot of the same name. With ``override``, ``default`` is used
    whatever the run's record says.

    Raises:
        ModelError: the robot cannot be rebuilt, or its number of arm joints differs from the run's.
        ConfigError: ``default`` is not a known robot.
    """
    spec: Any = res.params.get("robot") if isinstance(res.params, dict) else None
    if override:
        robot = load_robot(default)
    elif isinstance(spec, dict) and isinstance(spec.get("source"), dict):
        robot = robot_from_record(spec)
    elif isinstance(spec, dict) and spec.get("urdf") and spec.get("base_frame") and spec.get("ee_frame"):
        urdf = Path(str(spec["urdf"]))
        shipped = ROBOTS_DIR / f"{spec.get('name')}.toml"
        pl = spec.get("platform") or {}
        try:
            platform = Platform(pl["wheel_radius_m"], pl["half_axle_m"], pl["offset_m"]) if pl else None
        except (KeyError, TypeError, ConfigError) as exc:
            raise ModelError(f"the run's platform {pl!r} cannot be used: {exc}") from None
        if urdf.is_file():
            robot = load_robot(urdf, base_frame=str(spec["base_frame"]), ee_frame=str(spec["ee_frame"]),
                               platform=platform)
        elif shipped.is_file():
            robot = load_robot(shipped, platform=platform)
        else:
            raise ModelError(f"the run's URDF {str(urdf)!r} does not exist, and {spec.get('name')!r} is no "
                             "shipped robot")
    else:
        robot = load_robot(default)
    n = res.q.shape[1] - 2
    if robot.n_arm != n:
        raise ModelError(f"robot {robot.name!r} has {robot.n_arm} arm joints, the run has {n}")
    return robot


def check_output(path: str | Path) -> tuple[Path, str]:
    """The output file and its kind (``html``, ``gif`` or ``mp4``), checked writable; creates nothing.

    Raises:
        ConfigError: the suffix is none of :data:`FORMATS`.
        OutputError: the directory cannot be written, the target is refused
            (:func:`wdcmm_qp.infra.manifest.check_target`), or an MP4 is asked and no ffmpeg is found.
    """
    p = Path(path)
    kind = FORMATS.get(p.suffix.lower())
    if kind is None:
        raise ConfigError(f"--out {str(p)!r} must end with one of {sorted(FORMATS)}", name="--out", value=str(p))
    check_out_dir(p.parent.resolve() if p.parent.is_symlink() else p.parent)  # the file's folder may be a link
    check_target(p)
    if kind == "mp4":
        ffmpeg_exe()
    return p, kind


def ffmpeg_exe() -> str:
    """The ffmpeg program: ``ffmpeg`` on the PATH, else the one the ``imageio-ffmpeg`` package ships.

    Raises:
        OutputError: neither is there (the message says how to get one).
    """
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg

        return str(imageio_ffmpeg.get_ffmpeg_exe())
    except (ImportError, RuntimeError):
        raise OutputError("an MP4 replay needs ffmpeg: neither 'ffmpeg' on the PATH nor the imageio-ffmpeg "
                          "package was found (pip install 'wdcmm-qp[video]', or write a .gif/.html)") from None
