"""One cell of the sweep, run on a worker: a full simulation, its metrics, or why it failed."""

from __future__ import annotations

import math
import time
import traceback
from typing import Any

import numpy as np

from ..config import RunConfig
from ..errors import SimulationError, WdcmmError


def _scalar(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, str):
        return v
    return None


def _clean_metrics(m: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in m.items():
        s = _scalar(v)
        if s is not None:
            out[str(k)] = s
    return out


def _nonfinite(m: dict[str, Any]) -> list[str]:
    return [k for k, v in m.items() if isinstance(v, float) and not math.isfinite(v)]


def run_cell(config: RunConfig, nu: float, eta: float) -> dict[str, Any]:
    """Simulate ``config`` at (nu, eta) and return the cell's record (runs in a worker; never raises
    for a failed run)."""
    from .. import __version__
    from ..simulator import simulate

    t0 = time.perf_counter()
    rec: dict[str, Any] = {"nu": float(nu), "eta": float(eta), "status": "ok", "error_type": None,
                           "error": None, "failed_at_s": None, "expected": True, "metrics": {},
                           "version": __version__}
    try:
        with np.errstate(all="ignore"):
            cell = config.with_params(nu=float(nu), eta=float(eta))
            res = simulate(cell.robot, cell.formulation, cell.task, **cell.simulate_kwargs())
            metrics = _clean_metrics(res.metrics)
        bad = _nonfinite(metrics)
        if bad:
            rec.update(status="failed", error_type="NonFiniteMetrics",
                       error=f"run completed but metrics are not finite: {bad}", partial_metrics=metrics)
        else:
            rec["metrics"] = metrics
    except WdcmmError as exc:
        rec.update(status="failed", error_type=type(exc).__name__, error=str(exc))
        if isinstance(exc, SimulationError):
            rec["failed_at_s"] = None if exc.time is None else float(exc.time)
            if exc.result is not None:
                try:
                    with np.errstate(all="ignore"):
                        rec["partial_metrics"] = _clean_metrics(exc.result.metrics)
                except Exception:  # noqa: BLE001 - partial metrics are a courtesy
                    pass
    except Exception as exc:  # noqa: BLE001 - a bug or a broken worker must not stop the sweep
        tb = traceback.format_exception(type(exc), exc, exc.__traceback__)
        rec.update(status="failed", error_type=type(exc).__name__, error=f"{type(exc).__name__}: {exc}",
                   expected=False, traceback="".join(tb[-6:]))
    rec["wall_time_s"] = time.perf_counter() - t0
    return rec
