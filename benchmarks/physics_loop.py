"""The sampled loop on the MuJoCo plant (docs/physics.md): tracking and cost against the control period.

For each control period, the closed form (``wdcmm``) on the paper's 30 s circle on the MuJoCo plant
(default ``[plant]``: 1 ms physics, stiff actuators) and on the kinematic plant held at the same
period: max end-effector error [m], largest wheel / arm command jump a step [rad/s], wall time of
the whole run [s], its real-time factor (simulated / wall) and the law's median time a step [us].

Usage: ``python benchmarks/physics_loop.py [--periods 0.005,0.01,0.02] [--formulation wdcmm]``
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import wdcmm_qp as w
from wdcmm_qp.config import make_run_config
from wdcmm_qp.sampled import simulate_sampled


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", default="0.005,0.01,0.02", help="control periods [s], comma-separated")
    ap.add_argument("--formulation", default="wdcmm")
    args = ap.parse_args()
    import mujoco

    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"MuJoCo {mujoco.__version__}, wdcmm-qp {w.__version__}, load {os.getloadavg()[0]:.1f}")
    cfg = make_run_config("wmsdm", args.formulation, "circle")
    print("| period [s] | plant | max err [m] | max jump wheel / arm [rad/s] | wall [s] | real-time factor "
          "| law median [us] |")
    print("|---|---|---|---|---|---|---|")
    for h in (float(x) for x in args.periods.split(",")):
        for plant in ("kinematic", "mujoco"):
            t0 = time.perf_counter()
            res = simulate_sampled(cfg, plant=plant, control_dt=h)
            wall = time.perf_counter() - t0
            m = res.metrics
            print(f"| {h:g} | {plant} | {res.position_error.max():.2e} | {m['max_command_jump_wheel_rad_s']:.2g} / "
                  f"{m['max_command_jump_arm_rad_s']:.2g} | {wall:.2f} | {cfg.task.duration / wall:.1f} "
                  f"| {np.median(res.compute_time) * 1e6:.0f} |")


if __name__ == "__main__":
    main()
