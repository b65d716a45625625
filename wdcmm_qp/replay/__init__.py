"""Replays of a run people can look at: an interactive 3-D page, a GIF or an MP4.

* :mod:`.source`: the run, its robot and the output file, checked before anything is written;
* :mod:`.scene`: what is drawn at each shown instant (platform, wheels, heading, arm links) and the paths;
* :mod:`.html`: the self-contained page (plotly, plotly.js embedded: it opens offline);
* :mod:`.video`: the GIF (pillow) or MP4 (ffmpeg) through matplotlib;
* :mod:`.writer`: :func:`write_replay` and :func:`animate` (``wdcmm-qp animate``), by the output's suffix.

Imports the library core (result, robot, kinematics, errors) and :mod:`wdcmm_qp.infra`; plotly and
matplotlib only when a replay is drawn. No application is imported.
"""

from __future__ import annotations

from .scene import Scene, build_scene
from .source import FORMATS, load_run, robot_of_run
from .writer import DEFAULT_FRAMES, animate, write_replay

__all__ = ["DEFAULT_FRAMES", "FORMATS", "Scene", "animate", "build_scene", "load_run", "robot_of_run",
           "write_replay"]
