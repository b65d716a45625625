"""Parameter sweeps: grid parsing, outputs, local pool vs dask, resume after a kill,
failed cells, refusing a foreign sweep, solver plumbing, an unreachable scheduler.

Every sweep here is small (a few cells) on a short circle (``duration`` 1-2 s instead of 30 s), so
each test takes a few seconds.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wdcmm_qp import ConfigError, OutputError, SimulationError
from wdcmm_qp.sweep import (
    DEFAULT_ETA,
    DEFAULT_NU,
    SweepTable,
    is_timing_column,
    parse_values,
    run_sweep,
)

SHORT = {"duration": 1.0}
QUIET = {"progress": False, "log": lambda msg: None}


def small(out=None, nu="0,6", eta="0,1e-3,1e-2", **kw):
    return run_sweep("circle", "wdcmm", nu, eta, task_params=kw.pop("task_params", SHORT), out=out,
                     **{"workers": 1, "plots": False, **QUIET, **kw})


# ---------------------------------------------------------------------------------------------
# grid parsing

@pytest.mark.parametrize("text, expected", [
    ("0,3,6", (0.0, 3.0, 6.0)),
    ("6, 0 ,3", (0.0, 3.0, 6.0)),
    ("lin:0:12:13", tuple(float(v) for v in range(13))),
    ("lin:2:2:1", (2.0,)),
    ("log:1e-4:1e-1:4", (1e-4, 1e-3, 1e-2, 1e-1)),
    ("0,log:1e-4:1e-2:3", (0.0, 1e-4, 1e-3, 1e-2)),
    ("1e-3", (1e-3,)),
    ("LOG:1:100:3", (1.0, 10.0, 100.0)),
])
def test_parse_values(text, expected):
    got = parse_values(text, "eta")
    assert len(got) == len(expected)
    for g, e in zip(got, expected, strict=True):
        assert g == pytest.approx(e, rel=1e-12)
    assert list(got) == sorted(got)


def test_log_range_endpoints_exact():
    v = parse_values("log:1e-4:1e-1:6", "eta")
    assert v[0] == 1e-4 and v[-1] == 1e-1 and len(v) == 6
    assert parse_values(DEFAULT_ETA, "eta")[0] == 0.0
    assert 0.01 in parse_values(DEFAULT_ETA, "eta")
    assert 6.0 in parse_values(DEFAULT_NU, "nu")
    assert len(parse_values(DEFAULT_NU, "nu")) == 12 and len(parse_values(DEFAULT_ETA, "eta")) == 12


@pytest.mark.parametrize("text", [
    "", "  ", "0,,1", "1,", ",1", "nan", "0,NaN", "inf", "1e999", "-1", "0,-0.5", "abc", "0x10", "1_0",
    "log:0:1:3", "log:-1:1:3", "log:1e-4:1e-1", "log:1e-4:1e-1:", "lin:0:1:x", "lin:0:1:0", "lin:0:1:2.5",
    "lin:1:0:3", "lin:0:1:1", "lin:1:1:3", "foo:1:2:3", "lin:0:1:3:4", "0,0", "lin:0:2:3,1", "lin:-2:2:5",
])
def test_parse_values_rejects(text):
    with pytest.raises(ConfigError) as ei:
        parse_values(text, "eta")
    assert repr(text) in str(ei.value) or (text.strip() == "" and "empty" in str(ei.value))
    assert ei.value.name == "eta"


@pytest.mark.parametrize("seq", [[], [float("nan")], [-1.0], [0.0, float("inf")], [True], ["1"], [1.0, 1.0]])
def test_parse_sequence_rejects(seq):
    with pytest.raises(ConfigError):
        parse_values(seq, "nu")


def test_bad_grid_rejected_before_any_work(tmp_path):
    out = tmp_path / "never"
    for kw in ({"eta": "-0.1,0"}, {"nu": "nan"}, {"eta": "log:0:1:3"}, {"nu": [1.0, -2.0]}, {"eta": ""}):
        with pytest.raises(ConfigError):
            small(out, **kw)
    with pytest.raises(ConfigError, match="workers"):
        small(out, workers=0)
    with pytest.raises(ConfigError, match="dask"):
        small(out, dask="cloud")
    with pytest.raises(ConfigError):
        small(out, task_params={"duration": -1})
    with pytest.raises(ConfigError, match="swept"):
        small(out, params={"eta": 0.1})
    assert not out.exists()


# ---------------------------------------------------------------------------------------------
# the table and the files

def test_small_sweep_outputs(tmp_path):
    out = tmp_path / "sw"
    table = small(out, plots=True)
    assert isinstance(table, SweepTable)
    assert len(table) == 6 and not table.failed
    assert [(r["nu"], r["eta"]) for r in table.rows] == [(n, e) for n in (0.0, 6.0) for e in (0.0, 1e-3, 1e-2)]
    for col in ("nu", "eta", "lambda_p", "dt_s", "status", "max_position_error_m", "max_abs_theta_dot_rad_s",
                "saltus_rad_s2", "min_w_arm", "final_w", "wall_time_s"):
        assert col in table.columns
    # every cell is the full simulation with those parameters
    from wdcmm_qp import load_formulation, simulate
    from wdcmm_qp.tasks import CircleTask

    ref = simulate("wmsdm", load_formulation("wdcmm").with_params(nu=6.0, eta=1e-3), CircleTask(**SHORT)).metrics
    assert table.value(6.0, 1e-3, "max_position_error_m") == ref["max_position_error_m"]
    assert table.value(6.0, 1e-3, "min_w_arm") == ref["min_w_arm"]

    names = {p.name for p in out.iterdir()}
    assert {"sweep.json", "cells", "table.csv", "table.json", "summary.md"} <= names
    for m in ("max_position_error_m", "max_abs_theta_dot_rad_s", "saltus_theta_rad_s2", "min_w_arm", "final_w"):
        png = out / f"heatmap_{m}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(list((out / "cells").glob("*.json"))) == 6
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["spec"]["nu"] == [0.0, 6.0] and manifest["spec"]["eta"] == [0.0, 1e-3, 1e-2]

    # JSON and CSV hold the same rows, exactly
    again = SweepTable.from_json(out / "table.json")
    assert again.columns == table.columns and again.rows == table.rows
    with open(out / "table.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 and list(rows[0]) == table.columns
    for r, t in zip(rows, table.rows, strict=True):
        assert float(r["nu"]) == t["nu"] and float(r["eta"]) == t["eta"]
        assert float(r["max_position_error_m"]) == t["max_position_error_m"]

    # summary.md is computed from the table
    s = (out / "summary.md").read_text()
    assert "discontinuous at eta = 0" in s
    assert f"{table.value(6.0, 0.0, 'max_abs_theta_dot_rad_s'):.3g}" in s
    assert f"{table.value(6.0, 1e-3, 'max_abs_theta_dot_rad_s'):.3g}" in s
    assert "Scheme 2 (nu = 6, eta = 0.01)" in s


def test_progress_bar_on_stderr(capsys):
    small(None, nu="0", eta="0,1e-2", progress=True, log=None)
    err = capsys.readouterr().err
    assert "2/2" in err and "failed=0" in err and "cell" in err


def test_timing_columns():
    assert is_timing_column("wall_time_s") and is_timing_column("law_time_median_us")
    assert not is_timing_column("time_of_saltus_s") and not is_timing_column("max_position_error_m")


# ---------------------------------------------------------------------------------------------
# executors: in-process, local pool, dask

def test_pool_and_dask_give_the_same_table():
    distributed = pytest.importorskip("distributed")
    grid = {"nu": "0,6", "eta": "0,1e-2"}
    serial = small(None, **grid)
    pool = small(None, workers=2, **grid)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
                                  host="127.0.0.1",
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        on_dask = small(None, client=client, **grid)
    assert pool.equals(serial) and on_dask.equals(serial)
    assert len(serial) == 4 and not serial.failed
    # and the timing columns were the only thing allowed to differ
    assert serial.without_timing().columns == [c for c in serial.columns if not is_timing_column(c)]


def test_scheduler_address(tmp_path):
    """--scheduler ADDRESS: connect to a running scheduler (here a LocalCluster on loopback) by address."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        t = small(tmp_path / "s", nu="6", eta="0,1e-2", scheduler=cluster.scheduler_address)
        res = subprocess.run(_cli("--task-param", "duration=1", "--nu", "6", "--eta", "0,1e-2", "--no-plots",
                                  "--no-progress", "--scheduler", cluster.scheduler_address,
                                  "--out", str(tmp_path / "c")), capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert f"dask scheduler {cluster.scheduler_address}" in res.stderr
    assert t.equals(small(None, nu="6", eta="0,1e-2"))
    assert SweepTable.from_json(tmp_path / "c" / "table.json").equals(t)


def test_dask_local_cluster_option(tmp_path):
    pytest.importorskip("distributed")
    t = small(tmp_path / "d", nu="6", eta="0,1e-2", dask="local", workers=2)
    assert len(t) == 2 and not t.failed
    assert t.equals(small(None, nu="6", eta="0,1e-2"))


def test_unreachable_scheduler_fails_fast(tmp_path):
    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    addr = f"tcp://127.0.0.1:{port}"
    t0 = time.monotonic()
    with pytest.raises(ConfigError) as ei:
        small(tmp_path / "x", scheduler=addr, connect_timeout=2)
    assert time.monotonic() - t0 < 10
    assert addr in str(ei.value) and ei.value.name == "scheduler"
    assert not (tmp_path / "x").exists()


def test_dask_not_imported_unless_asked():
    code = ("import sys; import wdcmm_qp.cli as c; c.build_parser(); import wdcmm_qp.sweep as s; "
            "s.run_sweep('circle', 'wdcmm', '6', '0.01', task_params={'duration': 0.2}, workers=1, "
            "progress=False); bad = [m for m in ('dask', 'distributed') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


# ---------------------------------------------------------------------------------------------
# failed cells

def test_failed_cell_recorded_and_sweep_goes_on(tmp_path):
    # nu = 1e300 overflows: the run's metrics are not finite -> a failed cell, the others are fine
    t = small(tmp_path / "f", nu="6,1e300", eta="0.01")
    assert [r["status"] for r in t.rows] == ["ok", "failed"]
    bad = t.failed[0]
    assert bad["nu"] == 1e300 and bad["error_type"] == "NonFiniteMetrics" and "not finite" in bad["error"]
    assert bad["max_position_error_m"] is None
    assert "1e+300" in (tmp_path / "f" / "summary.md").read_text()


def test_simulation_error_and_unexpected_error_recorded(tmp_path, monkeypatch):
    import wdcmm_qp.simulator as simulator

    real = simulator.simulate

    def flaky(robot, form, task, **kw):
        if form.eta == 0.5:
            raise SimulationError("non-finite velocity or state at t = 0.25 s (step 25): [nan]", time=0.25, step=25)
        if form.eta == 0.25:
            raise RuntimeError("worker environment is broken")
        return real(robot, form, task, **kw)

    monkeypatch.setattr(simulator, "simulate", flaky)
    out = tmp_path / "f"
    t = small(out, nu="6", eta="0,0.25,0.5")
    st = {r["eta"]: r for r in t.rows}
    assert st[0.0]["status"] == "ok"
    assert st[0.5]["status"] == "failed" and st[0.5]["error_type"] == "SimulationError"
    assert "non-finite" in st[0.5]["error"] and st[0.5]["failed_at_s"] == 0.25
    assert st[0.25]["status"] == "failed" and "RuntimeError: worker environment is broken" in st[0.25]["error"]
    # resumed: the deterministic failure is kept, the unexpected one is recomputed
    monkeypatch.setattr(simulator, "simulate", real)
    t2 = small(out, nu="6", eta="0,0.25,0.5")
    st2 = {r["eta"]: r["status"] for r in t2.rows}
    assert st2 == {0.0: "ok", 0.25: "ok", 0.5: "failed"}
    t3 = small(out, nu="6", eta="0,0.25,0.5", retry_failed=True)
    assert not t3.failed


# ---------------------------------------------------------------------------------------------
# resumability

def test_same_arguments_compute_nothing_new(tmp_path, monkeypatch):
    out = tmp_path / "r"
    first = small(out)
    import wdcmm_qp.simulator as simulator

    def boom(*a, **k):
        raise AssertionError("a finished cell was recomputed")

    monkeypatch.setattr(simulator, "simulate", boom)
    again = small(out, nu="lin:0:6:2", eta="0.01,0,0.001")  # other spelling, same grid
    assert again.equals(first, ignore_timing=False)


def test_foreign_sweep_refused_unless_overwrite(tmp_path):
    out = tmp_path / "r"
    small(out)
    with pytest.raises(ConfigError, match="different arguments.*eta"):
        small(out, eta="0,1e-2")
    with pytest.raises(ConfigError, match="different arguments.*task"):
        small(out, task_params={"duration": 0.5})
    with pytest.raises(ConfigError, match="different arguments.*dt_s"):
        small(out, dt=0.02)
    t = small(out, eta="0,1e-2", overwrite=True)
    assert len(t) == 4
    assert len(list((out / "cells").glob("*.json"))) == 4
    assert json.loads((out / "sweep.json").read_text())["spec"]["eta"] == [0.0, 1e-2]


def test_cells_without_manifest_refused(tmp_path, monkeypatch):
    out = tmp_path / "r"
    (out / "cells").mkdir(parents=True)
    (out / "cells" / "nu000_eta000.json").write_text("{}")
    with pytest.raises(ConfigError, match="no sweep.json"):
        small(out)
    # --overwrite deletes only files wdcmm-qp wrote: this one is the user's, so it is kept and the
    # sweep stops before any cell runs
    import wdcmm_qp.simulator as simulator

    monkeypatch.setattr(simulator, "simulate", lambda *a, **k: pytest.fail("a cell ran"))
    with pytest.raises(OutputError, match="nu000_eta000.json.*not written by wdcmm-qp"):
        small(out, overwrite=True)
    assert (out / "cells" / "nu000_eta000.json").read_text() == "{}"
    monkeypatch.undo()
    (out / "cells" / "nu000_eta000.json").unlink()
    assert len(small(out, overwrite=True)) == 6


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "wdcmm_qp.cli", "sweep", *args]


def _cell_files(cells):
    """The finished cell files (a write in progress is a hidden temporary beside them, not a cell)."""
    return [p for p in cells.glob("*.json") if not p.name.startswith(".")]


def test_resume_after_kill(tmp_path):
    """Kill a real `wdcmm-qp sweep` process (and its pool) once some cells exist, run the same command
    again: only the missing cells are computed and the table equals an uninterrupted run's."""
    args = ["--task", "circle", "--task-param", "duration=2", "--nu", "0,3,6,9", "--eta", "0,1e-3,1e-2,1e-1",
            "--workers", "2", "--no-progress", "--no-plots"]
    out = tmp_path / "killed"
    cells = out / "cells"
    proc = subprocess.Popen(_cli(*args, "--out", str(out)), cwd=tmp_path, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if cells.is_dir() and len(_cell_files(cells)) >= 3:
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the sweep finished (or died) before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI process and its pool workers
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    before = {p.name: p.read_bytes() for p in _cell_files(cells)}
    assert 3 <= len(before) < 16, len(before)
    assert not (out / "table.csv").exists()

    res = subprocess.run(_cli(*args, "--out", str(out)), cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"{len(before)} already done" in res.stderr
    after = {p.name: p.read_bytes() for p in _cell_files(cells)}
    assert len(after) == 16
    assert all(after[k] == v for k, v in before.items()), "a finished cell was recomputed"

    full = tmp_path / "full"
    res = subprocess.run(_cli(*args, "--out", str(full)), cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    resumed = SweepTable.from_json(out / "table.json")
    uninterrupted = SweepTable.from_json(full / "table.json")
    assert len(resumed) == 16 and resumed.equals(uninterrupted)

    def csv_rows(p: Path):
        with open(p, newline="") as fh:
            return [{k: v for k, v in r.items() if not is_timing_column(k)} for r in csv.DictReader(fh)]

    assert csv_rows(out / "table.csv") == csv_rows(full / "table.csv")


# ---------------------------------------------------------------------------------------------
# --solver plumbing and the CLI

def test_solver_with_closed_form_formulation_refused(tmp_path):
    with pytest.raises(ConfigError, match="QP formulations"):
        small(tmp_path / "s", solver="osqp")
    assert not (tmp_path / "s").exists()


def test_unknown_solver_refused_before_start(tmp_path):
    pytest.importorskip("wdcmm_qp.qp.law")
    with pytest.raises(ConfigError, match="no_such_solver"):
        run_sweep("circle", "wdcmm_qp", "6", "0.01", solver="no_such_solver", task_params=SHORT,
                  out=tmp_path / "s", workers=1, **QUIET)
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("args, text", [
    (["--eta=-1,0"], "'-1,0'"),
    (["--nu", "log:0:1:3"], "'log:0:1:3'"),
    (["--eta", "0,nan"], "'0,nan'"),
    (["--eta", ""], "empty"),
    (["--solver", "osqp"], "QP formulations"),
    (["--param", "eta=0.1"], "--nu / --eta"),
])
def test_cli_bad_input(tmp_path, args, text):
    res = subprocess.run(_cli("--task-param", "duration=0.5", "--out", str(tmp_path / "o"), *args),
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert "wdcmm-qp: error:" in res.stderr and text in res.stderr
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "o").exists()


def test_cli_sweep_v_task(tmp_path):
    out = tmp_path / "v"
    res = subprocess.run(_cli("--task", "v", "--task-param", "duration=1", "--nu", "6", "--eta", "0,0.01",
                              "--workers", "1", "--out", str(out), "--no-plots"),
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    t = SweepTable.from_json(out / "table.json")
    assert len(t) == 2 and {r["task"] for r in t.rows} == {"v"}
    assert not list(out.glob("heatmap_*.png"))
    assert math.isfinite(t.rows[1]["max_position_error_m"])
