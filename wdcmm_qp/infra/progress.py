"""Progress of a batch of jobs on a pool: a tqdm bar on stderr, the results in submission order.

The bar is drawn (at 0 / total) before the first job is submitted, so a command shows it at once,
and moves as each job finishes, whichever finishes first. It is on unless ``enabled=False`` (the
commands' ``--no-progress``), on a terminal or not, like the sweep's and the suite's bars.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future
from typing import Any, TypeVar

R = TypeVar("R")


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


__all__ = ["run_with_progress"]
