"""Measurements behind docs/planning.md: the offline planner and the capacity-weighted damping, printed as tables.

Parts (``--only`` a comma-separated subset; default all):

* ``plan``: ``wdcmm_qp.planning.plan`` of the paper's circle and V under ``wdcmm_qp_limits``
  (``--formulations``: e.g. ``scheme1_qp_limits`` too; ``--regularisation`` the regulariser's rho
  [m^2] or ``auto``, the planner's default; ``--compile`` what runs as C, default the planner's
  ``intervals``; ``--ipopt KEY=VALUE,...`` ipopt options over the planner's, e.g.
  ``mu_strategy=monotone``), re-simulated at dt = 0.01 s: max error, min w_arm / w_arm(0), max bound
  violation (from the recorded velocities), ipopt's status, iterations, solve wall and CPU time, the
  whole plan's wall and CPU time (warm start, build, solve, re-simulation), build time. Acceptance:
  error <= 1e-4 m, floor held, no violation, the whole plan <= 120 s wall.
* ``capacity``: the per-step QP ``wdcmm_qp_capacity_limits`` (Lambda = 1 / limit) beside
  ``wdcmm_qp_limits`` (the paper's Lambda), compiled loop, on the circle and V. Acceptance on the
  circle: error <= 1e-4 m on time, w_arm >= 0.5 w_arm(0).

Usage: ``python benchmarks/planning.py [--only plan,capacity] [--control-dt 0.05] [--tasks circle,v]
[--formulations wdcmm_qp_limits,scheme1_qp_limits] [--regularisation auto] [--compile intervals]
[--ipopt mu_strategy=monotone]``
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import wdcmm_qp as w
from wdcmm_qp.errors import PlanError
from wdcmm_qp.planning import plan

LIMIT = np.r_[4.0, 4.0, np.full(6, 0.3)]  # the paper's box [rad/s]


def _violation(qdot: np.ndarray) -> float:
    """max(|qdot| - limit, 0) over the recorded velocities [rad/s], computed here."""
    return float(max(0.0, np.max(np.abs(qdot) - LIMIT)))


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _ipopt(text: str) -> dict[str, object]:
    """``KEY=VALUE,...`` as ipopt options (numbers where they parse)."""
    out: dict[str, object] = {}
    for item in filter(None, text.split(",")):
        k, v = item.split("=", 1)
        try:
            out[k] = int(v) if v.lstrip("-").isdigit() else float(v)
        except ValueError:
            out[k] = v
    return out


def part_plan(tasks: list[str], control_dt: float, formulations: list[str], rho: float | str, compile_: str,
              ipopt: dict[str, object]) -> bool:
    opts = ipopt or "the planner's"
    print(f"\n## plan: control interval {control_dt} s, regulariser {rho}, compiled {compile_}, ipopt options {opts}, "
          "re-simulated at dt = 0.01 s\n")
    print(_row(["task", "formulation", "max err [m]", "min w_arm / w_arm(0)", "max bound viol. [rad/s]", "rho [m²]",
                "ipopt status", "iter", "solve wall / CPU [s]", "plan wall / CPU [s]", "build [s]", "load"]))
    print(_row(["---"] * 12))
    ok = True
    for task in tasks:
        for form in formulations:
            load = os.getloadavg()[0]
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                res = plan("wmsdm", form, task, control_dt=control_dt, compiled=compile_, regularisation=rho,
                           ipopt_options=ipopt or None)
            except PlanError as exc:
                print(_row([task, form, "-", "-", "-", "-", exc.status, str(exc.iterations),
                            f"{exc.solve_time or 0:.1f}", "-", "-", f"{load:.1f}"]))
                ok = False
                continue
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            m = res.metrics
            ratio = float(np.min(res.w_arm / res.w_arm[0]))
            viol = _violation(res.qdot)
            pl = res.params["plan"]
            build = pl["build"]
            bt = f"{build.get('compile_time_s', 0.0):.1f}" + (" (cached)" if build.get("cached") else "")
            print(_row([task, form, f"{m['max_position_error_m']:.3g}", f"{ratio:.3g}", f"{viol:.3g}",
                        f"{pl['regularisation_m2']:g}", m["plan_status"], str(m["plan_iterations"]),
                        f"{m['plan_solve_time_s']:.1f} / {pl['solve_cpu_s']:.1f}", f"{wall:.1f} / {cpu:.1f}", bt,
                        f"{load:.1f}"]))
            ok &= m["max_position_error_m"] <= 1e-4 and ratio >= 0.5 * (1 - 1e-9) and viol <= 1e-9 and wall <= 120
    print(f"\nacceptance (<= 1e-4 m, floor held, no violation, the whole plan <= 120 s): {'met' if ok else 'NOT met'}")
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
    ap.add_argument("--formulations", default="wdcmm_qp_limits")
    ap.add_argument("--regularisation", default="auto")
    ap.add_argument("--compile", default="intervals", choices=("intervals", "nlp", "none"))
    ap.add_argument("--ipopt", default="", help="KEY=VALUE,... ipopt options over the planner's")
    args = ap.parse_args()
    parts = args.only.split(",")
    tasks = args.tasks.split(",")
    print(f"# planning benchmark: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}, Python {platform.python_version()}, wdcmm-qp {w.__version__}")
    if "plan" in parts:
        rho = args.regularisation if args.regularisation == "auto" else float(args.regularisation)
        part_plan(tasks, args.control_dt, args.formulations.split(","), rho, args.compile, _ipopt(args.ipopt))
    if "capacity" in parts:
        part_capacity(tasks)


if __name__ == "__main__":
    main()
