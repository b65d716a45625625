"""Per-step time of each closed-form law, split into kinematics (g, J, w, w_arm, xi in one CasADi
call) and the resolution itself, in microseconds (median and p95), along the paper's circle.

Run: python benchmarks/closed_form_step.py [--steps N]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

import wdcmm_qp as w
from wdcmm_qp.laws import ClosedFormLaw


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=3001, help="states sampled along the circle (default: all)")
    args = ap.parse_args()
    robot = w.load_robot()
    kin = w.Kinematics(robot)
    task = w.CircleTask()
    run = w.simulate(robot, "wdcmm", task, kinematics=kin)  # the states the laws meet
    idx = np.linspace(0, len(run.t) - 1, min(args.steps, len(run.t))).astype(int)
    ref = task.reference(run.r[0])
    states = [np.r_[run.pose[k], run.q[k, 2:]] for k in idx]
    print(f"wdcmm-qp {w.__version__}, numpy {np.__version__}, {platform.processor() or platform.machine()}, "
          f"{len(states)} states along the circle")
    t_kin = []
    kss = []
    for p in states:
        t0 = time.perf_counter()
        ks = kin.evaluate(p)
        t_kin.append(time.perf_counter() - t0)
        kss.append(ks)
    rps = [ref(float(run.t[k]))[1] + 20.0 * (ref(float(run.t[k]))[0] - ks.position) for k, ks in zip(idx, kss,
                                                                                               strict=True)]
    rows = [("kinematics (g, J, w, w_arm, xi)", np.array(t_kin))]
    for name in ("mvn", "gradient_projection", "scheme1", "wdcmm"):
        law = ClosedFormLaw(w.load_formulation(name), robot.n_q)
        ts = []
        for ks, rp in zip(kss, rps, strict=True):
            t0 = time.perf_counter()
            law(ks, rp)
            ts.append(time.perf_counter() - t0)
        rows.append((f"resolution: {name}", np.array(ts)))
    print(f"{'part':<34} {'median [us]':>12} {'p95 [us]':>10}")
    for label, ts in rows:
        print(f"{label:<34} {np.median(ts) * 1e6:12.1f} {np.percentile(ts, 95) * 1e6:10.1f}")
    full = run.compute_time * 1e6
    print(f"{'full wdcmm law in the simulator':<34} {np.median(full):12.1f} {np.percentile(full, 95):10.1f}")


if __name__ == "__main__":
    main()
