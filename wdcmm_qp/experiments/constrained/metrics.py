"""What the constrained experiment measures on a recorded run, the same way for every variant.

* **distance to the geometric path** [m]: the distance from the end-effector r(t) to the nearest
  point of the path curve ``{r_d(tau), tau in [0, D]}``, whatever the run's timing. The path is
  sampled at ``PATH_SAMPLES`` uniform nominal times (plus its breakpoints) and taken as the
  polyline through the samples; for each r(t) a KD-tree (:class:`scipy.spatial.cKDTree`) gives the
  ``NEIGHBOURS`` nearest samples and the distance is the smallest to the segments beside them.
  :func:`path_sampling_error` states how far that polyline is from the curve (the chord error,
  measured at the segments' mid-times), an upper bound on what the sampling adds or removes;
* **bound violation** [rad/s]: ``max(|qdot| - vmax, 0)`` over the recorded velocities against the
  velocity limits, independently of what the law reports;
* **manipulability ratio** [-]: ``min_t w_arm(t) / w_arm(0)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ...trajectories import Reference

#: Uniform nominal-time samples of the geometric path.
PATH_SAMPLES = 200_000
#: Nearest samples whose adjacent segments are searched.
NEIGHBOURS = 4


@dataclass
class SampledPath:
    """A path as the polyline through samples at nominal times ``tau`` [s] (points ``pts`` [m])."""

    tau: np.ndarray
    pts: np.ndarray
    _tree: Any = field(default=None, repr=False)

    @classmethod
    def of(cls, ref: Reference, *, samples: int = PATH_SAMPLES) -> SampledPath:
        """Sample ``ref.path`` at ``samples`` uniform nominal times on [0, D] and at its breakpoints."""
        tau = np.union1d(np.linspace(0.0, ref.duration, samples), np.asarray(ref.breakpoints, dtype=float))
        return cls(tau, np.array([ref.path(float(t))[0] for t in tau]))

    def distance(self, r: np.ndarray) -> np.ndarray:
        """Distance [m] of each row of r (N, 3) to the polyline."""
        r = np.atleast_2d(np.asarray(r, dtype=float))
        k = min(NEIGHBOURS, len(self.pts))
        if self._tree is None:
            self._tree = cKDTree(self.pts)
        _, idx = self._tree.query(r, k=k)
        idx = np.asarray(idx).reshape(len(r), k)
        best = np.full(len(r), np.inf)
        last = len(self.pts) - 1
        for j in range(k):
            i = idx[:, j]
            for a, b in ((np.maximum(i - 1, 0), i), (i, np.minimum(i + 1, last))):
                best = np.minimum(best, _segment_distance(r, self.pts[a], self.pts[b]))
        return best

    def sampling_error(self, ref: Reference) -> float:
        """Largest distance [m] of the path at the segments' mid-times to the polyline (chord error)."""
        mid = 0.5 * (self.tau[:-1] + self.tau[1:])
        step = max(1, len(mid) // 20_000)  # a spread-out subset keeps this cheap
        pts = np.array([ref.path(float(t))[0] for t in mid[::step]])
        return float(self.distance(pts).max()) if len(pts) else 0.0


@lru_cache(maxsize=8)
def _cached(task: Any, r0: tuple[float, ...]) -> tuple[SampledPath, float]:
    ref = task.reference(np.array(r0))
    path = SampledPath.of(ref)
    return path, path.sampling_error(ref)


def task_path(task: Any, r0: np.ndarray) -> tuple[SampledPath, float]:
    """The sampled geometric path of ``task`` (a :class:`~wdcmm_qp.trajectories.Trajectory`)
    anchored at r0 [m], and its sampling error [m]; kept for the next run of the same task."""
    return _cached(task, tuple(float(v) for v in r0))


def _segment_distance(r: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise distance of points r to the segments [a, b] (all (N, 3))."""
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    s = np.where(den > 0, np.einsum("ij,ij->i", r - a, ab) / np.where(den > 0, den, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(r - (a + s[:, None] * ab), axis=1)


def speed_violation(qdot: np.ndarray, wheel_vmax: float, joint_vmax: float) -> float:
    """``max(|qdot| - vmax, 0)`` [rad/s] over all steps, wheels (first two) and joints (the rest)."""
    qdot = np.asarray(qdot, dtype=float)
    if qdot.size == 0:
        return 0.0
    v = max(float(np.max(np.abs(qdot[:, :2]) - wheel_vmax)), float(np.max(np.abs(qdot[:, 2:]) - joint_vmax)))
    return max(v, 0.0)


def w_arm_ratio(w_arm: np.ndarray) -> np.ndarray:
    """w_arm(t) / w_arm(0) [-]."""
    w_arm = np.asarray(w_arm, dtype=float)
    return w_arm / w_arm[0]
