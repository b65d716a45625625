"""Desired end-effector trajectories: the paper's paths, waypoints, samples, callables.

A :class:`Trajectory` is the desired end-effector motion of a run together with the robot's
initial state (``theta0``, ``phi0``, ``xy0``). Kinds:

* :class:`CircleTrajectory`, :class:`VTrajectory`: the paper's section-IV paths, relative to the
  initial end-effector position (:mod:`.paper`);
* :class:`HelixTrajectory`, :class:`LissajousTrajectory`: a helix and a Lissajous figure in a
  tilted plane, relative to r0 (:mod:`.curves`);
* :func:`from_waypoints` (:class:`WaypointTrajectory`): smooth through world points, stopping at
  each, or turning at speed (:mod:`.waypoints`);
* :func:`from_csv`, :func:`from_samples` (:class:`SampledTrajectory`): samples (t, x, y, z)
  through a cubic spline (:mod:`.samples`);
* :func:`from_callable` (:class:`CallableTrajectory`): ``f(t)`` (:mod:`.function`);
* :func:`make_trajectory`: any of them from a specification string, as the CLI's ``--task``.

``traj.reference(r0)`` anchors a trajectory at the initial end-effector position and returns a
:class:`Reference`: ``ref(t, side=1) -> (r_d, v_d)``, ``ref.path(tau)`` (the geometric path at
nominal time tau), ``ref.breakpoints`` (the times where the desired velocity jumps) and
``ref.has_path``. See docs/trajectories.md.

Part of the library core: imports :mod:`wdcmm_qp.errors` and numpy/scipy, never the applications.
"""

from __future__ import annotations

from .base import AbsoluteTrajectory, Reference, Trajectory
from .curves import HelixTrajectory, LissajousTrajectory
from .function import CallableTrajectory
from .paper import CircleTrajectory, VTrajectory
from .registry import (
    NAMED,
    from_callable,
    from_csv,
    from_samples,
    from_waypoints,
    imports_code,
    load_object,
    make_trajectory,
)
from .samples import SampledTrajectory, read_csv, write_csv
from .timing import TIME_SCALINGS, inverse_time_scaling, time_scaling
from .waypoints import WaypointTrajectory

__all__ = [
    "Trajectory", "AbsoluteTrajectory", "Reference", "CircleTrajectory", "VTrajectory", "WaypointTrajectory",
    "HelixTrajectory", "LissajousTrajectory",
    "SampledTrajectory", "CallableTrajectory", "make_trajectory", "from_callable", "from_waypoints",
    "from_samples", "from_csv", "read_csv", "write_csv", "load_object", "imports_code", "NAMED", "TIME_SCALINGS",
    "time_scaling", "inverse_time_scaling",
]
