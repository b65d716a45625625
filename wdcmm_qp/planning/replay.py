"""A law that replays planned controls as a zero-order hold, for :func:`wdcmm_qp.simulate`.

The simulator calls a law with ``timed = True`` with the time ``t`` [s] and the side of the
reference (+1 right-hand, -1 left-hand value): an RK4 step ending on a control switch takes the
control of the interval it lies in at every stage, so a plan whose control interval is a multiple
of the run's step is integrated exactly as held (no stage sees the next interval's control).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..kinematics import KinematicState
from ..qp.limits import LimitSet
from ..qp.problem import bound_violation


class ControlReplay:
    """Replay ``controls[k]`` [rad/s] on ``[k H, (k+1) H)`` (the last one held to the end).

    Records, at every recorded step, the largest violation of the limits' velocity and acceleration
    box (:meth:`~wdcmm_qp.qp.limits.LimitSet.box` without its gain-based joint-position rows, which
    the planner imposes on the angles themselves) as ``bound_violation`` [rad/s].

    Args:
        controls: (N, 2+n) the held controls [rad/s].
        control_dt: H [s].
        limits: the formulation's limits (for the recorded violation).
    """

    timed = True

    def __init__(self, controls: np.ndarray, control_dt: float, limits: LimitSet) -> None:
        self.controls = np.asarray(controls, dtype=float)
        self.control_dt = float(control_dt)
        self.limits = limits
        self.stateful = limits.stateful
        self.dt: float | None = None
        self.events: dict[str, Any] = {}
        self.last_info: dict[str, Any] = {}

    def bind(self, *, dt: float) -> None:
        """The simulator's step [s] (the acceleration bound's step)."""
        self.dt = dt

    def index(self, t: float, side: int = 1) -> int:
        """The interval whose control holds at t (its right-hand value for side +1, left-hand for -1)."""
        s = t / self.control_dt
        eps = 1e-9
        k = math.floor(s + eps) if side >= 0 else math.ceil(s - eps) - 1
        return min(max(k, 0), len(self.controls) - 1)

    def __call__(self, ks: KinematicState, r_prime: np.ndarray, *, q: np.ndarray, qdot_prev: np.ndarray | None,
                 t: float = 0.0, side: int = 1) -> np.ndarray:
        u = self.controls[self.index(t, side)].copy()
        if self.limits.any:
            lb, ub = self.limits.velocity_box()
            acc = self.limits.acceleration_box(qdot_prev, self.dt)
            if acc is not None:
                lb, ub = np.maximum(lb, acc[0]), np.minimum(ub, acc[1])
            self.last_info = {"bound_violation": bound_violation(u, lb, ub)}
        return u

    def describe(self) -> dict[str, Any]:
        """What the run's params record of the law."""
        return {"kind": "plan_replay", "control_dt_s": self.control_dt, "n_controls": len(self.controls)}
