"""Cost of general constraint rows and of the project's certificate, n = 9.

For each backend, solve a sequence of slowly varying QPs twice: box only, and box + 3 equality
rows ``C(t) x = r(t)`` (the shape of a kept tracking row ``J x = r'``). Printed per backend and
mode: the median and 95th percentile of the whole ``backend.solve`` call [us] (what a control
step pays: validation, sanitising, workspace update, solve) and the median iteration count. Times
are CPU time of the calling thread (``time.thread_time``: the solvers run in it, and time spent
waiting for a core shared with other processes is not counted); each step's time is the minimum
over ``--repeat`` runs with a new backend. Then the cost of ``QPProblem.certificate`` at the exact
solutions, box only (closed form) and with the rows active (NNLS).

Usage: ``python benchmarks/qp_rows.py [--steps 2000] [--repeat 3] [--seed 0] [--solvers ...]``
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from wdcmm_qp.qp.backends import available_solvers, make_backend
from wdcmm_qp.qp.problem import QPProblem

N, M = 9, 3


def sequence(steps: int, seed: int, rows: bool) -> list[QPProblem]:
    """H = A(t)^T A(t) + 0.1 I, f = -H x_u(t) with x_u wandering in ~[-2, 2]^9, box [-w, w] with
    w in [0.8, 1.2]; with rows, C(t) x = C(t) x_f(t) with x_f inside the box. t = 0.01 k."""
    rng = np.random.default_rng(seed)
    A0, A1 = rng.standard_normal((N, N)), rng.standard_normal((N, N))
    C0, C1 = rng.standard_normal((M, N)), rng.standard_normal((M, N))
    a, b, ph = rng.uniform(-1.5, 1.5, N), rng.uniform(0.3, 0.7, N), rng.uniform(0, 2 * np.pi, N)
    xf0 = rng.uniform(-0.3, 0.3, N)
    out = []
    for k in range(steps):
        t = 0.01 * k
        A = A0 + 0.3 * np.sin(t) * A1
        H = A.T @ A + 0.1 * np.eye(N)
        H = 0.5 * (H + H.T)
        w = 1.0 + 0.2 * np.sin(0.5 * t)
        f = -H @ (a + b * np.sin(t + ph))
        if rows:
            C = C0 + 0.3 * np.cos(0.7 * t) * C1
            r = C @ (xf0 * np.cos(0.3 * t))
            out.append(QPProblem(H, f, -w * np.ones(N), w * np.ones(N), C=C, lc=r, uc=r.copy()))
        else:
            out.append(QPProblem(H, f, -w * np.ones(N), w * np.ones(N)))
    return out


def run(name: str, warm: bool, seq: list[QPProblem], repeat: int) -> tuple[np.ndarray, float, int]:
    best = np.full(len(seq), np.inf)
    iters: list[int] = []
    fails = 0
    for _ in range(repeat):
        b = make_backend(name, N, warm_start=warm)
        iters, fails = [], 0
        for i, p in enumerate(seq):
            t0 = time.thread_time()
            s = b.solve(p)
            best[i] = min(best[i], time.thread_time() - t0)
            fails += not s.success
            iters.append(s.iterations if s.iterations is not None else -1)
    return best * 1e6, float(np.median(iters)), fails


def certificate_cost(seq: list[QPProblem], repeat: int) -> tuple[float, float, float]:
    """(median us, median number of active sides, worst relative stationarity) at DAQP's solutions."""
    b = make_backend("daqp", N)
    xs = [b.solve(p).x for p in seq]
    times = np.full(len(seq), np.inf)
    for _ in range(repeat):
        for i, (p, x) in enumerate(zip(seq, xs, strict=True)):
            t0 = time.thread_time()
            p.certificate(x)
            times[i] = min(times[i], time.thread_time() - t0)
    certs = [p.certificate(x) for p, x in zip(seq, xs, strict=True)]
    active = [int(np.sum(np.abs(np.abs(x) - p.ub) <= 1e-9)) + p.m for p, x in zip(seq, xs, strict=True)]
    return float(np.median(times) * 1e6), float(np.median(active)), max(c.rel_stationarity for c in certs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--solvers", default="daqp,proxqp,osqp,quadprog,clarabel,piqp")
    args = ap.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}; load average {os.getloadavg()[0]:.2f}; "
          f"n = {N}, {M} equality rows; {args.steps} steps x {args.repeat}; CPU time of this thread")
    seqs = {rows: sequence(args.steps, args.seed, rows) for rows in (False, True)}
    print("| solver | mode | box only: median / p95 [us] | box + 3 eq: median / p95 [us] | ratio (median) | "
          "median iterations (box / rows) | failures |")
    print("|---|---|---|---|---|---|---|")
    for name in args.solvers.split(","):
        if name not in available_solvers():
            continue
        direct = name in ("daqp", "proxqp", "osqp")
        short = slice(None) if direct else slice(0, max(200, args.steps // 10))  # no workspace: slow
        for warm in ((False, True) if direct else (False,)):
            (tb, ib, fb), (tr, ir, fr) = (run(name, warm, seqs[r][short], args.repeat) for r in (False, True))
            mode = ("warm" if warm else "cold") if direct else f"qpsolvers ({len(tb)} steps)"
            print(f"| {name} | {mode} | {np.median(tb):.1f} / {np.percentile(tb, 95):.1f} | "
                  f"{np.median(tr):.1f} / {np.percentile(tr, 95):.1f} | {np.median(tr) / np.median(tb):.2f} | "
                  f"{ib:g} / {ir:g} | {fb} / {fr} |")
    print()
    print("| certificate | median [us] | median active constraints | worst rel. stationarity |")
    print("|---|---|---|---|")
    for rows in (False, True):
        us, act, worst = certificate_cost(seqs[rows], args.repeat)
        what = "box + 3 eq rows (NNLS)" if rows else "box only (closed form)"
        print(f"| {what} | {us:.1f} | {act:g} | {worst:.2g} |")


if __name__ == "__main__":
    main()
