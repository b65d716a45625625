"""The compiled kernels against their targets: control step, whole runs, compile time, peer.

Prints Markdown tables: the per-step breakdown (kernel, solver, Python around them), the 30 s
circle compiled and not, the one-time compile (cold, into a fresh cache directory) and pink's
solve_ik beside our step. Machine facts (CPU, cores, load average) come first: on a shared
machine read the medians.

Run: python benchmarks/compiled_kernels.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time

import wdcmm_qp as w
from wdcmm_qp.bench import peers, step_profile
from wdcmm_qp.kernels.functions import law_kernel, rk4_kernel
from wdcmm_qp.kernels.qp_data import qp_data_kernel
from wdcmm_qp.kernels.qp_step import CertificateKernel


def compile_times(robot) -> dict[str, float]:
    """Cold build (generate + compile) of each kernel into a fresh cache [s]."""
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for name, fn in (("law", law_kernel), ("rk4", rk4_kernel), ("qp_data", qp_data_kernel)):
            t0 = time.perf_counter()
            k = fn(robot, (0, 1), cache=d)
            out[name] = time.perf_counter() - t0
            assert k.compiled and not k.cached
        t0 = time.perf_counter()
        c = CertificateKernel(robot.n_q, cache=d)
        out["box_certificate"] = time.perf_counter() - t0
        assert c.kernel.compiled and not c.kernel.cached
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer steps, no cold compile")
    args = ap.parse_args()
    robot = w.load_robot()
    print(f"wdcmm-qp {w.__version__}; {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f} at start; Python {platform.python_version()}")
    if not args.quick:
        ct = compile_times(robot)
        print("one-time compile (cold cache): " + ", ".join(f"{k} {v:.1f} s" for k, v in ct.items()))
    n = 600 if args.quick else 3001
    steps = step_profile.control_steps(robot, n=n)
    whole = step_profile.runs(robot, repeats=1 if args.quick else 3)
    print("\n".join(step_profile.report_lines(steps, whole)))
    print()
    print("\n".join(peers.report_lines(peers.peer_comparison(robot, steps=n))))
    print(f"\nload average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
