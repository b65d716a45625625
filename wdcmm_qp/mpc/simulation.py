"""The sampled run of a predictive formulation: the command held over each step, the plant integrated.

At each recording time t_k the law gives ``qdot`` (its plan's control, replanning when due,
:meth:`~wdcmm_qp.mpc.law.PredictiveLaw.command`); it is held over [t_k, t_k+1] and the plant
``p' = T(phi) qdot`` (with the wheel angles) is integrated by classical RK4 over that step, on the
simulator's grid (sub-stepped at the trajectory's breakpoints as every run). The recorded ``qdot``
is the command applied over the following step; ``compute_time`` holds the law's wall time at t_k
(a replan's, or the lookup's).

:func:`wdcmm_qp.simulate` calls :func:`simulate_mpc` with its recorder, reference and grid, so a
predictive run is recorded like every other (this module does not import the simulator).
``control_interval`` and ``replan_period`` must be whole multiples of the run's dt, so each held
control starts on a recorded step.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError, SimulationError
from ..kinematics import Kinematics
from ..mpc_spec import MULTIPLE_RTOL
from .law import PredictiveLaw

if TYPE_CHECKING:
    from ..config import RunConfig
    from ..result import SimulationResult


def check_grid(law: PredictiveLaw, dt: float) -> None:
    """The law's hold and replan period are whole multiples of dt [s]."""
    for key in ("control_interval", "replan_period"):
        v = getattr(law.spec, key)
        m = round(v / dt)
        if m < 1 or abs(v - m * dt) > 1e-6 * dt + MULTIPLE_RTOL * v:
            raise ConfigError(f"[mpc] {key} = {v!r} s must be a whole multiple of the run's dt = {dt!r} s",
                              name=f"mpc.{key}", value=v)


def check_run(cfg: RunConfig, law: PredictiveLaw) -> None:
    """The run integrates with rk4 on a dt that divides the law's hold and replan period."""
    if cfg.integrator != "rk4":
        raise ConfigError(f"formulation {cfg.formulation.name!r} holds its commands over each step: use the fixed-step "
                          "rk4 integrator", name="integrator", value=cfg.integrator)
    check_grid(law, cfg.task.duration / max(1, int(round(cfg.task.duration / cfg.dt))))


def _held_rk4(kin: Kinematics, y: np.ndarray, u: np.ndarray, knots: list[float]) -> np.ndarray:
    """Classical RK4 of ``[p, phi_l, phi_r]' = [T(phi) u, u_wheels]`` with u held, over the sub-steps between knots."""
    def rate(z: np.ndarray) -> np.ndarray:
        return np.concatenate((kin.platform_rates(z[2], u), u[:2]))

    for a, b in zip(knots[:-1], knots[1:], strict=True):
        h = b - a
        k1 = rate(y)
        k2 = rate(y + h / 2 * k1)
        k3 = rate(y + h / 2 * k2)
        k4 = rate(y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def simulate_mpc(cfg: RunConfig, law: PredictiveLaw, kin: Kinematics, ref: Any, times: list[float],
                 inner: dict[int, list[float]], rec: Any, params: dict[str, Any]) -> SimulationResult:
    """Run ``cfg`` (a ``law = "mpc"`` formulation) with the command held over each step (module docstring).

    Args:
        cfg: the run. law: the predictive law. kin: the robot's kinematics. ref: the anchored reference.
        times, inner: the recording grid and the breakpoints inside each step [s]. rec: the
            simulator's recorder. params: the run's parameters (the law's description is added).

    Raises:
        ConfigError: an adaptive integrator, or times that do not fit dt (before any step).
        SimulationError: a non-finite state or command; ``err.result`` holds what was recorded.
    """
    check_run(cfg, law)
    n_steps = len(times) - 1
    n_p = 3 + cfg.robot.n_arm
    p0 = cfg.task.initial_p(cfg.robot.n_arm)
    law.start(ref, p0)
    y = np.r_[p0, 0.0, 0.0]
    for k in range(n_steps + 1):
        t = times[k]
        p = y[:n_p]
        c0 = time.perf_counter()
        u = law.command(t, p, np.concatenate((y[n_p:], y[3:n_p])))
        ct = time.perf_counter() - c0
        if not np.all(np.isfinite(u)):
            msg = f"non-finite command at t = {t:.6g} s (step {k}): {u}"
            raise SimulationError(msg, result=rec.result(params, {"error": msg}), step=k, time=t)
        ks = kin.evaluate(p)
        info = dict(law.last_info)
        info["bound_violation"] = float(max(np.max(law.lb - u), np.max(u - law.ub), 0.0))
        rec.add(t, y, u, ks.position, ref(t)[0], ks.w, ks.w_arm, ct, info)
        if k == n_steps:
            break
        y = _held_rk4(kin, y, u, [t, *inner.get(k, ()), times[k + 1]])
        if not np.all(np.isfinite(y)):
            msg = f"non-finite state at t = {times[k + 1]:.6g} s (step {k}): {y}"
            raise SimulationError(msg, result=rec.result(params, {"error": msg}), step=k, time=times[k + 1])
    params["law"] = law.describe()
    return rec.result(params, law.summary())
