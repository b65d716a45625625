"""Write the replay of a run: the page (``.html``) or a moving picture (``.gif``, ``.mp4``), by the file's suffix."""

from __future__ import annotations

from pathlib import Path

from ..errors import ConfigError
from ..kinematics import Kinematics
from ..result import SimulationResult
from ..robot import Robot
from .scene import build_scene, run_label
from .source import check_output, load_run, robot_of_run

#: Shown instants by default: the page (its size grows by about 1.6 kB per instant), a GIF or MP4.
DEFAULT_FRAMES = {"html": 200, "gif": 100, "mp4": 200}


def check_frames(max_frames: int | None, kind: str) -> int:
    """The number of shown instants for a replay of ``kind`` (``max_frames``, or the kind's default).

    Raises:
        ConfigError: ``max_frames`` is not an integer >= 2.
    """
    frames = DEFAULT_FRAMES[kind] if max_frames is None else max_frames
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 2:
        raise ConfigError(f"--frames must be an integer >= 2, got {frames!r}", name="--frames", value=frames)
    return frames


def write_replay(result: SimulationResult, out: str | Path, *, kinematics: Kinematics | None = None,
                 robot: Robot | None = None, max_frames: int | None = None, name: str = "") -> Path:
    """Write the replay of ``result`` to ``out`` (``.html``, ``.gif`` or ``.mp4``).

    Args:
        result: the run.
        out: the output file; its suffix picks the kind. Replaced only if wdcmm-qp wrote it.
        kinematics: the robot's kinematics (default: built for ``robot``).
        robot: the robot (default: the one the run's parameters name, :func:`robot_of_run`).
        max_frames: at most this many shown instants (default :data:`DEFAULT_FRAMES` of the kind).
        name: the run's name, for the title.

    Raises:
        ConfigError: a bad suffix or ``max_frames``. ModelError: the run's robot cannot be rebuilt.
        OutputError: ``out`` cannot be written (checked before anything is written), or no ffmpeg for an MP4.
    """
    path, kind = check_output(out)
    frames = check_frames(max_frames, kind)
    kin = kinematics or Kinematics(robot or robot_of_run(result))
    scene = build_scene(result, kin, max_frames=frames, label=run_label(result, name))
    if kind == "html":
        from .html import write_html

        return write_html(scene, path)
    from .video import write_video

    return write_video(scene, path)


def animate(run: str | Path, out: str | Path | None = None, *, robot: str | Path = "wmsdm",
            max_frames: int | None = None) -> Path:
    """Write the replay of the run saved at ``run`` (``<run>.npz``); default ``out``: ``<run>.html`` beside it.

    Args:
        robot: the robot of a run whose ``.json`` names none (shipped name or robot TOML path).

    Raises:
        ConfigError: the run file is missing or is not a run, or a bad suffix or ``max_frames``.
        ModelError: the robot cannot be rebuilt. OutputError: ``out`` cannot be written.
    """
    target = Path(out) if out is not None else Path(run).with_suffix(".html")
    check_output(target)
    res = load_run(run)
    rob = robot_of_run(res, robot)
    return write_replay(res, target, robot=rob, max_frames=max_frames, name=Path(run).stem)
