"""``Controller.step_batch``: N control steps in one call, closed form and QP step, steps per second.

N random states (the arm anywhere in [-pi, pi], targets 5 cm away), timed as whole batch calls:
the wall time (what a caller sees; on a loaded machine it includes waiting for a core) and the
CPU time of the process (all threads). The closed form runs on 1 thread and on every core (OpenMP,
set through the OpenMP runtime the kernel is linked to); the threads that used CPU during the calls
(Linux: /proc/self/task) and CPU / wall show how many really ran. Prints steps/s for each against
the target (>= 1e6 closed-form steps/s on 2 cores), and the load average: on a machine shared with
other work the wall-time figure is what the threads got, the per-CPU-second figure what the kernel
does when it has a core.

Run: python benchmarks/batch_step.py [--n N] [--repeat R] [--threads 1,2]
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import math
import os
import time

import numpy as np

import wdcmm_qp as w

TARGET = 1e6
"""Closed-form steps per second on 2 cores."""


def _omp() -> ctypes.CDLL | None:
    """The OpenMP runtime (GNU libgomp, what ``-fopenmp`` links), or None."""
    name = ctypes.util.find_library("gomp")
    try:
        return ctypes.CDLL(name or "libgomp.so.1")
    except OSError:
        return None


def _thread_ticks() -> dict[str, int]:
    """CPU clock ticks (user + system) of each thread of this process (Linux /proc; {} elsewhere)."""
    out = {}
    try:
        for tid in os.listdir("/proc/self/task"):
            f = open(f"/proc/self/task/{tid}/stat").read().rsplit(")", 1)[1].split()
            out[tid] = int(f[11]) + int(f[12])
    except OSError:
        return {}
    return out


def _time(fn, P, R, V, m: int, repeat: int) -> tuple[float, float, int, int]:  # type: ignore[no-untyped-def]
    """Median wall [s] and CPU [s] of ``repeat`` calls on ``m`` rows, the uncertified rows, and how
    many threads of this process did a share of the work (over a quarter of the busiest thread's
    CPU time; 0: not known on this platform)."""
    walls, cpus = [], []
    bad = 0
    ticks0 = _thread_ticks()
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        _, ok = fn(P[:m], R[:m], V[:m])
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        bad = int((~ok).sum())
    ticks1 = _thread_ticks()
    used = [v - ticks0.get(k, 0) for k, v in ticks1.items()]
    ran = sum(1 for u in used if u > 0.25 * max(used, default=0))  # not an idle OpenMP thread's spin-wait
    return float(np.median(walls)), float(np.median(cpus)), bad, ran


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=100_000, help="states a batch (default 100000)")
    ap.add_argument("--repeat", type=int, default=7, help="batches timed (default 7; the median is printed)")
    ap.add_argument("--threads", default=f"1,{os.cpu_count() or 1}",
                    help="OpenMP thread counts of the closed form (default 1 and every core)")
    args = ap.parse_args()
    robot = w.load_robot()
    kin = w.Kinematics(robot)
    rng = np.random.default_rng(0)
    n = args.n
    P = np.c_[rng.normal(size=(n, 2)), rng.uniform(-math.pi, math.pi, (n, 1 + robot.n_arm))]
    R = np.array([kin.evaluate(p).position for p in P[:1000]])
    R = np.resize(R, (n, 3)) + rng.normal(scale=0.05, size=(n, 3))
    V = rng.normal(scale=0.1, size=(n, 3))
    print(f"load average {os.getloadavg()[0]:.2f} at start, {os.cpu_count()} cores, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")

    ctrl = w.Controller(robot, law="wdcmm")
    ctrl.step_batch(P[:10], R[:10], V[:10])  # build / load the batch kernel
    omp = _omp()
    threads = [int(t) for t in args.threads.split(",")]
    if omp is None:
        print("no OpenMP runtime found: the closed form runs in one thread")
        threads = [1]
    for t in threads:
        if omp is not None:
            omp.omp_set_num_threads(t)
        wall, cpu, bad, ran = _time(ctrl.step_batch, P, R, V, n, args.repeat)
        rate, per_cpu = n / wall, n / cpu
        print(f"closed form (wdcmm), {t} thread(s) asked, {ran or '?'} did work: {n} states a call; "
              f"{rate:.3g} steps/s wall ({'meets' if rate >= TARGET else 'below'} the {TARGET:.0e} target), "
              f"{per_cpu:.3g} steps per CPU-second, CPU/wall {cpu / wall:.2f}; {bad} uncertified")
    if omp is not None:
        omp.omp_set_num_threads(os.cpu_count() or 1)

    qp = w.Controller(robot, solver="daqp", limits=[w.VelocityLimit(wheel=4.0, joint=0.3)])
    m = n // 10
    qp.step_batch(P[:10], R[:10], V[:10])
    wall, cpu, bad, _ = _time(qp.step_batch, P, R, V, m, args.repeat)
    print(f"QP step (0.3 / 4 rad/s box, DAQP), 1 thread: {m} states a call; {m / wall:.3g} steps/s wall, "
          f"{m / cpu:.3g} steps per CPU-second; {bad} uncertified (stepped in numpy)")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
