"""Per-step overhead of the QP backends on a sequence of slowly varying n = 8 box QPs.

For each direct backend (daqp, proxqp, osqp) and its qpsolvers counterpart, at the solver's own
default settings, solve the same sequence and print the median and 95th percentile of
``setup_time`` and ``solve_time`` (and of their sum) in microseconds, the median iteration count,
and the largest deviation from DAQP's (exact) solution. Each configuration runs the sequence
``--repeat`` times with a new backend; each step's time is the minimum over the repeats (the
per-step cost without interference from other processes), then median and p95 over the steps.
Modes:

* ``fresh``  direct backend, ``reset()`` before every solve: a new workspace at every step;
* ``cold``   direct backend, workspace kept and updated in place, no warm start;
* ``warm``   direct backend, workspace kept, warm-started from the previous step;
* ``qpsolvers``  ``qpsolvers:<same>``: no workspace, a new solver object per step. Its
  ``setup_time`` is only building the ``qpsolvers.Problem``; its ``solve_time`` is the whole
  ``qpsolvers.solve_problem`` call, i.e. includes the solver's own setup, so compare the sums.

Usage: ``python benchmarks/backend_overhead.py [--steps 500] [--repeat 5] [--seed 0]
[--solvers daqp,proxqp,osqp]``
"""

from __future__ import annotations

import argparse
import platform
import sys

import numpy as np

from wdcmm_qp.qp.backends import available_solvers, make_backend
from wdcmm_qp.qp.problem import QPProblem

N = 8


def sequence(steps: int, seed: int) -> list[QPProblem]:
    """P = M(t)^T M(t) + 0.1 I with M moving smoothly, q = -P x_u(t) (x_u: the unconstrained
    minimizer, wandering in about [-2, 2]^8), box [-w(t), w(t)] with w in [0.8, 1.2]: a few bounds
    active at every step, and the active set changing now and then. t = 0.01 k."""
    rng = np.random.default_rng(seed)
    M0, M1, M2 = (rng.standard_normal((N, N)) for _ in range(3))
    a, b, ph = rng.uniform(-1.5, 1.5, N), rng.uniform(0.3, 0.7, N), rng.uniform(0, 2 * np.pi, N)
    out = []
    for k in range(steps):
        t = 0.01 * k
        M = M0 + 0.3 * np.sin(t) * M1 + 0.3 * np.cos(0.7 * t) * M2
        P = M.T @ M + 0.1 * np.eye(N)
        P = 0.5 * (P + P.T)
        xu = a + b * np.sin(t + ph)
        w = 1.0 + 0.2 * np.sin(0.5 * t)
        out.append(QPProblem(P, -P @ xu, -w * np.ones(N), w * np.ones(N)))
    return out


def run_once(name: str, mode: str, seq: list[QPProblem]) -> dict:
    if mode == "qpsolvers":
        backend = make_backend(f"qpsolvers:{name}", N)
    else:
        backend = make_backend(name, N, warm_start=(mode == "warm"))
    setup, solve, iters, xs = [], [], [], []
    failures = 0
    for p in seq:
        if mode == "fresh":
            backend.reset()
        s = backend.solve(p)
        if not s.success:
            failures += 1
        setup.append(s.setup_time)
        solve.append(s.solve_time)
        iters.append(s.iterations if s.iterations is not None else -1)
        xs.append(s.x)
    return {"setup": np.array(setup) * 1e6, "solve": np.array(solve) * 1e6, "iters": np.array(iters),
            "x": xs, "failures": failures}


def run(name: str, mode: str, seq: list[QPProblem], repeat: int) -> dict:
    runs = [run_once(name, mode, seq) for _ in range(repeat)]
    out = dict(runs[0])
    out["setup"] = np.min([r["setup"] for r in runs], axis=0)
    out["solve"] = np.min([r["solve"] for r in runs], axis=0)
    out["failures"] = max(r["failures"] for r in runs)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--solvers", default="daqp,proxqp,osqp")
    args = ap.parse_args(argv)
    installed = set(available_solvers())
    names = [s for s in args.solvers.split(",") if s in installed]
    seq = sequence(args.steps, args.seed)
    # warm-up: imports, lazy initialisation, caches
    for name in names:
        for mode in ("fresh", "warm", "qpsolvers"):
            if mode != "qpsolvers" or f"qpsolvers:{name}" in installed:
                run_once(name, mode, seq[:20])
    ref = run_once("daqp", "cold", seq)["x"] if "daqp" in installed else None
    print(f"# {len(seq)} slowly varying box QPs, n = {N}, solver default settings; times in us, "
          f"per step the minimum of {args.repeat} repeats")
    print(f"# python {platform.python_version()}, {platform.machine()}")
    head = (f"{'backend':18s} {'mode':9s} {'setup med':>9s} {'p95':>7s} {'solve med':>9s} {'p95':>7s} "
            f"{'total med':>9s} {'p95':>7s} {'iters':>5s} {'fail':>4s} {'max|x-x_daqp|':>13s}")
    print(head)
    print("-" * len(head))
    for name in names:
        for mode in ("fresh", "cold", "warm", "qpsolvers"):
            label = f"qpsolvers:{name}" if mode == "qpsolvers" else name
            if label not in installed:
                continue
            r = run(name, mode, seq, args.repeat)
            tot = r["setup"] + r["solve"]
            dev = "n/a"
            if ref is not None:
                d = [float(np.max(np.abs(x - y))) for x, y in zip(r["x"], ref, strict=True)
                     if x is not None and y is not None]
                dev = f"{max(d):.1e}" if d else "n/a"
            print(f"{label:18s} {mode:9s} {np.median(r['setup']):9.1f} {np.percentile(r['setup'], 95):7.1f} "
                  f"{np.median(r['solve']):9.1f} {np.percentile(r['solve'], 95):7.1f} "
                  f"{np.median(tot):9.1f} {np.percentile(tot, 95):7.1f} {int(np.median(r['iters'])):5d} "
                  f"{r['failures']:4d} {dev:>13s}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
