"""The suite's trajectories as :class:`~wdcmm_qp.trajectories.Trajectory` objects, and the seeded
random smooth reaching motions (kind ``random_reach``).

A random reach: ``count`` points drawn uniformly from the box ``r0 +- extent`` [m] by numpy's
``default_rng(seed)`` (PCG64, stable across numpy versions for a given seed), after r0 itself,
joined by a C2 cubic spline at rest at both ends (scipy ``CubicSpline``, the waypoint kind's
``"smooth"`` mode) over the entry's duration, the legs timed in proportion to their lengths.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..trajectories import Trajectory, from_waypoints, make_trajectory
from .definition import Home, TrajectoryEntry

RANDOM_REACH = "random_reach"
_REACH_KEYS = {"seed", "count", "extent"}


def reach_points(seed: Any, count: Any, extent: Any) -> np.ndarray:
    """The offsets from r0 of a random reach [m]: the origin, then ``count`` points in the box.

    Raises:
        ConfigError: a seed that is not an integer >= 0, ``count`` not an integer in 1..50, an
            extent that is not three positive finite numbers.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"random_reach seed must be an integer >= 0, got {seed!r}", name="seed", value=seed)
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= 50:
        raise ConfigError(f"random_reach count must be an integer from 1 to 50, got {count!r}", name="count",
                          value=count)
    try:
        ext = np.array([float(v) for v in extent])
    except (TypeError, ValueError):
        ext = np.array([math.nan])
    if ext.shape != (3,) or not np.all(np.isfinite(ext)) or np.any(ext <= 0):
        raise ConfigError(f"random_reach extent must be three positive numbers [m], got {extent!r}",
                          name="extent", value=extent)
    rng = np.random.default_rng(seed)
    return np.vstack([np.zeros(3), rng.uniform(-1.0, 1.0, size=(count, 3)) * ext])


def build_trajectory(entry: TrajectoryEntry, robot_name: str, n_arm: int, home: dict[str, Home], *,
                     duration: float | None = None) -> Trajectory:
    """The trajectory of ``entry`` for the robot ``robot_name`` (an arm of ``n_arm`` joints).

    Args:
        home: the default initial arm joints per robot name.
        duration: replaces the entry's duration (the ``--quick`` subset) [s].

    Raises:
        ConfigError: no initial arm joints for this robot, or a bad kind or parameter (naming the
            trajectory's id).
    """
    theta0 = entry.theta0.get(robot_name) or (home[robot_name].theta0 if robot_name in home else None)
    if theta0 is None:
        raise ConfigError(f"trajectory {entry.id!r} gives no initial arm joints for robot {robot_name!r}, and "
                          f"the suite has no [home.{robot_name}] table: add theta0.{robot_name} = [...] "
                          f"({n_arm} joints [rad])", name="theta0", value=robot_name)
    state: dict[str, Any] = {"theta0": tuple(theta0), "phi0": entry.phi0, "xy0": entry.xy0,
                             "duration": entry.duration if duration is None else duration}
    traj: Trajectory
    try:
        if entry.kind == RANDOM_REACH:
            unknown = sorted(set(entry.params) - _REACH_KEYS)
            if unknown:
                raise ConfigError(f"unknown random_reach parameters {unknown}; known: {sorted(_REACH_KEYS)}",
                                  name="params", value=unknown)
            pts = reach_points(entry.params.get("seed"), entry.params.get("count", 4),
                               entry.params.get("extent", (0.5, 0.5, 0.3)))
            traj = from_waypoints(pts.tolist(), mode="smooth", start="shift", **state)
        else:
            traj = make_trajectory(entry.kind, **entry.params, **state)
        traj.initial_p(n_arm)
    except ConfigError as exc:
        raise ConfigError(f"trajectory {entry.id!r} ({entry.kind}) for robot {robot_name!r}: {exc}",
                          name=exc.name or "trajectory", value=exc.value) from None
    return traj
