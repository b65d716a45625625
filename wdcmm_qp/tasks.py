"""Deprecated names of the trajectory API (:mod:`wdcmm_qp.trajectories`), kept for one release.

``Task`` is :class:`~wdcmm_qp.trajectories.Trajectory`, ``CircleTask`` is
:class:`~wdcmm_qp.trajectories.CircleTrajectory`, ``VTask`` is
:class:`~wdcmm_qp.trajectories.VTrajectory` and ``make_task`` is
:func:`~wdcmm_qp.trajectories.make_trajectory`; they are plain aliases (no warning).
"""

from __future__ import annotations

from .trajectories import CircleTrajectory, Reference, Trajectory, VTrajectory, make_trajectory
from .trajectories.timing import TIME_SCALINGS, time_scaling

Task = Trajectory
CircleTask = CircleTrajectory
VTask = VTrajectory
make_task = make_trajectory
TASKS = {"circle": CircleTrajectory, "v": VTrajectory}

__all__ = ["Task", "CircleTask", "VTask", "make_task", "TASKS", "Reference", "TIME_SCALINGS", "time_scaling"]
