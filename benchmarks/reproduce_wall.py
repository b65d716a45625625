"""Benchmark: the wall time of ``wdcmm-qp reproduce`` (default options) and where it goes. Not a test.

Runs the command ``--repeat`` times as a fresh process (start-up and imports included, as a user
sees it), each into an emptied output directory, and prints the load average before each run, the
wall time, and the summary line of the last run's ``report.md`` (when the runs were done, the
figure jobs' work, the claims). ``--cold`` points the kernel cache at an empty directory first
(the one-time compile included in the first run).

    python benchmarks/reproduce_wall.py                # twice, warm kernel cache
    python benchmarks/reproduce_wall.py --cold --repeat 1
    python benchmarks/reproduce_wall.py --jobs 1       # serial: the sum of the work
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=None, help="--jobs of the command (default: its own)")
    ap.add_argument("--cold", action="store_true", help="an empty kernel cache (WDCMM_QP_KERNEL_CACHE)")
    ap.add_argument("--out", default=None, help="output directory (default: a temporary one)")
    a = ap.parse_args(argv)

    exe = shutil.which("wdcmm-qp", path=str(Path(sys.executable).parent)) or "wdcmm-qp"
    out = Path(a.out or tempfile.mkdtemp(prefix="bench_reproduce_"))
    env = dict(os.environ)
    if a.cold:
        env["WDCMM_QP_KERNEL_CACHE"] = tempfile.mkdtemp(prefix="bench_kernels_")
    cmd = [exe, "reproduce", "--out", str(out), "--quiet", *(["--jobs", str(a.jobs)] if a.jobs else [])]
    walls = []
    for i in range(a.repeat):
        shutil.rmtree(out, ignore_errors=True)
        load = os.getloadavg()
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            print(proc.stdout[-2000:], proc.stderr[-2000:], file=sys.stderr)
            return proc.returncode
        walls.append(wall)
        print(f"run {i + 1}: {wall:.2f} s wall (load average before {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})"
              f"{'  cold kernel cache' if a.cold and i == 0 else ''}")
    report = (out / "report.md").read_text().splitlines()
    print("reproduction's own summary:", next((ln for ln in report if "Wall time" in ln), "?"))
    print(f"best wall {min(walls):.2f} s over {len(walls)} run(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
