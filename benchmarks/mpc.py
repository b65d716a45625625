"""Measurements behind docs/mpc.md (the predictive WDCMM, law = "mpc"), printed as tables.

Parts (``--only`` a comma-separated subset; default all):

* ``runs``: the paper's circle (30 s) and V (20 s), Scheme 2 under the paper's limits
  (``wdcmm_mpc_limits``; ``--formulation`` another): on-time max position error, min
  w_arm / w_arm(0) over the recorded steps, max bound violation of the recorded commands, replan
  wall time median / p99 / max [ms], run wall time [s], fallbacks; each checked against the
  acceptance (error <= 1e-4 m, w_arm >= 0.5 (1 - 1e-6) w_arm(0), violation <= 1e-9 rad/s, median
  <= 10 ms, p99 <= 30 ms, the circle <= 15 s).
* ``solvers``: the QP of 40 replans along the V (every 0.25 s from 3 s), each solved by PIQP (its
  multistage and sparse LDL^T KKT, with and without its equilibration), OSQP (warm-started, eps
  1e-9, polished) and Clarabel (through qpsolvers): median solve time [ms] (interleaved, three
  passes), mean iterations, certified (the project's residual and box check,
  :func:`wdcmm_qp.mpc.solver.certify`), max deviation from the default's step and the worst
  relative cost above the default's (negative: lower).

* ``rows``: both schemes on the circle and the V as rows of docs/constrained.md's tables (the same
  columns, measured the same way: the distance to the path through
  :func:`wdcmm_qp.experiments.constrained.metrics.task_path`, the bound violation from the recorded
  velocities).

The kernel is compiled (or loaded from the cache) before anything is timed. The machine's load
is printed beside the times: the replan times are wall-clock.

Usage: ``python benchmarks/mpc.py [--only runs,solvers,rows] [--formulation NAME]``
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import wdcmm_qp as w
from wdcmm_qp.mpc.law import PredictiveLaw
from wdcmm_qp.simulator import _anchored

ACCEPT = {"error_m": 1e-4, "w_ratio": 0.5 * (1 - 1e-6), "violation": 1e-9, "median_ms": 10.0, "p99_ms": 30.0,
          "circle_wall_s": 15.0}


def _load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f} {b:.2f} {c:.2f}"


def runs(formulation: str) -> None:
    robot = w.load_robot("wmsdm")
    PredictiveLaw(w.load_formulation(formulation), robot)  # compile or load the kernel before timing
    print(f"\n## {formulation}: the paper's tasks ({_load()})\n")
    print("| task | max error [m] | min w_arm/w_arm(0) | max violation [rad/s] | replan median / p99 / max [ms] "
          "| replans | run wall [s] | fallbacks (plan, qp) | accepted |")
    print("|---|---|---|---|---|---|---|---|---|")
    for task in ("circle", "v"):
        cfg = w.make_run_config(robot, formulation, task)
        t0 = time.perf_counter()
        res = w.simulate(cfg)
        wall = time.perf_counter() - t0
        err = float(np.linalg.norm(res.r - res.r_d, axis=1).max())
        ratio = float(res.w_arm.min() / res.w_arm[0])
        viol = float(res.extra["bound_violation"].max())
        ev = res.events
        ok = (err <= ACCEPT["error_m"] and ratio >= ACCEPT["w_ratio"] and viol <= ACCEPT["violation"]
              and ev["replan_ms_median"] <= ACCEPT["median_ms"] and ev["replan_ms_p99"] <= ACCEPT["p99_ms"]
              and (task != "circle" or wall <= ACCEPT["circle_wall_s"]))
        print(f"| {task} | {err:.2e} | {ratio:.4f} | {viol:.1e} | {ev['replan_ms_median']:.2f} / "
              f"{ev['replan_ms_p99']:.2f} / {ev['replan_ms_max']:.1f} | {ev['replans']} | {wall:.2f} | "
              f"{ev['fallback_plan']}, {ev['fallback_qp']} | {'yes' if ok else 'NO'} |")
    print(f"\n({_load()})")


def solvers() -> None:
    import piqp
    import qpsolvers
    import scipy.sparse as sp

    from wdcmm_qp.mpc.solver import OsqpSolver, PiqpSolver

    robot = w.load_robot("wmsdm")
    law = PredictiveLaw(w.load_formulation("wdcmm_mpc_limits"), robot)
    traj = w.make_trajectory("v")
    p = traj.initial_p(robot.n_arm)
    ref = _anchored(traj, law.kin.evaluate(p).position)
    law.start(ref, p)
    problems = []
    for k in range(int(13.0 / 0.01)):
        t = 0.01 * k
        u = law.command(t, p, np.zeros(law.nu))
        if k >= 300 and k % 25 == 0:
            r_d = np.array([ref(t + s)[0] for s in law.S[1:]]).T
            d = law.qp.assemble(law.kernel(law.X, law.U, law.h_nodes, law.formulation.nu), law.X, law.U, r_d,
                                (law.lb, law.ub), law.w_min)
            problems.append(type(d)(d.P.copy(), d.q.copy(), d.Aeq.copy(), d.beq.copy(), d.Ain.copy(), d.lin.copy(),
                                    d.lb.copy(), d.ub.copy()))
        p = law.kernel.node_step(p, u, 0.01)
    print(f"\n## The QP of {len(problems)} replans along the V (N = {law.N}, {problems[0].q.size} unknowns; "
          f"{_load()})\n")
    print("| solver | median solve [ms] | mean iterations | certified | max abs(d - d_piqp) | worst cost gap |")
    print("|---|---|---|---|---|---|")
    base = [PiqpSolver(max_iter=100).solve(d).d for d in problems]

    def cost(d: object, x: np.ndarray) -> float:
        return float(0.5 * x @ (d.P @ x + sp.triu(d.P, 1).T @ x) + d.q @ x)  # type: ignore[attr-defined]

    def gap(d: object, x: np.ndarray, b: np.ndarray) -> float:
        return (cost(d, x) - cost(d, b)) / max(abs(cost(d, b)), 1e-300)

    makers = {
        "PIQP multistage KKT, no equilibration (the default)": lambda: PiqpSolver(max_iter=100),
        "PIQP multistage KKT, equilibrated": lambda: PiqpSolver(max_iter=100, settings={"preconditioner_iter": 10}),
        "PIQP sparse LDL^T, no equilibration": lambda: PiqpSolver(max_iter=100, settings={"kkt_solver": "sparse_ldlt"}),
        "PIQP sparse LDL^T, equilibrated": lambda: PiqpSolver(max_iter=100, settings={"kkt_solver": "sparse_ldlt",
                                                                                       "preconditioner_iter": 10}),
        "OSQP (warm start, eps 1e-9, polished)": lambda: OsqpSolver(max_iter=20000),
    }
    # interleaved (each problem through every solver in turn, the whole set three times), so a change
    # of the machine's load falls on all solvers alike
    made = {name: make() for name, make in makers.items()}
    stats: dict[str, dict[str, list[float]]] = {name: {"t": [], "it": [], "ok": [], "dev": [], "gap": []}
                                                for name in makers}
    for rep in range(3):
        for d, b in zip(problems, base, strict=True):
            for name, solver in made.items():
                t0 = time.perf_counter()
                sol = solver.solve(d)
                st = stats[name]
                st["t"].append(time.perf_counter() - t0)
                if rep == 0:
                    st["it"].append(sol.iterations)
                    st["ok"].append(float(sol.certified))
                    st["dev"].append(float(np.max(np.abs(sol.d - b))))
                    st["gap"].append(gap(d, sol.d, b))
    for name, st in stats.items():
        print(f"| {name} | {np.median(st['t']) * 1e3:.2f} | {np.mean(st['it']):.1f} | {int(sum(st['ok']))}/"
              f"{len(problems)} | {max(st['dev']):.1e} | {max(st['gap']):.1e} |")
    from wdcmm_qp.mpc.solver import certify

    ts, dev, ok, found, worst = [], 0.0, 0, 0, -np.inf
    for d, b in zip(problems, base, strict=True):
        P = (d.P + sp.triu(d.P, 1).T).tocsc()
        box = np.isfinite(d.lb)
        problem = qpsolvers.Problem(P, d.q, G=-d.Ain, h=-d.lin, A=d.Aeq, b=d.beq, lb=np.where(box, d.lb, -1e20),
                                    ub=np.where(box, d.ub, 1e20))
        t0 = time.perf_counter()
        sol = qpsolvers.solve_problem(problem, solver="clarabel", tol_gap_abs=1e-10, tol_gap_rel=1e-10,
                                      tol_feas=1e-10)
        ts.append(time.perf_counter() - t0)
        if sol.found and sol.x is not None:
            found += 1
            ok += certify(d, np.asarray(sol.x), True, "clarabel", 0).certified  # type: ignore[arg-type]
            dev = max(dev, float(np.max(np.abs(sol.x - b))))
            worst = max(worst, gap(d, sol.x, b))
    print(f"| Clarabel (qpsolvers, cold; {found}/{len(problems)} found) | {np.median(ts) * 1e3:.2f} | - | "
          f"{ok}/{len(problems)} | {dev:.1e} | {worst:.1e} |")
    print(f"\n(PIQP {piqp.__version__}; {_load()})")


def rows() -> None:
    from wdcmm_qp.experiments.constrained.metrics import speed_violation, task_path, w_arm_ratio

    robot = w.load_robot("wmsdm")
    print(f"\n## Rows of docs/constrained.md ({_load()})\n")
    for task in ("circle", "v"):
        for scheme, name in (("Scheme 1", "scheme1_mpc_limits"), ("Scheme 2", "wdcmm_mpc_limits")):
            PredictiveLaw(w.load_formulation(name), robot)  # the kernel, before timing
            cfg = w.make_run_config(robot, name, task)
            t0 = time.perf_counter()
            res = w.simulate(cfg)
            wall = time.perf_counter() - t0
            err = np.linalg.norm(res.r - res.r_d, axis=1)
            path, _ = task_path(cfg.task, res.r[0])
            m = res.metrics
            ev = res.events
            print(f"{task}: | {scheme} | predictive (receding-horizon QP) | {err.max():.3g} | "
                  f"{np.sqrt(np.mean(err ** 2)):.3g} | {path.distance(res.r).max():.3g} | n/a | n/a | "
                  f"{np.abs(res.qdot[:, 2:]).max():.3g} | {m['saltus_rad_s2']:.3g} | {res.w_arm.min():.3g} | "
                  f"{w_arm_ratio(res.w_arm).min():.4g} | {speed_violation(res.qdot, 4.0, 0.3):.3g} | "
                  f"0 / {ev['fallback_plan'] + ev['fallback_qp']} | n/a / n/a | {wall:.1f} |")
    print(f"\n({_load()})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="runs,solvers,rows")
    ap.add_argument("--formulation", default="wdcmm_mpc_limits")
    args = ap.parse_args()
    print(f"# benchmarks/mpc.py on {platform.node()} ({os.cpu_count()} cores, {platform.python_version()})")
    parts = set(args.only.split(","))
    if "runs" in parts:
        runs(args.formulation)
    if "solvers" in parts:
        solvers()
    if "rows" in parts:
        rows()


if __name__ == "__main__":
    main()
