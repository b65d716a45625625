"""The tracking-first QP's whole run, compiled (``tracking_first_rk4``) against the Python loop.

Target: the paper's 30 s circle with ``wdcmm_qp_priority_limits`` (and ``scheme1_qp_priority_limits``),
no flags, warm kernel cache: <= 1 s wall; a cold compile of the kernel <= 10 s.

For each formulation: the cold compile (into a fresh temporary cache, ``--cold``), then the warm
compiled run (wall and CPU, the steps handed to the Python law, the stage-2 failures), and with
``--python`` the same run in the Python loop (wall, CPU) and the largest difference of the
recorded velocities relative to ``max(1, |qdot|)`` and of q [rad], and the same between two
Python runs that differ only in DAQP's ``primal_tol`` (1e-9, 1e-12): the closed loop's own
sensitivity to rounding-level differences. The load average is printed beside (the machine may
be shared).

Usage: ``python benchmarks/priority_run.py [--duration 30] [--forms a,b] [--cold] [--python]``
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time

import numpy as np

import wdcmm_qp as w


def _timed(form: str, task: w.CircleTask, **kw: object) -> tuple[w.SimulationResult, float, float]:
    """``simulate`` of the circle; (result, wall [s], CPU of this process [s])."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = w.simulate("wmsdm", form, task, **kw)
    return out, time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--forms", default="wdcmm_qp_priority_limits,scheme1_qp_priority_limits")
    ap.add_argument("--cold", action="store_true", help="time a cold compile into a fresh cache first")
    ap.add_argument("--python", action="store_true", help="also run the Python loop and compare")
    a = ap.parse_args()
    task = w.CircleTask(duration=a.duration)
    print(f"load average {os.getloadavg()[0]:.2f} (1 min); {task.duration:g} s circle")
    for form in a.forms.split(","):
        if a.cold:
            with tempfile.TemporaryDirectory() as d:
                old = os.environ.get("WDCMM_QP_KERNEL_CACHE")
                os.environ["WDCMM_QP_KERNEL_CACHE"] = d
                from wdcmm_qp.kernels import functions

                functions._LOADED.clear()
                ch0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                res, wall, _ = _timed(form, w.CircleTask(duration=0.1))
                ch1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                cc = (ch1.ru_utime - ch0.ru_utime) + (ch1.ru_stime - ch0.ru_stime)
                print(f"{form}: cold compile {res.params['kernel']['build_s']:.1f} s wall, the compiler's CPU "
                      f"{cc:.1f} s (run {wall:.1f} s wall); load {os.getloadavg()[0]:.2f}; target <= 10 s")
                if old is None:
                    del os.environ["WDCMM_QP_KERNEL_CACHE"]
                else:
                    os.environ["WDCMM_QP_KERNEL_CACHE"] = old
                functions._LOADED.clear()
        w.simulate("wmsdm", form, w.CircleTask(duration=0.1))  # warm: compiled or loaded once
        c, wall, cpu = _timed(form, task)
        k = c.params["kernel"]
        print(f"{form}: compiled {wall:.3f} s wall, {cpu:.3f} s CPU ({k.get('loop')}, python steps "
              f"{k.get('python_steps')}, secondary failures {c.events.get('secondary_failures')}); "
              f"load {os.getloadavg()[0]:.2f}; target <= 1 s: {'met' if wall <= 1.0 else 'not met'} (wall)")
        if a.python:
            p, wall_p, cpu_p = _timed(form, task, compiled=False)
            dq = float(np.max(np.abs(c.qdot - p.qdot)) / max(1.0, float(np.max(np.abs(p.qdot)))))
            print(f"{form}: python {wall_p:.2f} s wall, {cpu_p:.2f} s CPU; max |qdot diff| / max(1, |qdot|) = "
                  f"{dq:.3g}, max |q diff| = {float(np.max(np.abs(c.q - p.q))):.3g} rad; "
                  f"speed-up {wall_p / wall:.0f}x wall")
            # the closed loop's own sensitivity: the Python loop once more, DAQP asked for primal_tol 1e-12
            q, _, _ = _timed(form, task, compiled=False, law_options={"settings": {"primal_tol": 1e-12}})
            dq2 = float(np.max(np.abs(q.qdot - p.qdot)) / max(1.0, float(np.max(np.abs(p.qdot)))))
            print(f"{form}: python (primal_tol 1e-12) against python: max |qdot diff| / max(1, |qdot|) = {dq2:.3g}, "
                  f"max |q diff| = {float(np.max(np.abs(q.q - p.q))):.3g} rad")


if __name__ == "__main__":
    main()
