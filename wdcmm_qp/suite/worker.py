"""One cell of the suite, run on a worker: a full simulation, the leaderboard's metrics, success.

The leaderboard's metrics of a run (all over the recorded steps):

* ``max_position_error_m``, ``rms_position_error_m``: |r_d - r| [m];
* ``max_abs_theta_dot_rad_s``, ``max_abs_phi_dot_rad_s``: the largest joint and wheel speeds [rad/s];
* ``saltus_rad_s2``: the largest step-to-step change of qdot per unit time [rad/s^2] (:mod:`wdcmm_qp.metrics`);
* ``min_w_arm``, ``min_w_arm_ratio``: the smallest arm manipulability, absolute and over w_arm(0);
* ``bound_violation_rad_s``: ``max(|qdot| - bound, 0)`` against the criterion's wheel and joint
  bounds [rad/s] (a robot whose file says ``limits = "urdf"``: its URDF's, a prismatic joint's in
  [m/s]), for every formulation (with or without limits of its own);
* ``time_per_step_ms``: the run's wall time over its steps [ms], without the compiled kernel's load
  (or first compile, recorded as ``kernel_load_s``); the machine's load included. The record's
  ``cpu_time_s`` is the CPU time of the run: the worker's and that of the C compiler it ran, if any.
"""

from __future__ import annotations

import math
import os
import time
import traceback
from typing import Any

import numpy as np

from ..errors import SimulationError, WdcmmError
from .definition import Success

SERIES_POINTS = 200
"""Samples of the error and w_arm(t) / w_arm(0) kept per run for the figure grid."""


def bound_violation(qdot: np.ndarray, wheel: float | np.ndarray, joint: float | np.ndarray) -> float:
    """``max(|qdot| - bound, 0)`` [rad/s] over all steps: wheels (first two entries) and joints
    (scalars or per-coordinate bounds; a prismatic joint's in [m/s])."""
    q = np.asarray(qdot, dtype=float)
    if q.size == 0:
        return 0.0
    return max(float(np.max(np.abs(q[:, :2]) - wheel)), float(np.max(np.abs(q[:, 2:]) - joint)), 0.0)


def judge(metrics: dict[str, Any], complete: bool, crit: Success) -> list[str]:
    """The criteria a run misses (empty: a success); see :class:`~wdcmm_qp.suite.definition.Success`."""
    missed = [] if complete else ["incomplete"]
    checks = (("max_position_error_m", lambda v: v <= crit.max_position_error_m, "error"),
              ("min_w_arm_ratio", lambda v: v >= crit.min_w_arm_ratio, "w_arm"),
              ("bound_violation_rad_s", lambda v: v <= crit.velocity_tolerance_rad_s, "bounds"))
    for key, ok, label in checks:
        v = metrics.get(key)
        if not isinstance(v, (int, float)) or not math.isfinite(v) or not ok(v):
            missed.append(label)
    return missed


def suite_metrics(res: Any, crit: Success, wall_s: float, robot: Any = None) -> dict[str, Any]:
    """The leaderboard's metrics of a :class:`~wdcmm_qp.result.SimulationResult` (module docstring);
    the velocity bounds are the criterion's for ``robot`` (:meth:`Success.velocity_bounds`)."""
    m = res.metrics
    out: dict[str, Any] = {k: m[k] for k in ("steps", "max_position_error_m", "rms_position_error_m",
                                              "max_abs_theta_dot_rad_s", "max_abs_phi_dot_rad_s", "saltus_rad_s2",
                                              "min_w_arm", "initial_w_arm") if k in m}
    if len(res.w_arm):
        out["min_w_arm_ratio"] = float(np.min(res.w_arm) / res.w_arm[0]) if res.w_arm[0] > 0 else math.nan
    out["bound_violation_rad_s"] = bound_violation(res.qdot, *crit.velocity_bounds(robot))
    out["time_per_step_ms"] = 1e3 * wall_s / max(1, len(res.t))
    out["complete"] = bool(res.complete)
    return {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in out.items()}


def _series(res: Any) -> dict[str, list[float]]:
    n = len(res.t)
    if n == 0:
        return {"t": [], "error_m": [], "w_arm_ratio": []}
    idx = np.unique(np.linspace(0, n - 1, min(n, SERIES_POINTS)).round().astype(int))
    w0 = res.w_arm[0] if res.w_arm[0] > 0 else math.nan
    return {"t": res.t[idx].tolist(), "error_m": res.position_error[idx].tolist(),
            "w_arm_ratio": (res.w_arm[idx] / w0).tolist()}


def run_suite_cell(cell: dict[str, str], config: Any, crit: Success, compiled: bool) -> dict[str, Any]:
    """Simulate one cell and return its record (runs in a worker; never raises for a failed run).

    ``cell``: the trajectory id, formulation and robot names; ``config``: its
    :class:`~wdcmm_qp.config.RunConfig`.
    """
    from ..simulator import simulate
    from ..version import __version__

    t0, c0 = time.perf_counter(), _cpu_s()
    rec: dict[str, Any] = {**cell, "status": "ok", "error_type": None, "error": None, "expected": True,
                           "metrics": {}, "success": False, "missed": [], "version": __version__}
    res = None
    try:
        with np.errstate(all="ignore"):
            try:
                res = simulate(config, compiled=compiled)
            except SimulationError as exc:  # a run stopped early: its recorded part is judged
                rec.update(status="failed", error_type=type(exc).__name__, error=str(exc),
                           failed_at_s=None if exc.time is None else float(exc.time))
                res = exc.result
            if res is not None:
                rec["kernel_load_s"] = float((res.params.get("kernel") or {}).get("load_s") or 0.0)
                m = suite_metrics(res, crit, time.perf_counter() - t0 - rec["kernel_load_s"], config.robot)
                rec["metrics"] = {k: v for k, v in m.items() if not (isinstance(v, float) and not math.isfinite(v))}
                rec["series"] = _series(res)
                rec["missed"] = judge(m, rec["status"] == "ok" and m["complete"], crit)
                rec["success"] = not rec["missed"]
    except WdcmmError as exc:
        rec.update(status="failed", error_type=type(exc).__name__, error=str(exc), missed=["incomplete"])
    except Exception as exc:  # noqa: BLE001 - a bug or a broken worker must not stop the suite
        tb = traceback.format_exception(type(exc), exc, exc.__traceback__)
        rec.update(status="failed", error_type=type(exc).__name__, error=f"{type(exc).__name__}: {exc}",
                   expected=False, traceback="".join(tb[-6:]), missed=["incomplete"])
    if rec["status"] == "ok" and not rec["metrics"]:
        rec.update(status="failed", error_type="NoMetrics", error="the run recorded no steps", missed=["incomplete"])
    rec["wall_time_s"] = time.perf_counter() - t0
    rec["cpu_time_s"] = _cpu_s() - c0
    return rec


def _cpu_s() -> float:
    """CPU time of this process and of its finished children (a kernel's C compiler) [s]."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system
