"""Measurements behind docs/planning.md: the offline planner and the capacity-weighted damping, printed as tables.

Parts (``--only`` a comma-separated subset; default all):

* ``plan``: ``wdcmm_qp.planning.plan`` of the paper's circle and V under ``wdcmm_qp_limits``
  (compiled NLP, cached after the first build), re-simulated at dt = 0.01 s: max error, min
  w_arm / w_arm(0), max bound violation (from the recorded velocities), ipopt's status, iterations,
  solve and build time. Acceptance: error <= 1e-4 m, floor held, solve <= 120 s.
* ``capacity``: the per-step QP ``wdcmm_qp_capacity_limits`` (Lambda = 1 / limit) beside
  ``wdcmm_qp_limits`` (the paper's Lambda), compiled loop, on the circle and V. Acceptance on the
  circle: error <= 1e-4 m on time, w_arm >= 0.5 w_arm(0).

Usage: ``python benchmarks/planning.py [--only plan,capacity] [--control-dt 0.05] [--tasks circle,v]``
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import wdcmm_qp as w
from wdcmm_qp.planning import plan

LIMIT = np.r_[4.0, 4.0, np.full(6, 0.3)]  # the paper's box [rad/s]


def _violation(qdot: np.ndarray) -> float:
    """max(|qdot| - limit, 0) over the recorded velocities [rad/s], computed here."""
    return float(max(0.0, np.max(np.abs(qdot) - LIMIT)))


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def part_plan(tasks: list[str], control_dt: float) -> bool:
    print(f"\n## plan: wdcmm_qp_limits, control interval {control_dt} s, re-simulated at dt = 0.01 s\n")
    print(_row(["task", "max err [m]", "min w_arm / w_arm(0)", "max bound viol. [rad/s]", "ipopt status", "iter",
                "solve [s]", "build [s]", "max abs(θ̇) [rad/s]", "max abs(φ̇) [rad/s]"]))
    print(_row(["---"] * 10))
    ok = True
    for task in tasks:
        res = plan("wmsdm", "wdcmm_qp_limits", task, control_dt=control_dt, compiled=True)
        m = res.metrics
        ratio = float(np.min(res.w_arm / res.w_arm[0]))
        viol = _violation(res.qdot)
        build = res.params["plan"]["build"]
        bt = f"{build.get('compile_time_s', 0.0):.1f}" + (" (cached)" if build.get("cached") else "")
        print(_row([task, f"{m['max_position_error_m']:.3g}", f"{ratio:.3g}", f"{viol:.3g}", m["plan_status"],
                    str(m["plan_iterations"]), f"{m['plan_solve_time_s']:.1f}", bt,
                    f"{m['max_abs_theta_dot_rad_s']:.3g}", f"{m['max_abs_phi_dot_rad_s']:.3g}"]))
        ok &= m["max_position_error_m"] <= 1e-4 and ratio >= 0.5 * (1 - 1e-9) and viol <= 1e-9 \
            and m["plan_solve_time_s"] <= 120
    print(f"\nacceptance (<= 1e-4 m, floor held, no violation, solve <= 120 s): {'met' if ok else 'NOT met'}")
    return ok


def part_capacity(tasks: list[str]) -> bool:
    print("\n## per-step QP under the paper's box: the paper's Lambda against Lambda = 1 / limit (compiled loop)\n")
    print(_row(["task", "formulation", "eta", "max err [m]", "min w_arm / w_arm(0)", "max abs(θ̇) [rad/s]",
                "max abs(φ̇) [rad/s]", "saltus [rad/s²]", "max bound viol. [rad/s]", "wall [s]"]))
    print(_row(["---"] * 10))
    ok = True
    for task in tasks:
        for form in ("wdcmm_qp_limits", "wdcmm_qp_capacity_limits"):
            t0 = time.perf_counter()
            res = w.simulate("wmsdm", form, w.make_trajectory(task), compiled=True)
            wall = time.perf_counter() - t0
            m = res.metrics
            ratio = float(np.min(res.w_arm / res.w_arm[0]))
            print(_row([task, form, f"{res.params['formulation']['eta']:g}", f"{m['max_position_error_m']:.3g}",
                        f"{ratio:.3g}", f"{m['max_abs_theta_dot_rad_s']:.3g}", f"{m['max_abs_phi_dot_rad_s']:.3g}",
                        f"{m['saltus_rad_s2']:.3g}", f"{_violation(res.qdot):.3g}", f"{wall:.1f}"]))
            if task == "circle" and form == "wdcmm_qp_capacity_limits":
                ok = m["max_position_error_m"] <= 1e-4 and ratio >= 0.5
    verdict = "met" if ok else "NOT met"
    print(f"\nacceptance (capacity on the circle: <= 1e-4 m on time, w_arm >= 0.5 w_arm(0)): {verdict}")
    return ok


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="plan,capacity")
    ap.add_argument("--tasks", default="circle,v")
    ap.add_argument("--control-dt", type=float, default=0.05)
    args = ap.parse_args()
    parts = args.only.split(",")
    tasks = args.tasks.split(",")
    print(f"# planning benchmark: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}, Python {platform.python_version()}, wdcmm-qp {w.__version__}")
    if "plan" in parts:
        part_plan(tasks, args.control_dt)
    if "capacity" in parts:
        part_capacity(tasks)


if __name__ == "__main__":
    main()
