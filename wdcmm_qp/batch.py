"""Many runs of one closed-form formulation at different (nu, eta), as one batch.

What every run of a sweep shares is done once: the robot's kinematics, the initial state, the
anchored reference and its step schedule (the references at every RK4 stage, see
:func:`.trajectory.schedule`), the compiled RK4 kernel. Each cell is then one call of the compiled
trajectory loop with its own parameter vector, and its :class:`SimulationResult` is what
``simulate(robot, formulation.with_params(nu=nu, eta=eta), task, dt=dt, compiled=True)``
returns (tested against it and against the uncompiled run). A cell that meets a degenerate state
runs through :func:`~wdcmm_qp.simulator.simulate` instead; a cell that stops early is returned as
its :class:`SimulationError`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError, SimulationError
from .formulation import Formulation, load_formulation
from .kernels.closed_form import structure
from .kernels.functions import rk4_kernel
from .kernels.run import CLOSED_FORM_LAWS, finish
from .kernels.trajectory import run_loop, schedule
from .kinematics import Kinematics
from .result import SimulationResult
from .robot import Robot, load_robot
from .robot_record import robot_record
from .trajectories import Trajectory


def _params(robot: Robot, form: Formulation, task: Trajectory, h: float, dt: float) -> dict[str, Any]:
    """The run parameters exactly as :func:`~wdcmm_qp.simulator.simulate` records them."""
    from .version import __version__

    return {
        "robot": robot_record(robot),
        "formulation": form.to_dict(), "task": task.to_dict(),
        "dt_s": h, "dt_requested_s": dt, "integrator": "rk4", "version": __version__,
        "law_options": {},
    }


def simulate_batch(robot: Robot | str, formulation: Formulation | str, task: Trajectory,
                   cells: Sequence[tuple[float, float]], *, dt: float = 0.01,
                   cache: str | Path | None = None) -> list[SimulationResult | SimulationError]:
    """One result (or the error that stopped it) per ``(nu, eta)`` of ``cells``, in order.

    Raises:
        ConfigError: a formulation that is not closed-form, or bad parameters (as simulate).
    """
    from .simulator import _anchored, _grid, simulate

    robot = load_robot(robot) if isinstance(robot, str) else robot
    form = load_formulation(formulation)
    if form.law not in CLOSED_FORM_LAWS:
        raise ConfigError(f"batched runs support the closed-form laws {list(CLOSED_FORM_LAWS)}, not law "
                          f"{form.law!r}", name="formulation", value=form.law)
    forms = [form.with_params(nu=float(nu), eta=float(eta)) for nu, eta in cells]
    if not forms:
        return []
    first: SimulationResult | SimulationError
    try:
        first = simulate(robot, forms[0], task, dt=dt, compiled=True)  # validates everything once
    except SimulationError as exc:
        first = exc
    kin = Kinematics(robot)
    p0 = task.initial_p(robot.n_arm)
    n_steps = max(1, int(round(task.duration / dt)))
    h = task.duration / n_steps
    ref = _anchored(task, kin.evaluate(p0).position)
    times, inner = _grid(task.duration, n_steps, ref.breakpoints)
    sched = schedule(ref, times, inner, tuple(ref.breakpoints))
    t = np.asarray(times, dtype=float)
    r_d = sched.REF[sched.ROW >= 0, :3]
    y0 = np.r_[p0, 0.0, 0.0]
    out: list[SimulationResult | SimulationError] = [first]
    for f in forms[1:]:
        free, law_prm = structure(f, robot.n_q)
        t0 = time.perf_counter()
        kernel = rk4_kernel(robot, free, cache=cache)
        load_s = time.perf_counter() - t0
        arr = run_loop(kernel, y0, sched, np.r_[f.lambda_p, law_prm], n_q=robot.n_q)
        if arr.status == 3:
            try:
                out.append(simulate(robot, f, task, dt=dt, compiled=True))
            except SimulationError as exc:
                out.append(exc)
            continue
        params = {**_params(robot, f, task, h, dt), "kernel": {
            "name": kernel.name, "compiled": kernel.compiled, "cached": kernel.cached, "build_s": kernel.build_s,
            "load_s": load_s, "library": str(kernel.library) if kernel.library else None}}
        out.append(finish(arr, t, r_d, robot.n_q, params))
    return out
