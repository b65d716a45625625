"""The sampled run of a predictive formulation: the command held over each step, the plant integrated.

At each recording time t_k the law gives ``qdot`` (its plan's control, replanning when due,
:meth:`~wdcmm_qp.mpc.law.PredictiveLaw.command`); it is held over [t_k, t_k+1] and the plant
``p' = T(phi) qdot`` (with the wheel angles) is integrated by the simulator's RK4 over that step
(sub-stepped where the trajectory has a breakpoint inside it). The recorded ``qdot`` is the
command applied over the following step; ``compute_time`` holds the law's wall time at t_k
(a replan's, or the lookup's).

``control_interval`` and ``replan_period`` must be whole multiples of the run's dt, so each held
control starts on a recorded step.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..config import RunConfig
from ..errors import ConfigError, SimulationError, SolverError
from ..kinematics import Kinematics
from ..result import SimulationResult
from ..simulator import _anchored, _grid, _NonFinite, _Recorder, _rk4_step
from .law import PredictiveLaw
from .spec import MULTIPLE_RTOL


def check_grid(law: PredictiveLaw, dt: float) -> None:
    """The law's hold and replan period are whole multiples of dt [s]."""
    for key in ("control_interval", "replan_period"):
        v = getattr(law.spec, key)
        m = round(v / dt)
        if m < 1 or abs(v - m * dt) > 1e-6 * dt + MULTIPLE_RTOL * v:
            raise ConfigError(f"[mpc] {key} = {v!r} s must be a whole multiple of the run's dt = {dt!r} s",
                              name=f"mpc.{key}", value=v)


def simulate_mpc(cfg: RunConfig, *, kinematics: Kinematics | None = None, law: PredictiveLaw | None = None,
                 params: dict[str, Any]) -> SimulationResult:
    """Run ``cfg`` (a ``law = "mpc"`` formulation) with the command held over each step (module docstring).

    Raises:
        ConfigError: an adaptive integrator, or times that do not fit dt (before any step).
        SimulationError: a non-finite state or command; ``err.result`` holds what was recorded.
    """
    robot, task = cfg.robot, cfg.task
    if cfg.integrator != "rk4":
        raise ConfigError(f"formulation {cfg.formulation.name!r} holds its commands over each step: use the fixed-step "
                          "rk4 integrator", name="integrator", value=cfg.integrator)
    n = robot.n_arm
    n_p = 3 + n
    p0 = task.initial_p(n)
    kin = kinematics if kinematics is not None else Kinematics(robot)
    the_law = law if law is not None else PredictiveLaw(cfg.formulation, robot, kinematics=kin,
                                                        **cfg.law_options)
    n_steps = max(1, int(round(task.duration / cfg.dt)))
    h = task.duration / n_steps
    check_grid(the_law, h)
    ref = _anchored(task, kin.evaluate(p0).position)
    times, inner = _grid(task.duration, n_steps, ref.breakpoints)
    the_law.start(ref, p0)
    rec = _Recorder(robot.n_q)

    def plant(y: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.concatenate((kin.platform_rates(y[2], u), u[:2]))

    y = np.r_[p0, 0.0, 0.0]
    k, t = 0, 0.0
    try:
        for k in range(n_steps + 1):
            t = times[k]
            p = y[:n_p]
            q = np.concatenate((y[n_p:], y[3:n_p]))
            c0 = time.perf_counter()
            u = the_law.command(t, p, q)
            ct = time.perf_counter() - c0
            if not np.all(np.isfinite(u)):
                raise _NonFinite(t, u)
            ks = kin.evaluate(p)
            r_d = ref(t)[0]
            info = dict(the_law.last_info)
            info["bound_violation"] = float(max(np.max(the_law.lb - u), np.max(u - the_law.ub), 0.0))
            rec.add(t, y, u, ks.position, r_d, ks.w, ks.w_arm, ct, info)
            if k == n_steps:
                break
            held = lambda tt, yy, side=1, u=u: (plant(yy, u), None, None)  # noqa: E731
            y = _rk4_step(held, [t, *inner.get(k, ()), times[k + 1]], y, plant(y, u))
            if not np.all(np.isfinite(y)):
                raise _NonFinite(times[k + 1], y)
    except _NonFinite as exc:
        msg = f"non-finite command or state at t = {exc.t:.6g} s (step {k}): {exc.value}"
        raise SimulationError(msg, result=rec.result(params, {"error": msg}), step=k, time=exc.t) from None
    except SolverError as exc:
        msg = f"QP solve failed at t = {t:.6g} s (step {k}): {exc}"
        raise SimulationError(msg, result=rec.result(params, {"error": msg}), step=k, time=t) from exc
    params["law"] = the_law.describe()
    return rec.result(params, the_law.summary())
