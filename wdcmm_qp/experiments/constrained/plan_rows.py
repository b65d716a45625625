"""The experiment's ``plan`` rows: the whole-task plan (:mod:`wdcmm_qp.planning`) under the same box,
as "the best the limits allow", its run cached in the output folder.

The plan's run ``<task>_<formulation>_plan.npz/.json`` is reused when its json records the same
task, formulation, step, control interval and floor (a plan's solve takes minutes; the per-step rows
seconds); otherwise it is planned (compiled NLP, :func:`wdcmm_qp.planning.plan`) and saved.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from ...result import SimulationResult


def plan_control_dt(dt: float) -> float:
    """The control interval of the rows [s]: the planner's default, rounded to a whole number of steps dt."""
    from ...planning import CONTROL_DT

    return dt * max(1, round(CONTROL_DT / dt))


def cached_plan(out: Path, name: str, task: dict[str, Any], formulation: str, dt: float, control_dt: float,
                floor: float) -> SimulationResult | None:
    """The saved plan run ``name`` in ``out`` if its json records this task (``Trajectory.to_dict()``),
    formulation, step [s], control interval [s] and floor; else None (missing, other, unreadable)."""
    npz, js = out / f"{name}.npz", out / f"{name}.json"
    if not (npz.is_file() and js.is_file()):
        return None
    try:
        prm = json.loads(js.read_text()).get("params", {})
        same = (prm.get("task") == json.loads(json.dumps(task))
                and prm.get("formulation", {}).get("name") == formulation and prm.get("dt_requested_s") == dt
                and abs(prm.get("plan", {}).get("control_dt_s", -1.0) - control_dt) <= 1e-12 * control_dt
                and prm.get("plan", {}).get("floor") == floor)
        return SimulationResult.load(npz) if same else None
    except (OSError, ValueError, KeyError, AttributeError, TypeError):
        return None


def plan_row(task: str, formulation: str, name: str, out: str, dt: float) -> tuple[SimulationResult | None,
                                                                                  str | None, dict[str, Any]]:
    """(run, error text or None, extra row fields) of one plan row: the cached run, or a new plan saved."""
    from ...planning import FLOOR, plan
    from ...trajectories import make_trajectory

    control_dt = plan_control_dt(dt)
    res = cached_plan(Path(out), name, make_trajectory(task).to_dict(), formulation, dt, control_dt, FLOOR)
    extra: dict[str, Any] = {"plan_cached": res is not None, "plan_control_dt_s": control_dt}
    if res is None:
        t0 = time.perf_counter()
        try:
            res = plan("wmsdm", formulation, task, control_dt=control_dt, dt=dt, compiled=True)
        except Exception as exc:  # noqa: BLE001 - recorded: the table says which plan failed and why
            return None, f"{type(exc).__name__}: {exc}", extra
        extra["plan_wall_s"] = time.perf_counter() - t0
        res.save(out, name)
    m = res.metrics
    extra.update(plan_status=m.get("plan_status"), plan_iterations=m.get("plan_iterations"),
                 plan_solve_time_s=m.get("plan_solve_time_s"))
    return res, None, extra
