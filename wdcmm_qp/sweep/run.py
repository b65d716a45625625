"""Run or resume a sweep: :func:`run_sweep` (what ``wdcmm-qp sweep`` calls)."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..budget import MAX_CELLS, MAX_STEPS
from ..config import refuse_with
from ..formulation import Formulation
from ..infra.files import atomic_write_text, check_out_dir
from ..infra.lock import OutputLock
from ..robot import Robot
from ..run_engines import default_compiled
from ..trajectories import Trajectory
from .executors import (
    Progress,
    check_executor_args,
    check_scheduler,
    connect_dask,
    dask_client,
    run_dask,
    run_pool,
    run_serial,
)
from .grid import DEFAULT_ETA, DEFAULT_NU
from .heatmaps import plot_heatmaps
from .spec import Cell, SweepSpec, make_spec
from .store import SweepStore
from .summary import summarize
from .table import SweepTable


def run_sweep(
    task: str | Trajectory | SweepSpec = "circle",
    formulation: str | Path | Formulation = "wdcmm",
    nu: str | Sequence[float] = DEFAULT_NU,
    eta: str | Sequence[float] = DEFAULT_ETA,
    *,
    solver: str | None = None,
    out: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    dask: str | None = None,
    client: Any = None,
    overwrite: bool = False,
    retry_failed: bool = False,
    dt: float = 0.01,
    task_params: dict[str, Any] | None = None,
    robot: str | Path | Robot = "wmsdm",
    integrator: str = "rk4",
    params: dict[str, Any] | None = None,
    progress: bool = True,
    plots: bool = True,
    connect_timeout: float = 5.0,
    log: Callable[[str], None] | None = None,
    max_cells: int | None = MAX_CELLS,
    max_steps: int | None = MAX_STEPS,
    compiled: bool | None = None,
) -> SweepTable:
    """Run (or resume) a nu x eta sweep; see the module docstring.

    Args:
        task: a trajectory name (``"circle"``, ``"v"``, ...), a Trajectory, or a whole
            :class:`~wdcmm_qp.sweep.spec.SweepSpec` from :func:`make_spec` (then ``formulation``,
            ``nu``, ``eta``, ``solver``, ``dt``, ``task_params``, ``robot``, ``integrator`` and
            ``params`` keep their defaults).
        formulation: shipped name, TOML path or :class:`~wdcmm_qp.formulation.Formulation`.
        nu, eta: grids (:func:`parse_values` text or a sequence of numbers).
        solver: QP solver, passed as ``law_options={"solver": solver}`` (QP formulations only).
        out: output directory (cells, manifest, table, heatmaps, summary); ``None``: nothing is
            written and nothing can be resumed.
        workers: local pool size (default ``os.cpu_count()``; 1 runs in this process), or the
            LocalCluster's worker count with ``dask="local"``.
        scheduler: address of a running dask scheduler (``tcp://host:8786``).
        dask: ``"local"`` to start a dask LocalCluster on this machine.
        client: an existing ``dask.distributed.Client`` to use (not closed afterwards).
        overwrite: replace a different sweep found in ``out``.
        retry_failed: recompute failed cells found in ``out`` (by default they are kept).
        dt: time step [s]. task_params: overrides of the task's parameters (``{"duration": 3}``).
        robot: shipped robot name, TOML/URDF path or :class:`~wdcmm_qp.robot.Robot`.
        integrator: ``rk4`` or a scipy method. params: fixed formulation overrides (``lambda_p``, ``Lambda``).
        progress: show the progress bar (stderr). plots: write the heatmaps.
        connect_timeout: seconds to wait for a dask scheduler before giving up.
        log: where one-line status messages go (default: stderr if ``progress``, else nowhere).
        max_cells: refuse a sweep of more cells than this; max_steps: a cell's run of more steps
            (``None``: no cap; :mod:`wdcmm_qp.budget`).
        compiled: run the cells with generated C (``simulate(..., compiled=True)``; None, the
            default: True unless ``$WDCMM_QP_COMPILED`` is ``0``); cells of a closed-form
            formulation then run as batches (:mod:`wdcmm_qp.batch`). Same table (timing columns
            aside).

    Returns:
        The :class:`SweepTable` (also written to ``out``).

    Raises:
        ConfigError: bad input (before anything is written), a foreign sweep in ``out``, or a
            scheduler that does not answer.
        OutputError: ``out`` cannot be written, is in use by another process (locked), or holds
            a file at an output path that wdcmm-qp did not write.
        SimulationError: the executor broke down (a worker process died); finished cells are kept.
    """
    if log is None:
        def log(msg: str) -> None:
            if progress:
                print(msg, file=sys.stderr)
    check_executor_args(workers, scheduler, dask, client, connect_timeout)
    compiled = default_compiled(compiled)
    if isinstance(task, SweepSpec):
        refuse_with("SweepSpec", formulation=(formulation, "wdcmm"), nu=(nu, DEFAULT_NU), eta=(eta, DEFAULT_ETA),
                    solver=(solver, None), dt=(dt, 0.01), task_params=(task_params, None), robot=(robot, "wmsdm"),
                    integrator=(integrator, "rk4"), params=(params, None), max_cells=(max_cells, MAX_CELLS),
                    max_steps=(max_steps, MAX_STEPS))
        spec = task
    else:
        spec = make_spec(task, formulation, nu, eta, solver=solver, dt=dt, task_params=task_params, robot=robot,
                         integrator=integrator, params=params, max_cells=max_cells, max_steps=max_steps)
    if scheduler is not None:  # fail fast, before anything is written
        check_scheduler(scheduler, connect_timeout)
    if out is None:
        return _run(spec, None, None, workers, scheduler, dask, client, retry_failed, progress, plots,
                    connect_timeout, log, compiled)
    check_out_dir(out)
    # the connection is made before --out is: a scheduler that does not answer creates nothing
    with dask_client(client, scheduler, dask, workers=workers, connect_timeout=connect_timeout) as client, \
            OutputLock(out, command="wdcmm-qp sweep"):
        store = SweepStore(out, spec, overwrite=overwrite, log=log)
        return _run(spec, out, store, workers, scheduler, dask, client, retry_failed, progress, plots,
                    connect_timeout, log, compiled)


def _run(spec: SweepSpec, out: str | Path | None, store: SweepStore | None, workers: int | None,
         scheduler: str | None, dask: str | None, client: Any, retry_failed: bool, progress: bool, plots: bool,
         connect_timeout: float, log: Callable[[str], None], compiled: bool) -> SweepTable:
    """The sweep of a validated ``spec`` (``out`` locked by the caller)."""
    records: dict[str, dict[str, Any]] = store.load(retry_failed=retry_failed) if store else {}
    cells = spec.cells
    todo = [c for c in cells if c.key not in records]
    n_failed0 = sum(1 for r in records.values() if r.get("status") != "ok")

    close: Callable[[], None] | None = None
    use_dask = client is not None or scheduler is not None or dask is not None
    if todo and use_dask and client is None:
        client, close = connect_dask(scheduler, local_workers=workers, connect_timeout=connect_timeout)
    n_workers = workers or os.cpu_count() or 1
    where = (f"dask scheduler {scheduler}" if scheduler else "a dask LocalCluster" if dask else
             "a dask client" if use_dask else "this process" if n_workers == 1 or len(todo) == 1 else
             f"a local pool of {min(n_workers, len(todo))} processes")
    resumed = f", {len(records)} already done in {out}" if records else ""
    log(f"sweep: {len(cells)} cells ({len(spec.nu)} nu x {len(spec.eta)} eta) on the {spec.config.task.name} task"
        f"{resumed}; " + (f"computing {len(todo)} on {where}" if todo else "nothing left to compute"))

    bar = Progress(len(cells), len(records), n_failed0, progress)
    t0 = time.perf_counter()

    def on_result(c: Cell, rec: dict[str, Any]) -> None:
        if store is not None:
            store.write(c, rec)
        records[c.key] = rec
        bar.update(rec.get("status") == "ok")

    try:
        if not todo:
            pass
        elif use_dask:
            run_dask(spec, todo, client, on_result, compiled=compiled)
        elif n_workers == 1 or len(todo) == 1:
            run_serial(spec, todo, on_result, compiled=compiled)
        else:
            run_pool(spec, todo, min(n_workers, len(todo)), on_result, compiled=compiled)
    finally:
        bar.close()
        if close is not None:
            close()
    elapsed = time.perf_counter() - t0
    table = SweepTable.from_records(spec, records)
    if store is not None:
        out_p = Path(out)  # type: ignore[arg-type]
        table.to_csv(out_p / "table.csv")
        table.to_json(out_p / "table.json")
        if plots:
            plot_heatmaps(table, out_p)
        atomic_write_text(out_p / "summary.md", summarize(table, spec, elapsed_s=elapsed, computed=len(todo),
                                                      workers=where))
    n_bad = len(table.failed)
    log(f"sweep: done, {len(table)} cells, {n_bad} failed" + (f"; wrote {out}" if out is not None else ""))
    return table
