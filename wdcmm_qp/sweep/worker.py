"""One cell of the sweep, run on a worker: a full simulation, its metrics, or why it failed."""

from __future__ import annotations

import time
import traceback
from typing import Any

import numpy as np

from ..errors import SimulationError, WdcmmError
from ..metrics import nonfinite_metrics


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


def run_cell(common: dict[str, Any], nu: float, eta: float, *, result: Any = None,
             wall_s: float | None = None) -> dict[str, Any]:
    """Simulate one cell and return its record (runs in a worker; never raises for a failed run).

    ``common`` holds ``config``, the sweep's :class:`~wdcmm_qp.config.RunConfig` (the cell is its
    ``with_params(nu=nu, eta=eta)``), and optionally ``compiled`` (simulate's option). ``result``: the cell's run (a
    SimulationResult or the SimulationError that stopped it) when it was computed in a batch
    (:func:`run_batch`), which took ``wall_s`` per cell.
    """
    from ..simulator import simulate
    from ..version import __version__

    t0 = time.perf_counter()
    rec: dict[str, Any] = {"nu": float(nu), "eta": float(eta), "status": "ok", "error_type": None,
                           "error": None, "failed_at_s": None, "expected": True, "metrics": {},
                           "version": __version__}
    try:
        with np.errstate(all="ignore"):
            cell = common["config"].with_params(nu=float(nu), eta=float(eta))
            if result is None:
                res = simulate(cell.robot, cell.formulation, cell.task, **cell.simulate_kwargs(),
                               compiled=bool(common.get("compiled", False)))
            elif isinstance(result, SimulationError):
                raise result
            else:
                res = result
            metrics = _clean_metrics(res.metrics)
        bad = nonfinite_metrics(metrics)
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
    rec["wall_time_s"] = time.perf_counter() - t0 + (wall_s or 0.0)
    return rec


def batchable(common: dict[str, Any]) -> bool:
    """Whether the cells can run as one batch (compiled, closed-form law, RK4, no law options)."""
    from ..kernels.run import CLOSED_FORM_LAWS

    cfg = common["config"]
    return bool(common.get("compiled")) and cfg.formulation.law in CLOSED_FORM_LAWS \
        and cfg.integrator == "rk4" and not cfg.law_options


def run_batch(common: dict[str, Any], cells: list[tuple[float, float]]) -> list[dict[str, Any]]:
    """The records of several cells of a closed-form formulation, computed as one batch
    (:func:`wdcmm_qp.batch.simulate_batch`); same records as :func:`run_cell`."""
    from ..batch import simulate_batch

    t0 = time.perf_counter()
    try:
        with np.errstate(all="ignore"):
            cfg = common["config"]
            results = simulate_batch(cfg.robot, cfg.formulation, cfg.task, cells, dt=cfg.dt)
    except Exception:  # noqa: BLE001 - bad input, a bug, a broken worker: each cell's own record says which
        return [run_cell(common, nu, eta) for nu, eta in cells]
    per_cell = (time.perf_counter() - t0) / max(1, len(cells))
    return [run_cell(common, nu, eta, result=r, wall_s=per_cell) for (nu, eta), r in zip(cells, results, strict=True)]
