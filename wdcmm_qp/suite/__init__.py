"""A standard trajectory suite for wheeled mobile manipulators, run against any formulations and robots.

The suite definition (:mod:`.definition`; shipped: ``standard_v1.toml``, versioned) lists
end-effector trajectories chosen to stress redundancy resolution, each with its initial state and
duration, and the success criterion. :func:`run_suite` runs every trajectory x formulation x robot
(:mod:`.spec`; one cell each, :mod:`.worker`) on the sweep's executors
(:func:`wdcmm_qp.sweep.executors.run_jobs`: this process, a local pool, or dask), stores each
finished cell at once in the sweep's resumable cell store (:mod:`.store`), and writes a
leaderboard, ``results.json``, ``report.md`` (:mod:`.report`) and figure grids (:mod:`.figures`).
A user's formulation or trajectory file (:func:`.definition.load_trajectory_file`) joins with one
option. See docs/suite.md.

May import the library core, :mod:`wdcmm_qp.infra` and :mod:`wdcmm_qp.sweep`; nothing in the core
imports this package.
"""

from __future__ import annotations

from .definition import STANDARD, Success, SuiteFile, TrajectoryEntry, load_suite, load_trajectory_file
from .reaching import build_trajectory, reach_points
from .run import SuiteResult, run_suite
from .spec import DEFAULT_FORMULATIONS, DEFAULT_ROBOTS, SuiteCell, SuiteSpec, make_suite_spec
from .worker import bound_violation, judge

__all__ = [
    "DEFAULT_FORMULATIONS", "DEFAULT_ROBOTS", "STANDARD", "Success", "SuiteCell", "SuiteFile", "SuiteResult",
    "SuiteSpec", "TrajectoryEntry", "bound_violation", "build_trajectory", "judge", "load_suite",
    "load_trajectory_file", "make_suite_spec", "reach_points", "run_suite",
]
