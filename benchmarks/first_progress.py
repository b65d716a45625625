"""How soon the long commands show progress: seconds from the start of ``wdcmm-qp COMMAND`` to its
first line on stderr (the progress bar at 0 / total, or a compile's first line), then the command
is stopped. Target: within 5 s for ``qp-experiment``.

Each command runs with its default options into a temporary ``--out`` (so the time includes the
interpreter's start, the imports and the input checks, as a user sees it), ``--repeat`` times.

Usage: ``python benchmarks/first_progress.py [--commands qp-experiment,acc-experiment] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def first_stderr_line(command: str, out: Path, timeout_s: float = 120.0) -> tuple[float, str]:
    """(seconds to the first output on stderr, its first line) of ``wdcmm-qp command --out out``; the command is
    stopped right after."""
    exe = Path(sys.executable).parent / "wdcmm-qp"
    t0 = time.perf_counter()
    proc = subprocess.Popen([str(exe), command, "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)
    try:
        assert proc.stderr is not None
        fd, seen = proc.stderr.fileno(), b""
        while time.perf_counter() - t0 < timeout_s:  # raw reads: a bar ends its lines with \r, not \n
            chunk = os.read(fd, 4096)
            if not chunk:
                break
            seen += chunk
            if seen.strip():
                break
        elapsed = time.perf_counter() - t0
        return elapsed, seen.decode(errors="replace").replace("\r", " ").strip().splitlines()[0] if seen.strip() else ""
    finally:
        os.killpg(proc.pid, signal.SIGTERM)  # the command and its worker processes
        proc.wait(timeout=30)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--commands", default="qp-experiment,acc-experiment")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"# time to the first output on stderr; {platform.node()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.1f}")
    print("| command | seconds to the first stderr output (each try) | its first line |")
    print("|---|---|---|")
    for command in [c.strip() for c in args.commands.split(",") if c.strip()]:
        times, line = [], ""
        for _ in range(args.repeat):
            tmp = Path(tempfile.mkdtemp(prefix="wdcmm_first_progress_"))
            try:
                t, line = first_stderr_line(command, tmp / "out")
                times.append(t)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
        print(f"| {command} | {', '.join(f'{t:.2f}' for t in times)} | `{line[:80]}` |")
    print(f"# load after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
