"""Where the cells run: in this process, on a local process pool, or on a dask cluster; the progress bar.

Each executor calls ``on_result(cell, record)`` in this process as each cell finishes, so the
caller writes the files; workers only compute. :func:`run_jobs` is the executor itself, for any
list of picklable jobs (the trajectory suite runs its cells on it too).
"""

from __future__ import annotations

import math
import os
import re
import socket
import sys
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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


Job = tuple[str, Callable[..., Any], tuple[Any, ...]]
"""One unit of work: ``(name, function, arguments)``; ``function(*arguments)`` runs on a worker."""
OnDone = Callable[[str, Any], None]


def run_jobs(jobs: list[Job], on_done: OnDone, *, workers: int = 1, client: Any = None,
             prefix: str = "wdcmm-sweep") -> None:
    """Run ``jobs`` in this process (``workers == 1``), on a local pool of ``workers`` processes, or on
    a dask ``client``; ``on_done(name, value)`` is called in this process as each job finishes.

    Functions and arguments must be picklable (:mod:`wdcmm_qp.infra.parallel`). Used by the sweep
    and by the trajectory suite (:mod:`wdcmm_qp.suite`).

    Raises:
        SimulationError: a worker process died, or a dask task did not return; the jobs finished
            before are handed to ``on_done`` already.
    """
    if client is not None:
        _dask_jobs(jobs, on_done, client, prefix)
    elif workers <= 1 or len(jobs) <= 1:
        for name, fn, args in jobs:
            on_done(name, fn(*args))
    else:
        _pool_jobs(jobs, on_done, min(workers, len(jobs)))


def _pool_jobs(jobs: list[Job], on_done: OnDone, workers: int) -> None:
    from concurrent.futures import Future, as_completed
    from concurrent.futures.process import BrokenProcessPool

    pool = process_pool(workers)
    try:
        futs: dict[Future[Any], str] = {pool.submit(fn, *args): name for name, fn, args in jobs}
        for fut in as_completed(futs):
            try:
                value = fut.result()
            except BrokenProcessPool as exc:
                raise SimulationError(f"a worker process of the pool died ({exc}); the finished cells are "
                                      f"saved, run the same command again to resume; {MAIN_GUARD_HINT}") from exc
            on_done(futs[fut], value)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _dask_jobs(jobs: list[Job], on_done: OnDone, client: Any, prefix: str) -> None:
    from dask.distributed import as_completed

    tag = uuid.uuid4().hex[:8]
    futs = {client.submit(fn, *args, key=f"{prefix}-{tag}-{name}", pure=False): name for name, fn, args in jobs}
    pending = set(futs)
    try:
        for fut in as_completed(list(futs)):
            pending.discard(fut)
            try:
                value = fut.result()
            except Exception as exc:  # noqa: BLE001 - a worker died / the cluster went away
                raise SimulationError(f"dask task for cell {futs[fut]} did not return ({type(exc).__name__}: "
                                      f"{exc}); the finished cells are saved, run the same command again to "
                                      "resume") from exc
            on_done(futs[fut], value)
    finally:
        if pending:
            try:
                client.cancel(list(pending))
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass


def _cell_jobs(spec: SweepSpec, todo: list[Cell], n_batches: int,
               compiled: bool) -> tuple[list[Job], dict[str, list[Cell]]]:
    """The jobs of a sweep's cells (batches of compiled closed-form cells, else one per cell)."""
    common = _common(spec, compiled)
    if batchable(common):
        groups = _batches(todo, n_batches)
        cells = {g[0].key: g for g in groups}
        return [(g[0].key, run_batch, (common, [(c.nu, c.eta) for c in g])) for g in groups], cells
    return [(c.key, run_cell, (common, c.nu, c.eta)) for c in todo], {c.key: [c] for c in todo}


def _run_cells(spec: SweepSpec, todo: list[Cell], on_result: OnResult, n_batches: int, compiled: bool,
               **where: Any) -> None:
    jobs, cells = _cell_jobs(spec, todo, n_batches, compiled)

    def done(name: str, value: Any) -> None:
        group = cells[name]
        for c, rec in zip(group, value if isinstance(value, list) else [value], strict=True):
            on_result(c, rec)

    run_jobs(jobs, done, **where)


def run_serial(spec: SweepSpec, todo: list[Cell], on_result: OnResult, *, compiled: bool = False) -> None:
    _run_cells(spec, todo, on_result, BATCHES_PER_WORKER, compiled, workers=1)


def run_pool(spec: SweepSpec, todo: list[Cell], workers: int,
             on_result: OnResult, *, compiled: bool = False) -> None:
    if batchable(_common(spec, compiled)):
        _warm_kernel(_common(spec, compiled))
    _run_cells(spec, todo, on_result, workers * BATCHES_PER_WORKER, compiled, workers=workers)


def check_executor_args(workers: int | None, scheduler: Any, dask: str | None, client: Any,
                        connect_timeout: float) -> None:
    """Raise ConfigError unless the executor arguments of a sweep or suite run are valid: at most
    one of scheduler, dask and client; dask ``"local"``; workers an integer >= 1; a positive,
    finite connect_timeout [s]."""
    if sum(x is not None for x in (scheduler, dask, client)) > 1:
        raise ConfigError("give at most one of scheduler, dask and client", name="scheduler", value=scheduler)
    if dask is not None and dask != "local":
        raise ConfigError(f"dask must be 'local' (or give a scheduler address), got {dask!r}", name="dask",
                          value=dask)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}", name="workers", value=workers)
    if isinstance(connect_timeout, bool) or not isinstance(connect_timeout, (int, float)) \
            or not math.isfinite(connect_timeout) or connect_timeout <= 0:
        raise ConfigError(f"connect_timeout must be a positive number of seconds, got {connect_timeout!r}",
                          name="connect_timeout", value=connect_timeout)


def check_scheduler(scheduler: Any, timeout: float) -> None:
    """Raise ConfigError unless ``scheduler`` is an address string that answers within ``timeout`` [s]."""
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise ConfigError(f"scheduler must be an address like tcp://host:8786, got {scheduler!r}",
                          name="scheduler", value=scheduler)
    check_reachable(scheduler, timeout)


def check_reachable(address: str, timeout: float) -> None:
    """Fail fast (within ``timeout``) if a tcp:// scheduler address does not accept connections, or accepts
    and sends no handshake (dask's client would wait for one for ever)."""
    m = re.match(r"^(?:tcp://)?(\[[^\]]+\]|[^:/\[\]]+):(\d+)/?$", address.strip())
    if not m:  # refused before anything is written (tls:// etc. need options the commands do not take)
        raise ConfigError(f"dask scheduler address {address!r} is not tcp://HOST:PORT or HOST:PORT",
                          name="scheduler", value=address)
    host = m.group(1).strip("[]")
    port = int(m.group(2))
    if not 0 < port < 65536:
        raise ConfigError(f"dask scheduler address {address!r}: port {port} is not in 1..65535", name="scheduler",
                          value=address)
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            greeting = sock.recv(1)  # a dask scheduler sends its handshake at once; dask's own wait has no end
    except TimeoutError:
        greeting = None
    except (OSError, ValueError, UnicodeError) as exc:
        raise ConfigError(f"dask scheduler {address!r} does not answer ({exc}); is it running, and is the "
                          "address host:port right?", name="scheduler", value=address) from None
    if not greeting:
        why = "sends nothing" if greeting is None else "closes the connection"
        raise ConfigError(f"{address!r} accepts a connection but {why} within {timeout:g} s: it is no dask "
                          "scheduler (check the address and port)", name="scheduler", value=address)


@contextmanager
def dask_client(client: Any, scheduler: str | None, dask: str | None, *, workers: int | None,
                connect_timeout: float) -> Iterator[Any]:
    """The dask client a run uses: ``client`` as given; else, where a scheduler or a local dask
    cluster is asked for, a connection made on entry (:func:`connect_dask`, so a scheduler that does
    not answer is refused before the caller creates anything) and closed on exit; else None.

    Raises:
        ConfigError: as :func:`connect_dask`.
    """
    close: Callable[[], None] | None = None
    if client is None and (scheduler is not None or dask is not None):
        client, close = connect_dask(scheduler, local_workers=workers, connect_timeout=connect_timeout)
    try:
        yield client
    finally:
        if close is not None:
            close()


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
        check_scheduler(scheduler, connect_timeout)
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
    """One dask task per cell (no batches: the cluster balances them)."""
    def done(name: str, rec: Any) -> None:
        on_result(by_key[name], rec)

    by_key = {c.key: c for c in todo}
    run_jobs([(c.key, run_cell, (_common(spec, compiled), c.nu, c.eta)) for c in todo], done, client=client)


class Progress:
    """tqdm bar on stderr: cells done / total, failed, time left."""

    def __init__(self, total: int, done: int, failed: int, enabled: bool, *, desc: str = "sweep") -> None:
        from tqdm import tqdm

        self.failed = failed
        self.bar = tqdm(total=total, initial=done, desc=desc, unit="cell", file=sys.stderr,
                        disable=not enabled, dynamic_ncols=True, smoothing=0.1)
        self.bar.set_postfix(failed=failed, refresh=False)

    def update(self, ok: bool) -> None:
        if not ok:
            self.failed += 1
            self.bar.set_postfix(failed=self.failed, refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()
