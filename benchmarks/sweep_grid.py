"""Benchmark: the default 12 x 12 nu x eta sweep on the paper's circle (D = 30 s) at dt = 0.01 s.

Runs ``wdcmm_qp.sweep.run_sweep`` from scratch (the benchmark's own output directory is cleared
first) on a local process pool of ``--workers`` processes (default 2), then records the wall time
and the per-cell cost to ``<out>/benchmark.json`` (or ``--record``) and prints them. Not a test.

    python benchmarks/sweep_grid.py                 # 12 x 12, 2 workers, out/bench_sweep_grid
    python benchmarks/sweep_grid.py --workers 4 --record my.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from wdcmm_qp import __version__
    from wdcmm_qp.sweep import DEFAULT_ETA, DEFAULT_NU, SweepStore, make_spec, run_sweep

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="circle")
    ap.add_argument("--formulation", default="wdcmm")
    ap.add_argument("--nu", default=DEFAULT_NU)
    ap.add_argument("--eta", default=DEFAULT_ETA)
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="out/bench_sweep_grid")
    ap.add_argument("--record", default=None, help="JSON file for the measurements (default <out>/benchmark.json)")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)

    spec = make_spec(a.task, a.formulation, a.nu, a.eta, dt=a.dt)
    out = Path(a.out)
    SweepStore(out, spec, overwrite=True).clear()  # from scratch: no cell is reused

    t0 = time.perf_counter()
    table = run_sweep(a.task, a.formulation, a.nu, a.eta, dt=a.dt, out=out, workers=a.workers, overwrite=True,
                      progress=not a.no_progress)
    wall = time.perf_counter() - t0

    cell_t = [float(r["wall_time_s"]) for r in table.rows if isinstance(r.get("wall_time_s"), (int, float))]
    zero = [float(r["wall_time_s"]) for r in table.rows if r["eta"] == 0.0]
    pos = [float(r["wall_time_s"]) for r in table.rows if r["eta"] > 0.0]
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                check=False).stdout.strip() or None
    except OSError:
        commit = None
    rec = {
        "benchmark": "sweep_grid", "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "version": __version__,
        "commit": commit, "python": sys.version.split()[0], "machine": platform.platform(),
        "cpu_count": os.cpu_count(), "task": a.task, "formulation": a.formulation, "dt_s": a.dt,
        "task_duration_s": spec.config.task.duration, "grid": [len(spec.nu), len(spec.eta)], "cells": len(table),
        "failed": len(table.failed), "workers": a.workers,
        "wall_time_s": wall,
        "per_cell_wall_s": wall / len(table),  # wall clock per cell with `workers` processes
        "per_cell_core_s": wall * a.workers / len(table),  # core-seconds per cell, overheads included
        "cell_time_mean_s": statistics.fmean(cell_t), "cell_time_median_s": statistics.median(cell_t),
        "cell_time_min_s": min(cell_t), "cell_time_max_s": max(cell_t),
        "cell_time_mean_eta0_s": statistics.fmean(zero) if zero else None,
        "cell_time_mean_eta_pos_s": statistics.fmean(pos) if pos else None,
        "steps_per_cell": table.rows[0].get("steps"),
    }
    rec["cell_time_per_step_us"] = (rec["cell_time_mean_s"] / rec["steps_per_cell"] * 1e6
                                    if rec["steps_per_cell"] else None)
    path = Path(a.record) if a.record else out / "benchmark.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rec, indent=1) + "\n")
    print(f"sweep_grid: {rec['grid'][0]} x {rec['grid'][1]} = {rec['cells']} cells ({rec['failed']} failed), "
          f"{a.task} task D = {rec['task_duration_s']:g} s, dt = {a.dt:g} s, {a.workers} workers on "
          f"{rec['cpu_count']} cores")
    print(f"  wall time          {wall:8.1f} s")
    print(f"  per cell (wall)    {rec['per_cell_wall_s']:8.3f} s   = wall / cells")
    print(f"  per cell (core)    {rec['per_cell_core_s']:8.3f} s   = wall x workers / cells")
    print(f"  cell run time      {rec['cell_time_mean_s']:8.3f} s mean, {rec['cell_time_median_s']:.3f} median, "
          f"{rec['cell_time_min_s']:.3f} .. {rec['cell_time_max_s']:.3f} (inside the worker)")
    print(f"  recorded in {path}; sweep outputs in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
