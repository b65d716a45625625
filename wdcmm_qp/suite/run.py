"""Run or resume a suite: :func:`run_suite` (what ``wdcmm-qp suite`` calls)."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..budget import MAX_STEPS
from ..infra.files import atomic_write_text, check_out_dir, write_json
from ..infra.lock import OutputLock
from ..sweep.executors import Progress, check_executor_args, check_scheduler, connect_dask, dask_client, run_jobs
from .figures import plot_grids
from .report import leaderboard, leaderboard_csv, report_md, results_doc
from .spec import SuiteCell, SuiteSpec, make_suite_spec
from .store import SuiteStore
from .worker import run_suite_cell


@dataclass(frozen=True)
class SuiteResult:
    """The outcome of a suite run: the spec, every cell's record by key, and the leaderboard rows."""

    spec: SuiteSpec
    records: dict[str, dict[str, Any]]
    board: list[dict[str, Any]]

    @property
    def failed(self) -> list[str]:
        """Keys of the runs that stopped early."""
        return [k for k, r in self.records.items() if r.get("status") != "ok"]


def _cost(spec: SuiteSpec, c: SuiteCell) -> float:
    """A rough cost of a cell, to start the long ones first: its steps, a QP's counted tenfold."""
    cfg = spec.configs[c.key]
    return cfg.task.duration / cfg.dt * (10.0 if "qp" in cfg.formulation.law else 1.0)


def run_suite(
    formulations: Sequence[str] | None = None,
    robots: Sequence[str] | None = None,
    *,
    trajectory_files: Sequence[str | Path] = (),
    trajectories: Sequence[str] | None = None,
    suite: str | Path | None = None,
    quick: bool = False,
    out: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    dask: str | None = None,
    client: Any = None,
    overwrite: bool = False,
    retry_failed: bool = False,
    compiled: bool = True,
    progress: bool = True,
    plots: bool = True,
    connect_timeout: float = 5.0,
    max_steps: int | None = MAX_STEPS,
    log: Callable[[str], None] | None = None,
    allow_code: bool = False,
) -> SuiteResult:
    """Run (or resume) the trajectory suite: every trajectory x formulation x robot (:mod:`wdcmm_qp.suite`).

    Args:
        formulations, robots, trajectory_files, trajectories, suite, quick, compiled, max_steps, allow_code:
            see :func:`~wdcmm_qp.suite.spec.make_suite_spec`.
        out: output directory (manifest, cells, results.json, leaderboard.csv, report.md, figure
            grids); ``None``: nothing is written and nothing can be resumed.
        workers: local pool size (default ``os.cpu_count()``; 1 runs in this process), or the
            LocalCluster's worker count with ``dask="local"``.
        scheduler, dask, client: run on a dask scheduler address, a LocalCluster (``"local"``) or
            an existing client, as :func:`wdcmm_qp.sweep.run_sweep`.
        overwrite: replace a different suite run found in ``out``. retry_failed: recompute the
            runs that stopped early. progress: the progress bar (stderr). plots: the figure grids.
        log: where one-line status messages go (default: stderr if ``progress``).

    Raises:
        ConfigError: bad input (before anything is written), a different suite run in ``out``.
        OutputError: ``out`` cannot be written or is in use by another process.
        SimulationError: the executor broke down; finished cells are kept.
    """
    if log is None:
        def log(msg: str) -> None:
            if progress:
                print(msg, file=sys.stderr)
    check_executor_args(workers, scheduler, dask, client, connect_timeout)
    spec = make_suite_spec(formulations, robots, trajectory_files=trajectory_files, trajectories=trajectories,
                           suite=suite, quick=quick, compiled=compiled, max_steps=max_steps,
                           allow_code=allow_code)
    if scheduler is not None:  # fail fast, before anything is written
        check_scheduler(scheduler, connect_timeout)
    if out is None:
        return _run(spec, None, None, workers, scheduler, dask, client, retry_failed, progress, plots,
                    connect_timeout, log)
    check_out_dir(out)
    # the connection is made before --out is: a scheduler that does not answer creates nothing
    with dask_client(client, scheduler, dask, workers=workers, connect_timeout=connect_timeout) as client, \
            OutputLock(out, command="wdcmm-qp suite"):
        store = SuiteStore(out, spec, overwrite=overwrite, log=log)
        return _run(spec, Path(out), store, workers, scheduler, dask, client, retry_failed, progress, plots,
                    connect_timeout, log)


def _run(spec: SuiteSpec, out: Path | None, store: SuiteStore | None, workers: int | None, scheduler: str | None,
         dask: str | None, client: Any, retry_failed: bool, progress: bool, plots: bool, connect_timeout: float,
         log: Callable[[str], None]) -> SuiteResult:
    records: dict[str, dict[str, Any]] = store.load(retry_failed=retry_failed) if store else {}
    cells = spec.cells
    todo = sorted((c for c in cells if c.key not in records), key=lambda c: -_cost(spec, c))
    close: Callable[[], None] | None = None
    use_dask = client is not None or scheduler is not None or dask is not None
    if todo and use_dask and client is None:
        client, close = connect_dask(scheduler, local_workers=workers, connect_timeout=connect_timeout)
    n_workers = workers or os.cpu_count() or 1
    where = (f"dask scheduler {scheduler}" if scheduler else "a dask LocalCluster" if dask else
             "a dask client" if use_dask else "this process" if n_workers == 1 or len(todo) <= 1 else
             f"a local pool of {min(n_workers, len(todo))} processes")
    resumed = f", {len(records)} already done in {out}" if records else ""
    log(f"suite: {len(cells)} runs ({len(spec.entries)} trajectories x {len(spec.formulations)} formulations x "
        f"{len(spec.robots)} robots){resumed}; " + (f"computing {len(todo)} on {where}" if todo else
                                                   "nothing left to compute"))
    bar = Progress(len(cells), len(records), sum(r.get("status") != "ok" for r in records.values()), progress,
                   desc="suite")
    by_key = {c.key: c for c in todo}

    def done(key: str, rec: dict[str, Any]) -> None:
        if store is not None:
            store.write(by_key[key], rec)
        records[key] = rec
        bar.update(rec.get("status") == "ok")

    crit = spec.success
    jobs = [(c.key, run_suite_cell, ({"trajectory": c.trajectory, "formulation": c.formulation, "robot": c.robot},
                                     spec.configs[c.key], crit, spec.compiled)) for c in todo]
    t0 = time.perf_counter()
    try:
        run_jobs(jobs, done, workers=1 if use_dask else n_workers, client=client, prefix="wdcmm-suite")
    finally:
        bar.close()
        if close is not None:
            close()
    elapsed = time.perf_counter() - t0
    if out is not None:
        write_json(out / "results.json", results_doc(spec, records, elapsed_s=elapsed, where=where))
        atomic_write_text(out / "leaderboard.csv", leaderboard_csv(leaderboard(spec, records)))
        if plots:
            plot_grids(spec, records, out)
        atomic_write_text(out / "report.md", report_md(spec, records, elapsed_s=elapsed, computed=len(todo),
                                                       where=where, figures=plots))
    result = SuiteResult(spec, records, leaderboard(spec, records))
    n_ok = sum(bool(r.get("success")) for r in records.values())
    if spec.quick:
        log(f"suite: smoke run (--quick, every trajectory squeezed into {spec.suite.quick.duration:g} s: successes "
            f"not scored) done, {len(records) - len(result.failed)}/{len(cells)} runs completed, "
            f"{len(result.failed)} stopped early" + (f"; wrote {out}" if out is not None else ""))
    else:
        log(f"suite: done, {n_ok}/{len(cells)} successes, {len(result.failed)} stopped early"
            + (f"; wrote {out}" if out is not None else ""))
    return result
