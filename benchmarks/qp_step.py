"""The compiled QP law's lean step against its generic step, side by side on the same states.

First the control step over the states of the 30 s circle of ``wdcmm_qp_limits`` (box limits,
DAQP), in its own loop: as one compiled call (:class:`~wdcmm_qp.kernels.qp_control.CompiledQPStep`)
and as compiled step data + the lean law in Python; and the whole 30 s compiled run (the C loop
of :mod:`wdcmm_qp.kernels.qp_run`). Then, at
every state, the lean step
(:class:`~wdcmm_qp.kernels.qp_law.CompiledQPLaw`, :mod:`wdcmm_qp.kernels.qp_step`) and the generic
step of :class:`~wdcmm_qp.qp.law.QPLaw` (a :class:`QPProblem`, the backend's full ``solve``, the
general certificate) on the same kernel data, so both see the same machine load. Prints medians
and p95 [us] of the law alone and of the whole step (kernel + law), split into the steps whose
eq. (4) lies inside the box and those with an active bound, the largest difference of the two
steps' qdot, and the CPU time per step. GC off while timing.

Run: python benchmarks/qp_step.py [--steps N]
"""

from __future__ import annotations

import argparse
import gc
import os
import time

import numpy as np

import wdcmm_qp as w
from wdcmm_qp.bench.step_profile import recorded_states
from wdcmm_qp.formulation import load_formulation
from wdcmm_qp.kernels.qp_control import CompiledQPStep
from wdcmm_qp.kernels.qp_law import CompiledKinematics, CompiledQPLaw
from wdcmm_qp.kinematics import Kinematics
from wdcmm_qp.simulator import simulate
from wdcmm_qp.trajectories import CircleTrajectory


def _q(v: list[float]) -> str:
    a = np.asarray(v) * 1e6
    return f"{np.median(a):.1f} / {np.percentile(a, 95):.1f}" if a.size else "none"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=3001, help="states along the circle (default 3001)")
    args = ap.parse_args()
    robot = w.load_robot()
    kin = Kinematics(robot)
    task = CircleTrajectory(duration=30.0)
    name = "wdcmm_qp_limits"
    form = load_formulation(name)
    print(f"load average {os.getloadavg()[0]:.2f} at start, {os.cpu_count()} cores")
    run = simulate(robot, name, task, kinematics=kin, compiled=True)
    ck = CompiledKinematics(robot, form, kin=kin)
    law = CompiledQPLaw(form, robot.n_q, robot=robot)
    law.bind(dt=run.params["dt_s"])
    states = recorded_states(run, task, args.steps)
    n = len(states)
    gc.disable()
    alone = []
    for _ in range(2):  # the first pass warms up
        alone.clear()
        for p, q, prev, r_d, v_d in states:
            t0 = time.perf_counter()
            cs = ck.evaluate(p)
            law(cs, v_d + form.lambda_p * (r_d - cs.position), q=q, qdot_prev=prev)
            alone.append(time.perf_counter() - t0)
    one = CompiledQPStep(robot, form, dt=run.params["dt_s"])
    fused = []
    for _ in range(2):
        fused.clear()
        for p, _, prev, r_d, v_d in states:
            t0 = time.perf_counter()
            one.step(p, r_d, v_d, prev)
            fused.append(time.perf_counter() - t0)
    gc.enable()
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        r = simulate(robot, name, task, kinematics=kin, compiled=True)
        walls.append(time.perf_counter() - t0)
    loop = r.params["kernel"].get("loop", "python (" + str(r.params["kernel"].get("fallback")) + ")")
    print(f"control step, one compiled call (kinematics, QP, DAQP, certificate; target <= 12 us median): "
          f"median / p95 {_q(fused)} us, {one.fallbacks} steps recomputed in Python")
    print(f"control step, compiled step data + lean law in Python: median / p95 {_q(alone)} us")
    print(f"30 s circle, compiled QP with limits (target <= 0.4 s; loop: {loop}): median of 3 "
          f"{np.median(walls):.3f} s wall (compile/load of the loop's kernel in the first run: "
          f"{run.params['kernel'].get('build_s', 0.0):.2f} s)\n")
    cols: dict[str, list[float]] = {k: [] for k in ("kernel", "lean", "generic", "lean_in", "lean_active",
                                                     "generic_in", "generic_active")}
    cpu = {"lean": 0.0, "generic": 0.0}
    worst = 0.0
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for p, q, prev, r_d, v_d in states:
            t0 = time.perf_counter()
            cs = ck.evaluate(p)
            rp = v_d + form.lambda_p * (r_d - cs.position)
            t1 = time.perf_counter()
            c0 = time.process_time()
            xl = law(cs, rp, q=q, qdot_prev=prev)
            c1 = time.process_time()
            t2 = time.perf_counter()
            inside = law.last_info["solver_status"] == "inside_box"
            xg = law._generic(cs, rp, cs.G @ rp + cs.n, q, prev, time.perf_counter())  # type: ignore[operator]
            t3 = time.perf_counter()
            c2 = time.process_time()
            cpu["lean"] += c1 - c0
            cpu["generic"] += c2 - c1
            kind = "in" if inside else "active"
            cols["kernel"].append(t1 - t0)
            cols["lean"].append(t2 - t1)
            cols["generic"].append(t3 - t2)
            cols[f"lean_{kind}"].append(t2 - t1)
            cols[f"generic_{kind}"].append(t3 - t2)
            worst = max(worst, float(np.max(np.abs(xl - xg))))
    finally:
        if gc_was:
            gc.enable()
    kern = np.asarray(cols["kernel"])
    print(f"{n} states, {len(cols['lean_active'])} with an active bound; max |qdot_lean - qdot_generic| = "
          f"{worst:.2g} rad/s\n")
    print("| median / p95 [us] | lean step | generic step |\n|---|---|---|")
    print(f"| law, all steps | {_q(cols['lean'])} | {_q(cols['generic'])} |")
    print(f"| law, eq. (4) inside the box | {_q(cols['lean_in'])} | {_q(cols['generic_in'])} |")
    print(f"| law, an active bound | {_q(cols['lean_active'])} | {_q(cols['generic_active'])} |")
    print(f"| kernel + law, interleaved with the generic step | "
          f"{_q(list(kern + np.asarray(cols['lean'])))} | {_q(list(kern + np.asarray(cols['generic'])))} |")
    print(f"| CPU time of the law per step [us] | {cpu['lean'] / n * 1e6:.1f} | {cpu['generic'] / n * 1e6:.1f} |")
    print(f"\nkernel call alone: {_q(cols['kernel'])} us; load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
