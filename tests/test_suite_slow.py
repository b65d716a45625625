"""The trajectory suite at length (``-m slow``): a real ``wdcmm-qp suite`` process group killed midway
and resumed with nothing lost, and the whole default suite end to end."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from wdcmm_qp.suite import load_suite, run_suite
from wdcmm_qp.suite.report import TIMING_KEYS

pytestmark = pytest.mark.slow


def _untimed(cell):
    out = {k: v for k, v in cell.items() if k not in (*TIMING_KEYS, "key")}
    out["metrics"] = {k: v for k, v in cell["metrics"].items() if k not in TIMING_KEYS}
    return out


def _cells(path):
    return sorted(json.loads((path / "results.json").read_text())["cells"], key=lambda c: c["key"])


def test_resume_after_kill(tmp_path):
    """SIGKILL the CLI and its pool once some runs are saved; the same command again computes only the
    missing ones, keeps the saved files byte for byte, and gives an uninterrupted run's results."""
    args = [sys.executable, "-m", "wdcmm_qp.cli", "suite", "--quick", "--only", "circle,zigzag",
            "--formulations", "wdcmm_qp_limits,wdcmm_qp,scheme1_qp_limits,wdcmm,scheme1",
            "--workers", "2", "--no-progress", "--no-plots"]
    out = tmp_path / "killed"
    cells = out / "cells"

    def finished():
        return [p for p in cells.glob("*.json") if not p.name.startswith(".")] if cells.is_dir() else []

    proc = subprocess.Popen([*args, "--out", str(out)], cwd=tmp_path, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None and len(finished()) < 2:
            time.sleep(0.01)
        assert proc.poll() is None, "the suite finished (or died) before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI process and its pool workers
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    before = {p.name: p.read_bytes() for p in finished()}
    assert 2 <= len(before) < 10, len(before)
    assert not (out / "results.json").exists()

    res = subprocess.run([*args, "--out", str(out)], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert f"{len(before)} already done" in res.stderr
    after = {p.name: p.read_bytes() for p in finished()}
    assert len(after) == 10 and all(after[k] == v for k, v in before.items()), "a saved run was recomputed"

    full = tmp_path / "full"
    res = subprocess.run([*args, "--out", str(full)], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert [_untimed(c) for c in _cells(out)] == [_untimed(c) for c in _cells(full)]


def test_default_suite_end_to_end(tmp_path):
    """Every trajectory x the six default formulations x both robots; each run recorded and judged."""
    res = run_suite(out=tmp_path / "s", workers=2, progress=False, log=lambda m: None)
    n = len(load_suite().trajectory) * 6 * 2
    assert len(res.records) == n
    assert all(r["expected"] for r in res.records.values()), [r.get("error") for r in res.records.values()]
    assert all(r["metrics"] for r in res.records.values())
    doc = json.loads((tmp_path / "s" / "results.json").read_text())
    assert len(doc["cells"]) == n and len(doc["leaderboard"]) == 12
    assert sum(r["runs"] for r in doc["leaderboard"]) == n
