"""Benchmark: the wall time and the CPU time of one ``wdcmm-qp`` command, worker processes included.

Runs ``wdcmm-qp ARGS...`` as a fresh process (start-up and imports included, as a user sees it)
``--repeat`` times and prints, for each run, the wall time, the CPU time (user + system) of the
whole process tree, the ratio CPU / wall, the peak resident memory of the largest process, and the
load average before and after. Not a test.

The CPU time of the tree: a pool's workers are children of the fork server, not of the command, so
``time`` (which counts only the children its child waited for) misses them. This script makes itself
the subreaper of what it starts (Linux ``prctl(PR_SET_CHILD_SUBREAPER)``): every process the command
leaves behind is re-parented here and waited for, so ``getrusage(RUSAGE_CHILDREN)`` counts all of them.
Elsewhere the count may miss worker processes (a note says so).

    python benchmarks/command_cost.py sweep --out /tmp/sw          # the default 12 x 12 sweep
    python benchmarks/command_cost.py --repeat 2 reproduce --out /tmp/rep --quiet
    python benchmarks/command_cost.py --fresh /tmp/sw sweep --out /tmp/sw   # empties /tmp/sw before each run
"""

from __future__ import annotations

import argparse
import ctypes
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

PR_SET_CHILD_SUBREAPER = 36


def _subreaper() -> bool:
    """Make this process the subreaper of its descendants (Linux); False where that is not possible."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _reap_all() -> None:
    """Wait for every remaining (re-parented) descendant."""
    while True:
        try:
            pid, _ = os.waitpid(-1, 0)
        except ChildProcessError:
            return
        if pid == 0:
            return


def run_once(cmd: list[str]) -> tuple[float, float, float, int, int]:
    """(wall [s], user [s], system [s], max RSS [KB], return code) of ``cmd`` and all it started."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    rc = proc.wait()
    _reap_all()
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (wall, after.ru_utime - before.ru_utime, after.ru_stime - before.ru_stime, after.ru_maxrss, rc)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="runs (default 1)")
    ap.add_argument("--fresh", default=None, metavar="DIR", help="remove DIR before each run (a fresh --out)")
    ap.add_argument("args", nargs=argparse.REMAINDER, help="the command's arguments (after wdcmm-qp)")
    a = ap.parse_args(argv)
    exe = shutil.which("wdcmm-qp", path=str(Path(sys.executable).parent)) or "wdcmm-qp"
    exact = _subreaper()
    print(f"wdcmm-qp {' '.join(a.args)}  ({os.cpu_count()} cores"
          + ("" if exact else "; no subreaper: worker processes may be missing from the CPU time") + ")")
    for i in range(a.repeat):
        if a.fresh:
            shutil.rmtree(a.fresh, ignore_errors=True)
        load0 = os.getloadavg()
        wall, user, sys_s, rss, rc = run_once([exe, *a.args])
        load1 = os.getloadavg()
        print(f"run {i + 1}: wall {wall:6.2f} s, CPU {user + sys_s:6.2f} s (user {user:.2f}, sys {sys_s:.2f}), "
              f"CPU/wall {(user + sys_s) / wall:4.2f}, max RSS {rss / 1024:.0f} MB, exit {rc}; "
              f"load average {load0[0]:.2f} before, {load1[0]:.2f} after")
        if rc != 0:
            return rc
    return 0


if __name__ == "__main__":
    sys.exit(main())
