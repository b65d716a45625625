"""Where the cells run: in this process, on a local process pool, or on a dask cluster; the progress bar.

Each executor calls ``on_result(cell, record)`` in this process as each cell finishes, so the
caller writes the files; workers only compute.
"""

from __future__ import annotations

import os
import re
import socket
import sys
import uuid
from collections.abc import Callable
from typing import Any

from ..errors import ConfigError, SimulationError
from ..infra.parallel import MAIN_GUARD_HINT, process_pool
from .spec import Cell, SweepSpec
from .worker import batchable, run_batch, run_cell

OnResult = Callable[[Cell, dict[str, Any]], None]
#: Batches per pool worker for compiled closed-form cells (several, for the progress bar and balance).
BATCHES_PER_WORKER = 4


def _common(spec: SweepSpec, compiled: bool = False) -> dict[str, Any]:
    """What every cell's worker gets: the sweep's run configuration and simulate's ``compiled``."""
    return {"config": spec.config, "compiled": compiled}


def _batches(todo: list[Cell], n: int) -> list[list[Cell]]:
    size = max(1, -(-len(todo) // n))
    return [todo[i:i + size] for i in range(0, len(todo), size)]


def _warm_kernel(common: dict[str, Any]) -> None:
    """Build the compiled kernel once here, so the workers load it from the cache."""
    from ..kernels.closed_form import structure
    from ..kernels.functions import rk4_kernel

    cfg = common["config"]
    rk4_kernel(cfg.robot, structure(cfg.formulation, cfg.robot.n_q)[0])


def run_serial(spec: SweepSpec, todo: list[Cell], on_result: OnResult, *, compiled: bool = False) -> None:
    common = _common(spec, compiled)
    if batchable(common):
        for cells in _batches(todo, BATCHES_PER_WORKER):
            for c, rec in zip(cells, run_batch(common, [(c.nu, c.eta) for c in cells]), strict=True):
                on_result(c, rec)
        return
    for c in todo:
        on_result(c, run_cell(common, c.nu, c.eta))


def run_pool(spec: SweepSpec, todo: list[Cell], workers: int,
             on_result: OnResult, *, compiled: bool = False) -> None:
    from concurrent.futures import Future, as_completed
    from concurrent.futures.process import BrokenProcessPool

    common = _common(spec, compiled)
    batch = batchable(common)
    if batch:
        _warm_kernel(common)
    pool = process_pool(workers)
    futs: dict[Future[Any], list[Cell]]
    try:
        if batch:
            futs = {pool.submit(run_batch, common, [(c.nu, c.eta) for c in cells]): cells
                    for cells in _batches(todo, workers * BATCHES_PER_WORKER)}
        else:
            futs = {pool.submit(run_cell, common, c.nu, c.eta): [c] for c in todo}
        for fut in as_completed(futs):
            try:
                recs = fut.result()
            except BrokenProcessPool as exc:
                raise SimulationError(f"a worker process of the pool died ({exc}); the finished cells are "
                                      f"saved, run the same command again to resume; {MAIN_GUARD_HINT}") from exc
            for c, rec in zip(futs[fut], recs if batch else [recs], strict=True):
                on_result(c, rec)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def check_reachable(address: str, timeout: float) -> None:
    """Fail fast (within ``timeout``) if a tcp:// scheduler address does not accept connections."""
    m = re.match(r"^(?:tcp://)?(\[[^\]]+\]|[^:/\[\]]+):(\d+)/?$", address.strip())
    if not m:
        return  # another protocol (tls://, inproc://, ucx://): let dask handle it
    host = m.group(1).strip("[]")
    port = int(m.group(2))
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        raise ConfigError(f"dask scheduler {address!r} does not answer ({exc}); is it running, and is the "
                          "address host:port right?", name="scheduler", value=address) from None


def connect_dask(scheduler: str | None = None, *, local_workers: int | None = None,
                 connect_timeout: float = 5.0) -> tuple[Any, Callable[[], None]]:
    """A ``dask.distributed.Client`` (to ``scheduler``, or a new LocalCluster) and a function closing what was opened.

    Raises:
        ConfigError: dask is not installed, the address is malformed, or the scheduler does not
            answer within ``connect_timeout`` seconds.
    """
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:
        raise ConfigError("running a sweep on dask needs dask.distributed: pip install 'wdcmm-qp[dask]'",
                          name="scheduler", value=scheduler) from exc
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise ConfigError(f"scheduler must be an address like tcp://host:8786, got {scheduler!r}",
                              name="scheduler", value=scheduler)
        check_reachable(scheduler, connect_timeout)
        try:
            client = Client(scheduler, timeout=connect_timeout)
        except ValueError as exc:
            raise ConfigError(f"bad dask scheduler address {scheduler!r}: {exc}", name="scheduler",
                              value=scheduler) from None
        except Exception as exc:  # noqa: BLE001 - OSError/TimeoutError, or garbage from a non-dask peer
            raise ConfigError(f"could not connect to the dask scheduler {scheduler!r} within {connect_timeout:g} s "
                              f"({type(exc).__name__}: {exc})", name="scheduler", value=scheduler) from None
        return client, client.close
    n = local_workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    client = Client(cluster)

    def close() -> None:
        client.close()
        cluster.close()

    return client, close


def run_dask(spec: SweepSpec, todo: list[Cell], client: Any,
             on_result: OnResult, *, compiled: bool = False) -> None:
    from dask.distributed import as_completed

    common = _common(spec, compiled)
    tag = uuid.uuid4().hex[:8]
    futs = {client.submit(run_cell, common, c.nu, c.eta, key=f"wdcmm-sweep-{tag}-{c.key}", pure=False): c
            for c in todo}
    pending = set(futs)
    try:
        for fut in as_completed(list(futs)):
            pending.discard(fut)
            try:
                rec = fut.result()
            except Exception as exc:  # noqa: BLE001 - a worker died / the cluster went away
                raise SimulationError(f"dask task for cell {futs[fut].key} did not return ({type(exc).__name__}: "
                                      f"{exc}); the finished cells are saved, run the same command again to "
                                      "resume") from exc
            on_result(futs[fut], rec)
    finally:
        if pending:
            try:
                client.cancel(list(pending))
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass


class Progress:
    """tqdm bar on stderr: cells done / total, failed, time left."""

    def __init__(self, total: int, done: int, failed: int, enabled: bool) -> None:
        from tqdm import tqdm

        self.failed = failed
        self.bar = tqdm(total=total, initial=done, desc="sweep", unit="cell", file=sys.stderr,
                        disable=not enabled, dynamic_ncols=True, smoothing=0.1)
        self.bar.set_postfix(failed=failed, refresh=False)

    def update(self, ok: bool) -> None:
        if not ok:
            self.failed += 1
            self.bar.set_postfix(failed=self.failed, refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()
