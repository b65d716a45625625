"""``Controller.step_batch``: N control steps in one call, closed form and QP step, steps per second.

N random states (the arm anywhere in [-pi, pi], targets 5 cm away), timed as whole batch calls:
the wall time (what a caller sees; on a loaded machine it includes waiting for a core) and the
CPU time of the process (all threads). Prints steps/s for both, the threads used (OpenMP, the
closed form only) and the load average; the target is >= 1e6 closed-form steps/s on 2 cores.

Run: python benchmarks/batch_step.py [--n N] [--repeat R]
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

import wdcmm_qp as w


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=100_000, help="states a batch (default 100000)")
    ap.add_argument("--repeat", type=int, default=7, help="batches timed (default 7; the median is printed)")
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
    for label, kw in (("closed form (wdcmm)", {"law": "wdcmm"}),
                      ("QP step (0.3 / 4 rad/s box, DAQP)", {"solver": "daqp",
                                                             "limits": [w.VelocityLimit(wheel=4.0, joint=0.3)]})):
        ctrl = w.Controller(robot, **kw)
        m = n if "law" in kw else n // 10
        ctrl.step_batch(P[:10], R[:10], V[:10])  # build / load the batch kernel
        walls, cpus = [], []
        for _ in range(args.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            _, ok = ctrl.step_batch(P[:m], R[:m], V[:m])
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        print(f"{label}: {m} states a call; {m / np.median(walls):.3g} steps/s wall, "
              f"{m / np.median(cpus):.3g} steps per CPU-second; {int((~ok).sum())} uncertified")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
