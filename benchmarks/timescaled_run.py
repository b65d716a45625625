"""The 30 s circle of the time-scaled QP formulations, compiled (the default) and in Python.

Target: ``wdcmm_qp_timescaled_limits`` (and ``scheme1_qp_timescaled_limits``) on the paper's 30 s
circle, no flags, warm kernel cache: <= 1 s wall. Prints, per formulation, the compiled run's wall
and CPU time (``time.process_time``: this process) over ``--repeats`` runs (median and best), the
steps it took (a lagging run goes on past 30 s until the path is done), the stages handed back to
Python, and once the Python loop's wall time (``--python``); then the cold compile of the kernel
(generate + compile into a fresh cache directory; wall, and the CPU of this process and of the
compiler it ran). Machine facts (CPU, cores, load average) first: on a shared machine read the CPU
times beside the wall times.

Run: python benchmarks/timescaled_run.py [--repeats 5] [--python] [--no-cold]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import tempfile
import time

import numpy as np

import wdcmm_qp as w
from wdcmm_qp.kernels.closed_form import structure
from wdcmm_qp.kernels.ts_kernel import ts_kernel
from wdcmm_qp.laws import make_law

FORMULATIONS = ("wdcmm_qp_timescaled_limits", "scheme1_qp_timescaled_limits")
TARGET_S = 1.0


def _load() -> str:
    return "load average " + " / ".join(f"{v:.2f}" for v in os.getloadavg())


def timed_runs(robot: w.Robot, kin: object, name: str, repeats: int) -> None:
    task = w.CircleTask()
    w.simulate(robot, name, w.CircleTask(duration=0.1), kinematics=kin)  # the kernel loaded once
    walls, cpus = [], []
    res = None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        res = w.simulate(robot, name, task, kinematics=kin)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    assert res is not None
    k = res.params["kernel"]
    wall, cpu = float(np.median(walls)), float(np.median(cpus))
    print(f"| {name} | {wall:.3f} (best {min(walls):.3f}) | {cpu:.3f} (best {min(cpus):.3f}) | {len(res.t)} | "
          f"{k.get('python_steps')} | {'met' if wall <= TARGET_S else 'not met'} (CPU: "
          f"{'met' if cpu <= TARGET_S else 'not met'}) | {_load()} |")


def python_run(robot: w.Robot, kin: object, name: str) -> None:
    t0, c0 = time.perf_counter(), time.process_time()
    res = w.simulate(robot, name, w.CircleTask(), kinematics=kin, compiled=False)
    print(f"| {name} (compiled=False) | {time.perf_counter() - t0:.2f} | {time.process_time() - c0:.2f} | "
          f"{len(res.t)} | | | {_load()} |")


def cold_compile(robot: w.Robot) -> None:
    form = w.load_formulation(FORMULATIONS[0])
    law = make_law(form, robot.n_q, robot=robot)
    with tempfile.TemporaryDirectory() as d:
        ch0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0, c0 = time.perf_counter(), time.process_time()
        k = ts_kernel(robot, structure(form, robot.n_q)[0], law.backend.settings, cache=d)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        ch1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    assert k is not None and k.compiled and not k.cached
    cc = (ch1.ru_utime - ch0.ru_utime) + (ch1.ru_stime - ch0.ru_stime)
    print(f"\ncold compile of {k.name} (both formulations share it): {wall:.1f} s wall, {cpu:.1f} s CPU here "
          f"+ {cc:.1f} s CPU in the compiler; target <= 10 s; {_load()}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--python", action="store_true", help="also time the Python loop once (tens of seconds)")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold compile")
    args = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, {_load()}\n")
    robot = w.load_robot("wmsdm")
    kin = w.Kinematics(robot)
    print("| formulation (30 s circle) | wall [s] median | CPU [s] median | steps | stages in Python | <= 1 s | load |")
    print("|---|---|---|---|---|---|---|")
    for name in FORMULATIONS:
        timed_runs(robot, kin, name, args.repeats)
    if args.python:
        for name in FORMULATIONS:
            python_run(robot, kin, name)
    if not args.no_cold:
        cold_compile(robot)


if __name__ == "__main__":
    main()
