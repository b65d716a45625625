"""A simulation of a closed-form law as one compiled loop (``simulate(..., compiled=True)``).

Records exactly the arrays of the Python RK4 loop (t, q, pose, qdot, r, r_d, w, w_arm,
compute_time); ``compute_time`` is here the wall time of the compiled RK4 step (four law
evaluations and the update), measured inside the loop. Non-finite values stop the run as in the
Python loop (:class:`~wdcmm_qp.errors.SimulationError` with what was recorded). At a degenerate
state of the partitioned eq. (4) (wheel columns parallel, see :mod:`.closed_form`) the caller
falls back to the Python loop with the SVD law (``None`` is returned).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SimulationError
from ..formulation import Formulation
from ..result import SimulationResult
from ..robot import Robot
from .closed_form import structure
from .functions import rk4_kernel
from .trajectory import TrajectoryArrays, run_loop, schedule

CLOSED_FORM_LAWS = ("mvn", "gradient_projection", "wdcmm")


def compiled_qp_law(robot: Robot, form: Formulation, law_options: dict[str, Any]) -> Any:
    """The QP law of a compiled run (:class:`~.qp_law.CompiledQPLaw`)."""
    from .qp_law import CompiledQPLaw

    return CompiledQPLaw(form, robot.n_q, robot=robot, **law_options)


def compiled_qp_kinematics(robot: Robot, form: Formulation, kin: Any, law: Any) -> Any:
    """The kinematics of a compiled QP run stepped in Python: the QP-data kernel (recorded in
    ``law.kernel_info``)."""
    from .qp_law import CompiledKinematics

    ckin = CompiledKinematics(robot, form, kin=kin)
    k = ckin.kernel
    law.kernel_info = {"name": k.name, "compiled": k.compiled, "cached": k.cached, "build_s": k.build_s,
                       "library": str(k.library) if k.library else None}
    return ckin


def to_result(arr: TrajectoryArrays, t: np.ndarray, r_d: np.ndarray, n_q: int, params: dict[str, Any]
              ) -> SimulationResult:
    """The :class:`SimulationResult` of the recorded rows (``params`` JSON-ready)."""
    n = len(arr.Y)
    Y, rec = arr.Y, arr.rec
    n_p = Y.shape[1] - 2
    q = np.hstack([Y[:, n_p:], Y[:, 3:n_p]])
    return SimulationResult(t[:n].copy(), q, Y[:, :3].copy(), rec[:, 5:5 + n_q].copy(), rec[:, :3].copy(),
                            r_d[:n].copy(), rec[:, 3].copy(), rec[:, 4].copy(), arr.ct.copy(), extra={},
                            params=params, events={})


def run_compiled(robot: Robot, form: Formulation, ref: Any, p0: np.ndarray, times: list[float],
                 inner: dict[int, list[float]], params: dict[str, Any], *,
                 cache: str | Path | None = None) -> SimulationResult | None:
    """Integrate the closed-form ``form`` on ``robot`` along the reference ``ref`` from p0, RK4
    steps from ``times[k]`` to ``times[k + 1]`` [s] split at the breakpoints ``inner[k]`` (the
    simulator's grid); None at a degenerate state (see module docstring).

    Raises:
        SimulationError: a non-finite velocity or state (``err.result``: the recorded steps).
    """
    free, law_prm = structure(form, robot.n_q)
    t0 = time.perf_counter()
    kernel = rk4_kernel(robot, free, cache=cache)
    load_s = time.perf_counter() - t0
    sched = schedule(ref, times, inner, tuple(getattr(ref, "breakpoints", ())))
    prm = np.r_[form.lambda_p, law_prm]
    arr = run_loop(kernel, np.r_[p0, 0.0, 0.0], sched, prm, n_q=robot.n_q)
    params = {**params, "kernel": {"name": kernel.name, "compiled": kernel.compiled, "cached": kernel.cached,
                                   "build_s": kernel.build_s, "load_s": load_s,
                                   "library": str(kernel.library) if kernel.library else None}}
    if arr.status == 3:
        return None
    res = finish(arr, np.asarray(times, dtype=float), sched.REF[sched.ROW >= 0, :3], robot.n_q, params)
    if isinstance(res, SimulationError):
        raise res
    return res


def finish(arr: TrajectoryArrays, t: np.ndarray, r_d: np.ndarray, n_q: int, params: dict[str, Any]
           ) -> SimulationResult | SimulationError:
    """The run's result, or the error that stopped it (``err.result``: what was recorded; the
    message as the Python loop words it)."""
    res = to_result(arr, t, r_d, n_q, params)
    if arr.status not in (1, 2):
        return res
    k = arr.step
    tk = float(t[k] if arr.bad is not None else t[min(k + 1, len(t) - 1)])
    what = arr.bad if arr.status == 1 else "non-finite state after the step"
    msg = f"non-finite velocity or state at t = {tk:.6g} s (step {k}): {what}"
    res.events["error"] = msg
    return SimulationError(msg, result=res, step=k, time=tk)
