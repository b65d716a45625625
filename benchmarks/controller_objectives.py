"""``Controller`` step time of the tracking-first and time-scaled objectives, compiled and numpy, alone.

The problem: the paper's circle, the 0.3 rad/s joint / 4 rad/s wheel box, the manipulability damper
(floor 0.5, gain 1 1/s), Scheme 2 (nu = 6, eta = 0.01), DAQP, dt = 0.01 s, the state integrated
(explicit Euler) outside the timed interval.

* ``tracking_first`` (tracking tolerance 0.1): one ``step_to`` a control step;
* ``time_scaled``: one ``step_scaled`` a step with the path's tangent and the feedback
  ``lambda_p (r_d(tau) - g)``, the progress tau advanced by sigma dt.

Printed per objective and path: the median and p95 wall time [us] of a step, the CPU time of the
loop a step (``time.process_time``; the reference and the integration included), how many steps
the compiled controller handed to numpy, the load average. GC off while timing; 50 warm-up steps
first (a first run compiles the kernels, then cached).

Run: python benchmarks/controller_objectives.py [--steps N] [--numpy-steps M]
"""

from __future__ import annotations

import argparse
import gc
import os
import time

import numpy as np

import wdcmm_qp as w

DT, LAM = 0.01, 20.0


def _controller(robot: w.Robot, objective: str, compiled: bool) -> w.Controller:
    extra = {"tracking_tolerance": 0.1} if objective == "tracking_first" else {}
    return w.Controller(robot, w.Parameters(nu=6.0, eta=0.01), solver="daqp", objective=objective,
                        limits=[w.VelocityLimit(wheel=4.0, joint=0.3)], damper=w.ManipulabilityDamper(0.5, 1.0),
                        compiled=compiled, **extra)


def run(robot: w.Robot, objective: str, compiled: bool, steps: int) -> tuple[list[float], float, int, str]:
    """(wall times [s], CPU a step [s], steps not taken by the kernel, the controller's path)."""
    task = w.CircleTask(duration=30.0)
    ctrl = _controller(robot, objective, compiled)
    kin = w.Kinematics(robot)
    times: list[float] = []
    numpy_steps = 0
    for warm in (True, False):
        ctrl.reset()
        p = task.initial_p(robot.n_arm)
        q = np.r_[0.0, 0.0, p[3:]]
        ref = task.reference(kin.evaluate(p).position)
        tau = 0.0
        n = 50 if warm else steps
        gc.disable()
        c0 = time.process_time()
        for k in range(n):
            if objective == "tracking_first":
                r_d, v_d = ref(k * DT)
                t0 = time.perf_counter()
                s = ctrl.step_to(p, q, r_d, v_d)
                t = time.perf_counter() - t0
            else:
                r_d, tangent = ref.path(tau)
                fb = LAM * (r_d - kin.evaluate(p).position)
                t0 = time.perf_counter()
                s, sigma = ctrl.step_scaled(p, q, tangent, fb)
                t = time.perf_counter() - t0
                tau += sigma * DT
            if not warm:
                times.append(t)
                numpy_steps += int(s.info.get("compiled", 0.0) != 1.0)
            p = p + DT * kin.platform_rates(p[2], s.qdot)
            q = np.r_[q[:2] + DT * s.qdot[:2], p[3:]]
        cpu = (time.process_time() - c0) / n
        gc.enable()
    return times, cpu, numpy_steps, ctrl.path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=3000, help="compiled control steps (default 3000)")
    ap.add_argument("--numpy-steps", type=int, default=300, help="numpy control steps (default 300)")
    args = ap.parse_args()
    robot = w.load_robot()
    print(f"load average {os.getloadavg()[0]:.2f} at start, {os.cpu_count()} cores")
    for objective in ("tracking_first", "time_scaled"):
        med = {}
        for compiled, n in ((True, args.steps), (False, args.numpy_steps)):
            ts, cpu, handed, path = run(robot, objective, compiled, n)
            a = np.asarray(ts) * 1e6
            med[compiled] = float(np.median(a))
            print(f"{objective:15s} {path:6s} {n:5d} steps: median / p95 {np.median(a):8.1f} / "
                  f"{np.percentile(a, 95):8.1f} us, CPU of the loop {cpu * 1e6:8.1f} us a step"
                  + (f", {handed} steps taken by numpy" if compiled else ""))
        print(f"{objective:15s} numpy / kernel = {med[False] / med[True]:.1f}x median")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
