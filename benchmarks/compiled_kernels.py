"""The compiled kernels against their targets: control step, whole runs, compile time, peer.

Prints Markdown tables: the per-step breakdown (kernel, solver, Python around them), the 30 s
circle compiled and not, the one-time compile (cold, into a fresh cache directory) and pink's
solve_ik beside our step. Machine facts (CPU, cores, load average) come first: on a shared
machine read the medians.

Run: python benchmarks/compiled_kernels.py [--quick | --compile-only]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import tempfile
import time

import wdcmm_qp as w
from wdcmm_qp.bench import peers, step_profile
from wdcmm_qp.kernels.functions import law_kernel, rk4_kernel
from wdcmm_qp.kernels.qp_data import qp_data_kernel
from wdcmm_qp.kernels.qp_step import CertificateKernel

#: Target of a cold compile, a kernel [s] (wall, on an idle machine).
COMPILE_TARGET_S = 10.0


def _cpu() -> float:
    """CPU time of this process and its finished children (the compiler) [s]."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def compile_times(robot: w.Robot) -> dict[str, tuple[float, float]]:
    """Cold build (generate + compile) of each kernel kind a default ``Controller``, ``simulate``,
    ``sweep``, ``reproduce`` or ``acc-experiment`` builds (the tracking-first and time-scaled steps
    and loop included), into a fresh cache (the acceleration kernels without their C loop):
    {kind: (wall [s], CPU [s])}."""
    from wdcmm_qp.kernels.acc_kernel import acc_kernel
    from wdcmm_qp.kernels.batch_step import law_batch_kernel, qp_batch_kernel
    from wdcmm_qp.kernels.damper_kernel import qpd_kernel
    from wdcmm_qp.kernels.priority_kernel import N_INFO, tf_kernel
    from wdcmm_qp.kernels.priority_run import DRIVER
    from wdcmm_qp.kernels.qp_kernel import qp_kernel
    from wdcmm_qp.kernels.ts_kernel import ts_kernel

    settings: dict = {}  # DAQP's defaults (the settings change the key, not the code's size)
    out = {}
    with tempfile.TemporaryDirectory() as d:
        old = os.environ.get("WDCMM_QP_KERNEL_CACHE")
        os.environ["WDCMM_QP_KERNEL_CACHE"] = d  # the batch kernels use the default cache
        try:
            kinds = {
                "law": lambda: law_kernel(robot, (0, 1), cache=d),
                "rk4": lambda: rk4_kernel(robot, (0, 1), cache=d),
                "qp_data": lambda: qp_data_kernel(robot, (0, 1), cache=d),
                "box_certificate": lambda: CertificateKernel(robot.n_q, cache=d).kernel,
                "qp_step": lambda: qp_kernel("qp_step", robot, (0, 1), settings, cache=d),
                "qp_rk4": lambda: qp_kernel("qp_rk4", robot, (0, 1), settings, cache=d),
                "qpd_step": lambda: qpd_kernel(robot, (0, 1), settings, cache=d),
                "clipped_rk4": lambda: qp_kernel("clipped_rk4", robot, (0, 1), settings, cache=d),
                "law_batch": lambda: law_batch_kernel(robot, (0, 1)),
                "qp_step_batch": lambda: qp_batch_kernel(robot, (0, 1), settings),
                "acc_cf_continuous": lambda: acc_kernel(robot, (0, 1), None, mode="continuous", cache=d),
                "acc_qp_continuous": lambda: acc_kernel(robot, (0, 1), settings, mode="continuous", cache=d),
                "tf_step": lambda: tf_kernel(robot, (0, 1), settings, step=True, cache=d),
                "tf_rk4": lambda: tf_kernel(robot, (0, 1), settings, cache=d, extra_c=lambda name: DRIVER.format(
                    name=name, ny=5 + robot.n_arm, nq=robot.n_q, nrec=5 + robot.n_q + N_INFO,
                    nout=5 + robot.n_arm + 5 + robot.n_q + N_INFO + 1)),
                "ts_step": lambda: ts_kernel(robot, (0, 1), settings, cache=d),
                "ts_fb_step": lambda: ts_kernel(robot, (0, 1), settings, feedback=True, cache=d),
            }
            for name, build in kinds.items():
                t0, c0 = time.perf_counter(), _cpu()
                k = build()
                out[name] = (time.perf_counter() - t0, _cpu() - c0)
                assert k is not None and k.compiled and not k.cached, name
        finally:
            if old is None:
                del os.environ["WDCMM_QP_KERNEL_CACHE"]
            else:
                os.environ["WDCMM_QP_KERNEL_CACHE"] = old
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer steps, no cold compile")
    ap.add_argument("--compile-only", action="store_true", help="only the cold compile of each kernel")
    args = ap.parse_args()
    robot = w.load_robot()
    print(f"wdcmm-qp {w.__version__}; {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f} at start; Python {platform.python_version()}")
    if not args.quick:
        ct = compile_times(robot)
        print(f"\none-time compile, cold cache (target <= {COMPILE_TARGET_S:g} s a kernel, wall on an idle machine; "
              f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}):\n")
        print("| kernel | wall [s] | CPU [s] (incl. the compiler) | wall <= target |\n|---|---|---|---|")
        for k, (wall, cpu) in ct.items():
            print(f"| {k} | {wall:.1f} | {cpu:.1f} | {'yes' if wall <= COMPILE_TARGET_S else 'no'} |")
        print()
        if args.compile_only:
            print(f"load average {os.getloadavg()[0]:.2f} at the end")
            return
    n = 600 if args.quick else 3001
    steps = step_profile.control_steps(robot, n=n)
    whole = step_profile.runs(robot, repeats=1 if args.quick else 3)
    print("\n".join(step_profile.report_lines(steps, whole)))
    print()
    print("\n".join(peers.report_lines(peers.peer_comparison(robot, steps=n))))
    print(f"\nload average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
