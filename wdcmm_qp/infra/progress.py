"""Progress bars on stderr (tqdm): over a batch of jobs on a pool, and over the simulated time of a run.

* :func:`run_with_progress`: the results in submission order; the bar is drawn (at 0 / total) before
  the first job is submitted, so a command shows it at once, and moves as each job finishes;
* :func:`simulated_time_bar`: a block in which the simulator reports each recorded instant
  (:func:`tick`), so one long run shows its simulated time [s] against its duration.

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
    """Report the simulated time ``t`` [s] of the run in progress to the enclosing :func:`simulated_time_bar`."""
    report = _TICK.get()
    if report is not None:
        report(t)


@contextmanager
def simulated_time_bar(duration: float, *, desc: str, enabled: bool = True) -> Iterator[None]:
    """A bar of the simulated time [s] (out of ``duration`` [s]) of the run made inside the block; it ends at
    ``duration`` when the block ends normally, where the run stopped when it raises."""
    from tqdm import tqdm

    with tqdm(total=round(duration, 6), desc=desc, unit="s", file=sys.stderr, disable=not enabled,
              dynamic_ncols=True, mininterval=0.5, bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s simulated "
              "[{elapsed}<{remaining}]") as bar:
        def report(t: float) -> None:
            done = min(float(t), bar.total)
            if done > bar.n:
                bar.update(done - bar.n)

        token = _TICK.set(report)
        try:
            yield
            report(bar.total)  # done (a compiled run reports no instant of its own); a run that stops early raises
        finally:
            _TICK.reset(token)


__all__ = ["run_with_progress", "simulated_time_bar", "tick"]
