"""Progress bars on stderr (tqdm): over a batch of jobs on a pool, and over the simulated time of a run.

* :func:`run_with_progress`: the results in submission order; the bar is drawn (at 0 / total) before
  the first job is submitted, so a command shows it at once, and moves as each job finishes;
* :func:`simulated_time_bar`: a block in which the simulator reports each recorded instant
  (:func:`tick`), so one long run shows its simulated time [s] against its duration; the same with
  another count (:func:`ticked_bar`: the frames of a replay's video).

A bar is on unless ``enabled=False`` (the commands' ``--no-progress``), on a terminal or not, like
the sweep's and the suite's bars.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, Future
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Any, TypeVar

R = TypeVar("R")
_TICK: ContextVar[Callable[[float], None] | None] = ContextVar("wdcmm_qp_tick", default=None)


def run_with_progress(pool: Executor, fn: Callable[..., R], jobs: Sequence[tuple[Any, ...]], *, desc: str,
                      enabled: bool = True, unit: str = "run") -> list[R]:
    """``[fn(*args) for args in jobs]`` on ``pool``, with a bar of ``desc`` (the command's name).

    A job's exception is raised (by the first failed job in submission order) once every job has finished.
    """
    from tqdm import tqdm

    with tqdm(total=len(jobs), desc=desc, unit=unit, file=sys.stderr, disable=not enabled, dynamic_ncols=True,
              mininterval=0.5) as bar:
        futures: list[Future[R]] = []
        for args in jobs:
            fut = pool.submit(fn, *args)
            fut.add_done_callback(lambda _f: bar.update(1))  # an inline pool's job is done already: at once
            futures.append(fut)
        for fut in futures:
            fut.exception()  # wait for all, so the bar ends at the total before anything is raised
    return [f.result() for f in futures]


def tick(t: float) -> None:
    """Report the simulated time ``t`` [s] of the run in progress (or the count done) to the enclosing
    :func:`ticked_bar`, if any."""
    report = _TICK.get()
    if report is not None:
        report(t)


@contextmanager
def ticked_bar(total: float | None, *, desc: str, unit: str, enabled: bool = True,
               bar_format: str | None = None) -> Iterator[None]:
    """A bar that :func:`tick` moves to the value it reports (of ``total``; None: a count without a
    total), inside the block; at ``total`` when the block ends normally, where it was when it raises."""
    from tqdm import tqdm

    with tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, disable=not enabled, dynamic_ncols=True,
              mininterval=0.5, bar_format=bar_format) as bar:
        def report(value: float) -> None:
            done = value if bar.total is None else min(value, bar.total)
            if done > bar.n:
                bar.update(done - bar.n)

        token = _TICK.set(report)
        try:
            yield
            if bar.total is not None:
                report(bar.total)  # done (a compiled run reports no instant of its own)
        finally:
            _TICK.reset(token)


def simulated_time_bar(duration: float, *, desc: str, enabled: bool = True) -> Any:
    """A :func:`ticked_bar` of the simulated time [s] of the run made inside the block, out of ``duration`` [s]."""
    return ticked_bar(round(duration, 6), desc=desc, unit="s", enabled=enabled,
                      bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s simulated [{elapsed}<{remaining}]")


__all__ = ["run_with_progress", "simulated_time_bar", "tick", "ticked_bar"]
