"""Worker processes: one start method for every pool and isolated process the package starts.

The start method is ``forkserver`` (``spawn`` where the platform has no forkserver, i.e. Windows).
Why:

* not ``fork``: the calling process may hold threads (BLAS pools, a tqdm monitor, a dask client,
  a test runner), and forking a threaded process can deadlock a child on a lock held by a thread
  that does not exist there (Python 3.12 warns about it; 3.14 no longer forks by default);
* not plain ``spawn``: every worker would import numpy, scipy, CasADi and the solvers again
  (~1 s each). The fork server is a fresh single-threaded process that imports :data:`PRELOAD`
  once; each worker is forked from it, so it starts fast and safe;
* the cost is the same as spawn's: what a worker runs and gets (functions, arguments) must be
  picklable and importable, so jobs are module-level functions and each worker builds its own
  CasADi :class:`~wdcmm_qp.kinematics.Kinematics` (CasADi functions do not pickle); and a script
  that starts workers must do so under ``if __name__ == "__main__":``, because each worker
  imports the script's module (:data:`MAIN_GUARD_HINT`).

:func:`process_pool` gives a :class:`concurrent.futures.ProcessPoolExecutor` on this context, or,
for one worker, an :class:`InlineExecutor` that runs each job at once in the calling process;
:func:`worker_processes` one such pool of one process per worker. :func:`start_workers` starts
the fork server ahead of the first pool.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from multiprocessing.context import BaseContext
from typing import Any

START_METHOD = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
"""The start method of every worker process."""

PRELOAD = ("numpy", "scipy.linalg", "casadi", "qpsolvers", "wdcmm_qp.simulator", "wdcmm_qp.qp.backends")
"""Modules the fork server imports once, before it forks the workers (a missing one is skipped)."""

MAIN_GUARD_HINT = ('a script that starts worker processes must start them under `if __name__ == "__main__":` '
                   "(each worker imports the script)")
"""Appended to the message of a pool whose workers died: the most common cause."""

_CTX: BaseContext | None = None


def mp_context(preload: tuple[str, ...] = (), *, common: bool = True) -> BaseContext:
    """The multiprocessing context of :data:`START_METHOD` (fork server preloaded with :data:`PRELOAD`).

    ``preload``: more modules for the fork server to import, if it has not started yet (a started
    server keeps what it has; a worker imports whatever else it needs itself). ``common=False``:
    ``preload`` only, without :data:`PRELOAD` (workers that need less start sooner).
    """
    global _CTX
    if _CTX is None:
        _CTX = multiprocessing.get_context(START_METHOD)
    if START_METHOD == "forkserver" and not _server_started():
        base = PRELOAD if common else ()
        _CTX.set_forkserver_preload([*base, *(m for m in preload if m not in base)])  # type: ignore[attr-defined]
    return _CTX


def _server_started() -> bool:
    from multiprocessing import forkserver

    return getattr(forkserver._forkserver, "_forkserver_pid", None) is not None


def start_workers(workers: int, preload: tuple[str, ...] = (), *, common: bool = True) -> None:
    """Start the fork server now (it imports its modules while the caller goes on), if ``workers > 1``.

    The first pool's workers are then forked from a server that is already (being) prepared, instead
    of the pool's first job waiting for its imports. ``preload``, ``common``: see :func:`mp_context`.
    """
    if workers > 1 and START_METHOD == "forkserver":
        from multiprocessing import forkserver

        mp_context(preload, common=common)
        forkserver.ensure_running()


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the platform reports it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class InlineExecutor(Executor):
    """Runs each submitted job at once in this process; the interface of a process pool.

    An exception raised by the job is kept in its future (``future.result()`` raises it), as a pool
    would do.
    """

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed over to .result(), like a pool would
            f.set_exception(exc)
        return f


def process_pool(workers: int, preload: tuple[str, ...] = ()) -> Executor:
    """A pool of ``workers`` processes on :func:`mp_context` (``preload``: see there), or an
    :class:`InlineExecutor` for one.

    Use as a context manager, or call ``shutdown()``.
    """
    if workers <= 1:
        return InlineExecutor()
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp_context(preload))


def worker_processes(workers: int, preload: tuple[str, ...] = ()) -> list[Executor]:
    """``workers`` one-process pools on :func:`mp_context` (a job can be sent to a given worker;
    :class:`wdcmm_qp.infra.jobs.JobQueue`), or one :class:`InlineExecutor` for ``workers <= 1``.

    Shut each down after use.
    """
    if workers <= 1:
        return [InlineExecutor()]
    return [ProcessPoolExecutor(max_workers=1, mp_context=mp_context(preload)) for _ in range(workers)]
