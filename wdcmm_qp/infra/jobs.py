"""Jobs handed to workers in priority order, one job per worker at a time, optionally to a given worker.

A :class:`concurrent.futures.ProcessPoolExecutor` runs its jobs first come, first served; a job
submitted later (a figure that waits for its runs) queues behind every job submitted before it.
:class:`JobQueue` keeps the jobs itself and gives the best-ranked ready one to each worker that is
free, so a job added while others wait can go first (the longest jobs first shortens the tail of
the schedule). A job can be bound to one worker: the jobs that need the same heavy imports
(a plotting library) then pay for them in one process only.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import dataclass, field
from typing import Any


@dataclass(order=True)
class _Job:
    rank: int
    seq: int
    tag: Any = field(compare=False)
    fn: Callable[..., Any] = field(compare=False)
    args: tuple[Any, ...] = field(compare=False)
    worker: int | None = field(compare=False)


class JobQueue:
    """Jobs by rank (lower first; equal ranks in the order added) on ``workers``, one job each at a time.

    Args:
        workers: one executor per worker (:func:`wdcmm_qp.infra.parallel.worker_processes`), or one
            :class:`~wdcmm_qp.infra.parallel.InlineExecutor` (a job then runs when it is submitted).
    """

    def __init__(self, workers: Sequence[Executor]) -> None:
        self._workers = list(workers)
        self._waiting: list[_Job] = []
        self._running: dict[Future, tuple[int, Any]] = {}
        self._seq = itertools.count()

    def add(self, rank: int, tag: Any, fn: Callable[..., Any], *args: Any, worker: int | None = None) -> None:
        """Queue ``fn(*args)``, on worker ``worker`` only if given (modulo the number of workers);
        ``tag`` comes back with its future."""
        w = None if worker is None else worker % len(self._workers)
        self._waiting.append(_Job(rank, next(self._seq), tag, fn, args, w))

    def __bool__(self) -> bool:
        """Whether a job waits or runs."""
        return bool(self._waiting or self._running)

    def done(self) -> list[tuple[Any, Future]]:
        """Give each free worker its best job, wait until a job ends; ``(tag, future)`` of every ended job."""
        busy = {w for w, _ in self._running.values()}
        for w, ex in enumerate(self._workers):
            if w in busy:
                continue
            fit = [j for j in self._waiting if j.worker in (None, w)]
            if fit:
                job = min(fit)
                self._waiting.remove(job)
                self._running[ex.submit(job.fn, *job.args)] = (w, job.tag)
        if not self._running:
            return []
        ended, _ = wait(self._running, return_when=FIRST_COMPLETED)
        return [(self._running.pop(f)[1], f) for f in ended]
