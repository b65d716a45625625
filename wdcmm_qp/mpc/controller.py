"""The predictive law one call per control step, for a user who runs their own loop::

    import wdcmm_qp as w

    robot = w.load_robot("wmsdm")
    ctrl = w.PredictiveController(robot, w.Parameters(nu=6.0, eta=0.01, Lambda="limits"),
                                  limits=[w.VelocityLimit(wheel=4.0, joint=0.3)],
                                  horizon=4.0, control_interval=0.05, replan_period=0.05,
                                  fine_horizon=0.25, coarse_interval=0.25)
    ctrl.start(reference, p0)                # reference(t) -> (r_d [m], v_d [m/s]), e.g. a Reference
    step = ctrl.step(t, p, q)                # hold step.qdot [rad/s] until the next call
    step.qdot, step.certified, step.info

The same :class:`~wdcmm_qp.controller.Parameters` and limit objects as
:class:`~wdcmm_qp.controller.Controller`; the controller is the law :func:`wdcmm_qp.simulate` runs
for a ``law = "mpc"`` formulation, built from the same validated tables, so the two give the same
commands. Call :meth:`PredictiveController.step` at least at every control interval boundary
(t a whole multiple of ``control_interval`` from the start).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..controller import Parameters, Step
from ..errors import ConfigError
from ..formulation import Formulation
from ..limit_objects import _Limit, limits_table
from ..robot import Robot
from .law import PredictiveLaw


class PredictiveController:
    """The predictive WDCMM (formulations/mpc_derivation.md), one call per control step.

    Args:
        robot: the robot. parameters: :class:`Parameters` (nu, eta, Lambda: the secondary
            objective; lambda_p: the per-step fallback's feedback gain).
        limits: limit objects; a :class:`~wdcmm_qp.controller.VelocityLimit` with both bounds.
        horizon, control_interval, replan_period, ...: the ``[mpc]`` keys (:mod:`wdcmm_qp.mpc_spec`),
            keyword-only, validated like a formulation file's.
        settings: extra settings of the QP solver.

    Raises:
        ConfigError: any bad value, before anything is built.
    """

    def __init__(self, robot: Robot, parameters: Parameters | None = None, *,
                 limits: list[_Limit] | tuple[_Limit, ...], horizon: float, control_interval: float,
                 replan_period: float, settings: dict[str, Any] | None = None, **mpc: Any) -> None:
        prm = parameters if parameters is not None else Parameters()
        table = {"horizon": horizon, "control_interval": control_interval, "replan_period": replan_period, **mpc}
        form = Formulation("predictive controller", law="mpc", nu=prm.nu, eta=prm.eta, lambda_p=prm.lambda_p,
                           Lambda=prm.Lambda, tables={"mpc": table, "limits": limits_table(limits)})
        self.robot = robot
        self.parameters = prm
        self.law = PredictiveLaw(form, robot, solver_settings=settings)
        self.kinematics = self.law.kin

    def start(self, reference: Any, p0: np.ndarray) -> None:
        """Begin a run: ``reference(t) -> (r_d [m], v_d [m/s])`` and the initial state
        ``p0 = [x_C, y_C, phi, theta]``; the floor is ``floor (1 + floor_margin) w_arm(p0)``."""
        if not callable(reference):
            raise ConfigError(f"reference must be callable t -> (r_d, v_d), got {reference!r}", name="reference",
                              value=reference)
        self.law.start(reference, self._state(p0, None)[0])

    def _state(self, p: Any, q: Any) -> tuple[np.ndarray, np.ndarray]:
        n = self.robot.n_arm
        pa = np.asarray(p, dtype=float)
        qa = np.zeros(2 + n) if q is None else np.asarray(q, dtype=float)
        if pa.shape != (3 + n,) or qa.shape != (2 + n,) or not (np.all(np.isfinite(pa)) and np.all(np.isfinite(qa))):
            raise ConfigError(f"p must be {3 + n} and q {2 + n} finite numbers, got shapes {pa.shape}, {qa.shape}",
                              name="state", value=(pa.tolist(), qa.tolist()))
        return pa, qa

    def step(self, t: float, p: np.ndarray, q: np.ndarray) -> Step:
        """The command to hold from time t [s] at state p, q (replanning when due)."""
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not np.isfinite(t):
            raise ConfigError(f"t must be a finite time [s], got {t!r}", name="t", value=t)
        pa, qa = self._state(p, q)
        qdot = self.law.command(float(t), pa, qa)
        info = dict(self.law.last_info)
        return Step(qdot, self.law.mode == "plan", info)

    def summary(self) -> dict[str, Any]:
        """The counts (replans, fallbacks) and the replan wall times [ms] so far."""
        return self.law.summary()
