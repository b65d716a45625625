"""JobQueue: jobs go out by rank as workers free up, bound jobs only to their worker; the same
results inline and in worker processes."""

from __future__ import annotations

import os

import pytest

from wdcmm_qp.infra.jobs import JobQueue
from wdcmm_qp.infra.parallel import InlineExecutor, worker_processes


def _pid_and(x: int) -> tuple[int, int]:
    return os.getpid(), x * x


def _fail(x: int) -> None:
    raise ValueError(f"bad {x}")


def _drain(queue: JobQueue) -> list[tuple[str, object]]:
    out = []
    while queue:
        out += [(tag, fut.result()) for tag, fut in queue.done()]
    return out


def test_inline_runs_by_rank_then_order_added() -> None:
    q = JobQueue([InlineExecutor()])
    for tag, rank in (("c", 2), ("a", 0), ("d", 2), ("b", 1)):
        q.add(rank, tag, _pid_and, 3)
    order = [tag for tag, _ in _drain(q)]
    assert order == ["a", "b", "c", "d"]


def test_a_job_added_later_overtakes_the_waiting_ones() -> None:
    q = JobQueue([InlineExecutor()])
    q.add(5, "slow-1", _pid_and, 1)
    q.add(5, "slow-2", _pid_and, 2)
    first = q.done()
    assert [t for t, _ in first] == ["slow-1"]
    q.add(0, "urgent", _pid_and, 3)
    assert [t for t, _ in _drain(q)] == ["urgent", "slow-2"]


def test_workers_bound_jobs_and_errors() -> None:
    workers = worker_processes(2)
    try:
        q = JobQueue(workers)
        for i in range(6):
            q.add(0, ("bound", i), _pid_and, i, worker=1)
        for i in range(4):
            q.add(1, ("free", i), _pid_and, i)
        q.add(2, ("fail", 0), _fail, 7)
        res, errors = {}, []
        while q:
            for tag, fut in q.done():
                if tag[0] == "fail":
                    with pytest.raises(ValueError, match="bad 7"):
                        fut.result()
                    errors.append(tag)
                else:
                    res[tag] = fut.result()
    finally:
        for w in workers:
            w.shutdown()
    assert errors == [("fail", 0)]
    assert {v[1] for k, v in res.items() if k[0] == "bound"} == {i * i for i in range(6)}
    bound_pids = {v[0] for k, v in res.items() if k[0] == "bound"}
    assert len(bound_pids) == 1 and os.getpid() not in bound_pids  # all on one worker process
    assert {v[0] for v in res.values()} - bound_pids  # the free jobs used the other worker too


def test_one_worker_is_inline_and_binding_wraps() -> None:
    (w,) = worker_processes(1)
    assert isinstance(w, InlineExecutor)
    q = JobQueue([w])
    q.add(0, "x", _pid_and, 4, worker=1)  # worker 1 of one: the only one
    assert _drain(q) == [("x", (os.getpid(), 16))]
