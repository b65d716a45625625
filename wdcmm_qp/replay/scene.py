"""The geometry of a replay: what is drawn at each shown instant, in world coordinates [m].

At each of the shown instants t_k (a subsample of the run's steps, evenly spread in time, first and
last included):

* the arm: the world positions of C, of every joint origin of the chain and of the end-effector,
  from the run's state p = [x_C, y_C, phi, theta] through :meth:`Kinematics.frame_points`;
* the platform: a drawn outline (not a collision model) -- a rectangle 2b wide, from one wheel radius
  behind the wheel axle to one wheel radius ahead of both the axle and C, the axle midpoint lying
  d behind C along the heading (docs/model.md); the two wheels as circles of radius r at +-b; and
  the heading, an arrow of length b from C along phi.

Over the whole run: the desired path r_d and the actual path r = g(p), the platform's path (C on
the ground), w_arm and the position error |r_d - r|, each thinned to at most ``max_path_points``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..kinematics import Kinematics
from ..result import SimulationResult

_WHEEL_SEGMENTS = 16


@dataclass(frozen=True)
class Scene:
    """A replay's content (arrays in world coordinates [m]; F shown instants, P path points).

    Attributes:
        t: (F,) shown instants [s]. index: (F,) their step indices in the run.
        arm: (F, k, 3) C, the joint origins and the end-effector.
        body: (F, 5, 3) the closed platform outline. wheels: (F, 2 * (S + 2), 3) both wheel circles,
            NaN-separated. heading: (F, 2, 3) the heading arrow from C.
        path_t: (P,) [s]. desired, actual, base_path: (P, 3) r_d, r and C on the ground.
        w_arm: (P,) arm manipulability. error: (P,) |r_d - r| [m].
        w_now, error_now: (F,) the same at the shown instants.
        bounds: (2, 3) lower and upper corners of everything drawn [m].
        label: a title (run name, robot, formulation).
    """

    t: np.ndarray
    index: np.ndarray
    arm: np.ndarray
    body: np.ndarray
    wheels: np.ndarray
    heading: np.ndarray
    path_t: np.ndarray
    desired: np.ndarray
    actual: np.ndarray
    base_path: np.ndarray
    w_arm: np.ndarray
    error: np.ndarray
    w_now: np.ndarray
    error_now: np.ndarray
    bounds: np.ndarray
    label: str

    @property
    def n_frames(self) -> int:
        """F, the number of shown instants."""
        return len(self.t)


def pick(t: np.ndarray, n: int) -> np.ndarray:
    """Indices of at most ``n`` steps of ``t`` spread evenly in time, first and last included, increasing."""
    if len(t) <= n:
        return np.arange(len(t))
    targets = np.linspace(t[0], t[-1], n)
    idx = np.clip(np.searchsorted(t, targets), 0, len(t) - 1)
    idx[-1] = len(t) - 1
    return np.unique(idx)


def _outline(kin: Kinematics, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Platform outline, wheels and heading arrow at each pose (x_C, y_C, phi) (F, 3) [m, rad]."""
    pl = kin.robot.platform
    r, b, d = pl.wheel_radius, pl.half_axle, pl.offset
    # local frame at the axle midpoint: x forward along phi, y to the left, z up
    x0, x1 = min(0.0, d) - r, max(0.0, d) + r
    body = np.array([[x0, -b, 0], [x1, -b, 0], [x1, b, 0], [x0, b, 0], [x0, -b, 0]], dtype=float)
    a = np.linspace(0, 2 * np.pi, _WHEEL_SEGMENTS + 1)
    circ = np.c_[r * np.cos(a), np.zeros_like(a), r + r * np.sin(a)]
    gap = np.full((1, 3), np.nan)
    wheels = np.vstack([circ + [0, -b, 0], gap, circ + [0, b, 0], gap])
    arrow = np.array([[d, 0, 0.0], [d + b, 0, 0.0]])

    def place(local: np.ndarray) -> np.ndarray:
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        ax = pose[:, 0] - d * c  # axle midpoint, d behind C
        ay = pose[:, 1] - d * s
        x = ax[:, None] + c[:, None] * local[None, :, 0] - s[:, None] * local[None, :, 1]
        y = ay[:, None] + s[:, None] * local[None, :, 0] + c[:, None] * local[None, :, 1]
        z = np.broadcast_to(local[None, :, 2], x.shape)
        return np.stack([x, y, z], axis=-1)

    return place(body), place(wheels), place(arrow)


def build_scene(res: SimulationResult, kin: Kinematics, *, max_frames: int = 200,
                max_path_points: int = 1500, label: str = "") -> Scene:
    """The replay of ``res`` on the robot of ``kin``: at most ``max_frames`` instants.

    Raises:
        ConfigError: ``max_frames`` < 2 or ``max_path_points`` < 2, or the run's arm size is not the robot's.
    """
    for name, v in (("max_frames", max_frames), ("max_path_points", max_path_points)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 2:
            raise ConfigError(f"{name} must be an integer >= 2, got {v!r}", name=name, value=v)
    if res.q.shape[1] != 2 + kin.n:
        raise ConfigError(f"the run has {res.q.shape[1] - 2} arm joints, the robot {kin.n}", name="robot",
                          value=kin.robot.name)
    idx = pick(res.t, max_frames)
    p = np.c_[res.pose[idx], res.q[idx, 2:]]
    arm = np.stack([kin.frame_points(pk) for pk in p])
    body, wheels, heading = _outline(kin, res.pose[idx])
    pi = pick(res.t, max_path_points)
    base = np.c_[res.pose[pi, :2], np.zeros(len(pi))]
    pts = np.concatenate([arm.reshape(-1, 3), body.reshape(-1, 3), wheels.reshape(-1, 3), res.r_d[pi],
                          res.r[pi], base])
    pts = pts[np.isfinite(pts).all(axis=1)]
    bounds = np.array([pts.min(axis=0), pts.max(axis=0)])
    bounds[0, 2] = min(bounds[0, 2], 0.0)
    err = np.linalg.norm(res.r_d - res.r, axis=1)
    return Scene(res.t[idx], idx, arm, body, wheels, heading, res.t[pi], res.r_d[pi], res.r[pi], base,
                 res.w_arm[pi], err[pi], res.w_arm[idx], err[idx], bounds, label)


def run_label(res: SimulationResult, name: str = "") -> str:
    """``name``, the robot, formulation and task of a run, as far as its parameters say."""
    prm = res.params if isinstance(res.params, dict) else {}

    def field(key: str) -> str:
        v = prm.get(key)
        return str(v.get("name", "")) if isinstance(v, dict) else str(v or "")

    parts = [name, field("robot"), field("formulation"), field("task")]
    text = " | ".join(s for s in parts if s)
    return text + ("" if res.complete else " (stopped early)")
