"""The compiled acceleration-level runs against the Python loop, and their cold compile.

Prints Markdown tables: for each shipped acceleration-level formulation, the 30 s circle compiled
(warm kernel cache; median of ``--repeat`` runs) and in the Python loop (one run), wall and CPU
time [s], the handed-back steps, and the largest relative difference of the recorded arrays;
then the one-time build of each ``acc_rk4`` kernel into a fresh cache directory (wall, this
process's CPU and the C compiler's CPU) against the 10 s target. Machine facts and the load
average come first: on a shared machine compare the CPU columns.

Run: python benchmarks/acc_compiled.py [--quick] [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import tempfile
import time

import numpy as np

import wdcmm_qp as w
from wdcmm_qp.acc_simulation import simulate_acceleration
from wdcmm_qp.kernels.acc_kernel import acc_kernel, structure
from wdcmm_qp.kernels.acc_run import DRIVER, N_INFO

FORMS = ("acc_wdcmm", "acc_scheme1", "acc_wdcmm_qp", "acc_wdcmm_qp_limits")
ARRAYS = ("q", "pose", "qdot", "r", "w", "w_arm")
COMPILE_TARGET_S = 10.0


def _timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b))) / max(1.0, float(np.max(np.abs(b))))


def runs(robot, kin, duration: float, repeat: int) -> None:
    print(f"\n### {duration:g} s circle (load {os.getloadavg()[0]:.1f})\n")
    print("| formulation | compiled wall [s] | compiled CPU [s] | Python wall [s] | Python CPU [s] | CPU ratio | "
          "handed back | max rel. diff (states / q'') |")
    print("|---|---|---|---|---|---|---|---|")
    task = w.CircleTask(duration=duration)
    for form in FORMS:
        simulate_acceleration(robot, form, w.CircleTask(duration=0.5), kinematics=kin)  # warm the kernel
        comp = [_timed(lambda f=form: simulate_acceleration(robot, f, task, kinematics=kin, compiled=True))
                for _ in range(repeat)]
        a = comp[0][0]
        cw, cc = statistics.median(c[1] for c in comp), statistics.median(c[2] for c in comp)
        b, pw, pc = _timed(lambda f=form: simulate_acceleration(robot, f, task, kinematics=kin, compiled=False))
        d = max(_rel(getattr(a, k), getattr(b, k)) for k in ARRAYS)
        dq = _rel(a.extra["qddot"], b.extra["qddot"])
        print(f"| `{form}` | {cw:.3f} | {cc:.3f} | {pw:.2f} | {pc:.2f} | {pc / cc:.0f}x | "
              f"{a.params['kernel']['python_steps']} | {d:.1e} / {dq:.1e} |")


def compiles(robot) -> None:
    print(f"\n### Cold compile of each kernel, fresh cache (load {os.getloadavg()[0]:.1f})\n")
    print("| kernel | wall [s] | CPU: Python + compiler [s] | library [kB] | target <= 10 s |")
    print("|---|---|---|---|---|")
    nq = robot.n_q
    n_y, nrec = 5 + robot.n_arm + nq, 5 + nq + N_INFO
    with tempfile.TemporaryDirectory() as d:
        for form, mode in (("acc_wdcmm", "continuous"), ("acc_wdcmm_qp", "continuous"),
                           ("acc_wdcmm_qp_limits", "sampled")):
            f = w.load_formulation(form)
            free, _ = structure(f, nq)
            qp = f.law == "acc_qp"
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            (k, wall, cpu) = _timed(lambda free=free, qp=qp, mode=mode: acc_kernel(
                robot, free, {} if qp else None, mode=mode, cache=d,
                extra_c=lambda name: DRIVER.format(name=name, ny=n_y, nq=nq, nrec=nrec, nout=n_y + nrec + 1)))
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cc = r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime
            assert k is not None and k.compiled and not k.cached
            size = k.library.stat().st_size / 1024 if k.library else 0.0
            verdict = "met" if wall <= COMPILE_TARGET_S else ("met in CPU time" if cpu + cc <= COMPILE_TARGET_S
                                                               else "not met")
            print(f"| `{k.name.rsplit('_', 1)[0]}` | {wall:.1f} | {cpu:.1f} + {cc:.1f} | {size:.0f} | {verdict} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 5 s circle and one repeat")
    ap.add_argument("--repeat", type=int, default=3, help="compiled runs per formulation (median)")
    ap.add_argument("--no-compile", action="store_true", help="skip the cold compile")
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    robot = w.load_robot("wmsdm")
    kin = w.Kinematics(robot)
    runs(robot, kin, 5.0 if args.quick else 30.0, 1 if args.quick else args.repeat)
    if not args.no_compile:
        compiles(robot)


if __name__ == "__main__":
    main()
