"""The experiment's ``plan`` rows: the whole-task plan (:mod:`wdcmm_qp.planning`) under the same box,
as "the best the limits allow", its outcome cached in the output folder.

The plan's run ``<task>_<formulation>_plan.npz/.json`` is reused when its json records the same
task, formulation, step, control interval, floor, regulariser and ipopt options (a plan's solve takes
up to a minute; the per-step rows seconds); otherwise it is planned (:func:`wdcmm_qp.planning.plan`, its defaults) and
saved. A plan that failed (a :class:`~wdcmm_qp.errors.PlanError`: ipopt's status) is cached too, as
``<task>_<formulation>_plan.failed.json`` under the same key, so a rerun reports it without
solving it again; a later successful plan of the same row replaces it.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from ...infra.files import write_json
from ...result import SimulationResult


def plan_control_dt(dt: float) -> float:
    """The control interval of the rows [s]: the planner's default, rounded to a whole number of steps dt."""
    from ...planning import CONTROL_DT

    return dt * max(1, round(CONTROL_DT / dt))


def plan_key(task: dict[str, Any], formulation: str, dt: float, control_dt: float, floor: float,
             regularisation: float | str, ipopt: dict[str, Any]) -> dict[str, Any]:
    """What a cached plan outcome must record to be reused (JSON-normalised; ``ipopt``: the solver's options)."""
    return json.loads(json.dumps({"task": task, "formulation": formulation, "dt_s": dt, "control_dt_s": control_dt,
                                  "floor": floor, "regularisation": regularisation, "ipopt": ipopt}))


def _same(prm: dict[str, Any], key: dict[str, Any]) -> bool:
    """Whether a saved run's params record ``key`` (control interval to 1e-12 relative)."""
    p = prm.get("plan", {})
    cdt = key["control_dt_s"]
    return (prm.get("task") == key["task"] and prm.get("formulation", {}).get("name") == key["formulation"]
            and prm.get("dt_requested_s") == key["dt_s"] and abs(p.get("control_dt_s", -1.0) - cdt) <= 1e-12 * cdt
            and p.get("floor") == key["floor"] and p.get("regularisation") == key["regularisation"]
            and p.get("ipopt") == key["ipopt"])


def cached_plan(out: Path, name: str, key: dict[str, Any]) -> SimulationResult | None:
    """The saved plan run ``name`` in ``out`` if its json records ``key`` (:func:`plan_key`); else None
    (missing, other, unreadable)."""
    npz, js = out / f"{name}.npz", out / f"{name}.json"
    if not (npz.is_file() and js.is_file()):
        return None
    try:
        return SimulationResult.load(npz) if _same(json.loads(js.read_text()).get("params", {}), key) else None
    except (OSError, ValueError, KeyError, AttributeError, TypeError):
        return None


def failed_path(out: Path, name: str) -> Path:
    """Where a failed plan's outcome is cached."""
    return out / f"{name}.failed.json"


def cached_failure(out: Path, name: str, key: dict[str, Any]) -> dict[str, Any] | None:
    """The cached failure of plan ``name`` (``{"key", "error", "status", "iterations", "solve_time_s"}``)
    if it records ``key``; else None."""
    try:
        doc = json.loads(failed_path(out, name).read_text())
        return doc if isinstance(doc, dict) and doc.get("key") == key else None
    except (OSError, ValueError):
        return None


def plan_row(task: str, formulation: str, name: str, out: str, dt: float) -> tuple[SimulationResult | None,
                                                                                  str | None, dict[str, Any]]:
    """(run, error text or None, extra row fields) of one plan row: the cached outcome (run or failure),
    or a new plan, its run or its failure saved."""
    from ...errors import PlanError
    from ...planning import FLOOR, IPOPT_OPTIONS, plan
    from ...trajectories import make_trajectory

    control_dt = plan_control_dt(dt)
    folder = Path(out)
    key = plan_key(make_trajectory(task).to_dict(), formulation, dt, control_dt, FLOOR, "auto", IPOPT_OPTIONS)
    extra: dict[str, Any] = {"plan_control_dt_s": control_dt}
    failed = cached_failure(folder, name, key)
    if failed is not None:
        extra.update(plan_cached=True, plan_status=failed.get("status"), plan_iterations=failed.get("iterations"),
                     plan_solve_time_s=failed.get("solve_time_s"))
        return None, f"{failed.get('error')} (cached outcome)", extra
    res = cached_plan(folder, name, key)
    extra["plan_cached"] = res is not None
    if res is None:
        t0 = time.perf_counter()
        try:
            res = plan("wmsdm", formulation, task, control_dt=control_dt, dt=dt)
        except PlanError as exc:
            err = f"{type(exc).__name__}: {exc}"
            extra.update(plan_status=exc.status, plan_iterations=exc.iterations, plan_solve_time_s=exc.solve_time,
                         plan_wall_s=time.perf_counter() - t0)
            write_json(failed_path(folder, name), {"key": key, "error": err, "status": exc.status,
                                                    "iterations": exc.iterations, "solve_time_s": exc.solve_time})
            return None, err, extra
        except Exception as exc:  # noqa: BLE001 - recorded: the table says which plan failed and why
            return None, f"{type(exc).__name__}: {exc}", extra
        extra["plan_wall_s"] = time.perf_counter() - t0
        res.save(out, name)
        failed_path(folder, name).unlink(missing_ok=True)
    m = res.metrics
    extra["plan_regularisation_m2"] = res.params.get("plan", {}).get("regularisation_m2")
    extra.update(plan_status=m.get("plan_status"), plan_iterations=m.get("plan_iterations"),
                 plan_solve_time_s=m.get("plan_solve_time_s"))
    return res, None, extra
