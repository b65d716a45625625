"""The trajectory suite: the shipped definition, the criterion, a quick run end to end, resume,
a user's formulation and trajectory joining with one option, bad input refused before any output.

Runs here use the suite's ``--quick`` subset (2-s runs) in this process; the full default suite and
the kill of a real process group are in tests/test_suite_slow.py (``-m slow``).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wdcmm_qp import ConfigError
from wdcmm_qp.cli import main
from wdcmm_qp.suite import (
    DEFAULT_ROBOTS,
    Success,
    bound_violation,
    judge,
    load_suite,
    make_suite_spec,
    reach_points,
    run_suite,
)
from wdcmm_qp.suite.report import TIMING_KEYS

QUIET = {"progress": False, "log": lambda msg: None}
CRIT = Success(max_position_error_m=0.01, min_w_arm_ratio=0.1, wheel_velocity_rad_s=4.0, joint_velocity_rad_s=0.3,
               velocity_tolerance_rad_s=1e-6)


def untimed(rec):
    """A cell record without what depends on the machine's speed (timings, and the checksum over them)
    and without what the store adds to it (key, digest)."""
    out = {k: v for k, v in rec.items() if k not in (*TIMING_KEYS, "checksum", "digest", "key")}
    out["metrics"] = {k: v for k, v in rec["metrics"].items() if k not in TIMING_KEYS}
    return out


def test_standard_suite_has_the_trajectories_it_promises():
    s = load_suite()
    assert s.version == 1 and len(s.trajectory) >= 8
    kinds = {t.id: (t.kind, t.params.get("mode")) for t in s.trajectory}
    assert kinds["circle"][0] == "circle" and kinds["v"][0] == "v"
    assert kinds["helix"][0] == "helix" and kinds["lissajous"][0] == "lissajous"
    assert kinds["reach"] == ("waypoints", "stop") and kinds["zigzag"] == ("waypoints", "corners")
    assert kinds["low_sweep"] == ("waypoints", "smooth")
    assert sum(k == "random_reach" for k, _ in kinds.values()) >= 2
    assert all(t.duration > 0 and t.description and t.stress for t in s.trajectory)


def test_every_trajectory_builds_and_starts_at_each_robots_end_effector():
    spec = make_suite_spec(formulations=["wdcmm"])  # anchors each path at its robot's r0, or raises
    assert spec.robots == DEFAULT_ROBOTS and len(spec.cells) == 2 * len(load_suite().trajectory)
    helix = spec.configs["helix__wdcmm__wmsdm"].task
    assert helix.rise == 0.8 and helix.duration == 24.0
    zig = spec.configs["zigzag__wdcmm__wmsdm"].task
    assert len(zig.breakpoints) == 5  # the five inner corners, passed at speed


def test_random_reaches_are_seeded_and_in_their_box():
    a, b = reach_points(7, 5, [0.5, 0.4, 0.3]), reach_points(7, 5, [0.5, 0.4, 0.3])
    assert np.array_equal(a, b) and a.shape == (6, 3) and np.all(a[0] == 0)
    assert np.all(np.abs(a[1:]) <= [0.5, 0.4, 0.3])
    assert not np.array_equal(a, reach_points(8, 5, [0.5, 0.4, 0.3]))
    for bad in [dict(seed=-1), dict(seed=1.5), dict(count=0), dict(extent=[1, 1]), dict(extent=[1, 0, 1])]:
        args = {"seed": 1, "count": 3, "extent": [1, 1, 1], **bad}
        with pytest.raises(ConfigError) as ei:
            reach_points(**args)
        assert ei.value.name == next(iter(bad))


def test_criterion_at_its_edges():
    ok = {"max_position_error_m": 0.01, "min_w_arm_ratio": 0.1, "bound_violation_rad_s": 1e-6}
    assert judge(ok, True, CRIT) == []  # every bound reached exactly: still a success
    assert judge(ok, False, CRIT) == ["incomplete"]
    assert judge({**ok, "max_position_error_m": 0.0100001}, True, CRIT) == ["error"]
    assert judge({**ok, "min_w_arm_ratio": 0.0999}, True, CRIT) == ["w_arm"]
    assert judge({**ok, "bound_violation_rad_s": 2e-6}, True, CRIT) == ["bounds"]
    assert judge({**ok, "max_position_error_m": math.nan}, True, CRIT) == ["error"]
    assert judge({}, True, CRIT) == ["error", "w_arm", "bounds"]


def test_bound_violation_against_a_direct_computation():
    rng = np.random.default_rng(3)
    qdot = rng.normal(scale=2.0, size=(50, 8))
    want = max(0.0, max(max(abs(q[0]) - 4.0, abs(q[1]) - 4.0, *(abs(x) - 0.3 for x in q[2:])) for q in qdot))
    assert bound_violation(qdot, 4.0, 0.3) == pytest.approx(want, abs=0)
    assert bound_violation(np.zeros((3, 8)), 4.0, 0.3) == 0.0


def test_quick_suite_end_to_end_and_resume(tmp_path):
    out = tmp_path / "s"
    res = run_suite(quick=True, out=out, workers=1, **QUIET)
    assert len(res.records) == 4 and not res.failed
    for name in ("results.json", "leaderboard.csv", "report.md", "errors.png", "w_arm.png", "suite.json"):
        assert (out / name).is_file(), name
    doc = json.loads((out / "results.json").read_text())
    assert {(c["trajectory"], c["formulation"]) for c in doc["cells"]} == {
        (t, f) for t in ("circle", "zigzag") for f in ("wdcmm", "wdcmm_qp_limits")}
    board = {r["formulation"]: r for r in doc["leaderboard"]}
    # the closed form tracks (to micrometres) but exceeds the joint bound; the limited QP keeps the
    # bound and so cannot follow a 2-s circle of radius 1.2 m
    assert board["wdcmm"]["max_position_error_m"] < 1e-4 and board["wdcmm"]["bound_violation_rad_s"] > 1
    assert board["wdcmm_qp_limits"]["bound_violation_rad_s"] <= 1e-6
    assert board["wdcmm_qp_limits"]["max_position_error_m"] > 0.1
    report = (out / "report.md").read_text()
    assert "## Leaderboard: wmsdm" in report and "w_arm(t) / w_arm(0) >= 0.1" in report

    # lose two cells (as a kill would) and the outputs: only those two are computed again
    cells = sorted((out / "cells").glob("*.json"))
    before = {p.name: p.read_bytes() for p in cells}
    for p in cells[:2]:
        p.unlink()
    (out / "results.json").unlink()
    logs: list[str] = []
    again = run_suite(quick=True, out=out, workers=1, progress=False, log=logs.append)
    assert "2 already done" in logs[0] and "computing 2" in logs[0]
    assert all((out / "cells" / n).read_bytes() == b for n, b in before.items() if n not in {p.name for p in cells[:2]})
    assert {k: untimed(v) for k, v in again.records.items()} == {k: untimed(v) for k, v in res.records.items()}
    logs.clear()
    run_suite(quick=True, out=out, workers=1, progress=False, log=logs.append)
    assert "nothing left to compute" in logs[0]


def test_user_formulation_and_trajectory_join_with_one_option(tmp_path, capsys):
    form = tmp_path / "my_scheme.toml"
    form.write_text('name = "my_scheme"\nlaw = "wdcmm"\n[parameters]\nnu = 2.0\neta = 0.05\nlambda_p = 20.0\n'
                    'Lambda = "arm"\n')
    traj = tmp_path / "mine.toml"
    traj.write_text('[[trajectory]]\nid = "my_lift"\nkind = "helix"\nduration = 6.0\nphi0 = 0.5\n'
                    'params = { radius = 0.1, turns = 1.0, rise = 0.2 }\n')
    out = tmp_path / "o"
    code = main(["suite", "--quick", "--only", "circle,my_lift", "--formulations", f"+{form}",
                 "--trajectory", str(traj), "--out", str(out), "--workers", "1", "--no-progress", "--no-plots"])
    assert code == 0, capsys.readouterr().err
    doc = json.loads((out / "results.json").read_text())
    # "+FILE": the (quick subset's) default formulations and yours
    assert doc["formulations"] == ["wdcmm", "wdcmm_qp_limits", "my_scheme"]
    assert [t["id"] for t in doc["trajectories"]] == ["circle", "my_lift"]
    assert len(doc["cells"]) == 6 and all(c["status"] == "ok" for c in doc["cells"])
    assert "| my_scheme |" in (out / "report.md").read_text()
    lift = next(c for c in doc["cells"] if c["trajectory"] == "my_lift" and c["formulation"] == "my_scheme")
    assert lift["metrics"]["max_position_error_m"] < 1e-3


@pytest.mark.parametrize("args, text", [
    (["--formulations", "wdcmm,nosuch"], "nosuch"),
    (["--formulations", "wdcmm,wdcmm"], "wdcmm"),
    (["--formulations", "+wdcmm"], "wdcmm"),
    (["--formulations", "+"], "+"),
    (["--robots", "nosuchbot"], "nosuchbot"),
    (["--only", "circle,nosuch"], "nosuch"),
    (["--workers", "0"], "0"),
    (["--dask", "local", "--scheduler", "tcp://127.0.0.1:1"], "not allowed"),
    (["--trajectory", "TRAJ_BAD_KEY"], "colour"),
    (["--trajectory", "TRAJ_BAD_VALUE"], "-3"),
    (["--trajectory", "TRAJ_DUP"], "circle"),
    (["--trajectory", "TRAJ_NO_THETA"], "theta0"),
    (["--trajectory", "TRAJ_NOT_AT_R0"], "start"),
    (["--trajectory", "missing.toml"], "missing.toml"),
])
def test_bad_input_exit_2_before_anything_is_written(tmp_path, capsys, args, text):
    files = {
        "TRAJ_BAD_KEY": '[[trajectory]]\nid = "a"\nkind = "helix"\nduration = 3.0\nphi0 = 0.0\ncolour = "red"\n',
        "TRAJ_BAD_VALUE": '[[trajectory]]\nid = "a"\nkind = "helix"\nduration = -3.0\nphi0 = 0.0\n',
        "TRAJ_DUP": '[[trajectory]]\nid = "circle"\nkind = "helix"\nduration = 3.0\nphi0 = 0.0\n',
        "TRAJ_NO_THETA": '[[trajectory]]\nid = "a"\nkind = "helix"\nduration = 3.0\nphi0 = 0.0\n'
                         '[home.wmsdm]\ntheta0 = [0.1]\n',
        "TRAJ_NOT_AT_R0": '[[trajectory]]\nid = "a"\nkind = "waypoints"\nduration = 3.0\nphi0 = 0.0\n'
                          'params = { points = [[5.0, 5.0, 5.0], [6.0, 5.0, 5.0]] }\n',
    }
    args = list(args)
    for i, a in enumerate(args):
        if a in files:
            p = tmp_path / f"{a.lower()}.toml"
            p.write_text(files[a])
            args[i] = str(p)
    out = tmp_path / "out"
    try:
        code = main(["suite", "--quick", "--out", str(out), "--no-progress", *args])
    except SystemExit as exc:  # a malformed command line: argparse's one line, exit 2
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert text in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_another_suite_run_in_out_is_refused_and_a_damaged_cell_recomputed(tmp_path):
    out = tmp_path / "s"
    one = {"quick": True, "trajectories": ["circle"], "robots": ["wmsdm"], "workers": 1, "plots": False}
    run_suite(["wdcmm"], out=out, **one, **QUIET)
    with pytest.raises(ConfigError, match="holds a suite with different arguments"):
        run_suite(["scheme1"], out=out, **one, **QUIET)
    cell = out / "cells" / "circle__wdcmm__wmsdm.json"
    good = json.loads(cell.read_text())
    cell.write_text(cell.read_text().replace('"success": false', '"success": true'))
    logs: list[str] = []
    res = run_suite(["wdcmm"], out=out, **one, progress=False, log=logs.append)
    assert any("checksum mismatch" in m for m in logs) and "computing 1" in logs[1]
    assert untimed(res.records["circle__wdcmm__wmsdm"]) == untimed(good)
    replaced = run_suite(["scheme1"], out=out, overwrite=True, **one, **QUIET)
    assert list(replaced.records) == ["circle__scheme1__wmsdm"]
    assert sorted(p.name for p in (out / "cells").glob("*.json")) == ["circle__scheme1__wmsdm.json"]


def test_pool_and_dask_give_the_same_records():
    distributed = pytest.importorskip("distributed")
    sel = {"quick": True, "trajectories": ["circle", "zigzag"], "robots": ["wmsdm"], "out": None, **QUIET}
    serial = run_suite(["wdcmm", "scheme1"], workers=1, **sel)
    pool = run_suite(["wdcmm", "scheme1"], workers=2, **sel)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
                                  host="127.0.0.1",
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        on_dask = run_suite(["wdcmm", "scheme1"], client=client, **sel)
    want = {k: untimed(v) for k, v in serial.records.items()}
    assert len(want) == 4
    assert {k: untimed(v) for k, v in pool.records.items()} == want
    assert {k: untimed(v) for k, v in on_dask.records.items()} == want


@pytest.mark.parametrize("kw, name", [({"scheduler": 5}, "scheduler"), ({"scheduler": " "}, "scheduler"),
                                      ({"workers": True}, "workers"), ({"dask": "remote"}, "dask"),
                                      ({"connect_timeout": math.nan}, "connect_timeout")])
def test_api_executor_arguments_are_checked_as_the_sweeps(tmp_path, kw, name):
    """The suite's executor arguments go through the sweep's checks: a typed error naming the value,
    nothing written (a non-string scheduler was an AttributeError from the reachability check)."""
    from wdcmm_qp.suite import run_suite

    with pytest.raises(ConfigError) as ei:
        run_suite(quick=True, out=tmp_path / "out", progress=False, **kw)
    assert ei.value.name == name and not (tmp_path / "out").exists()


def test_the_time_scaled_qp_runs_in_the_suite(tmp_path):
    """The suite runs compiled by default; the time-scaled QP (its own compiled engine, each stage the
    kernel does not settle taken by the law in Python) runs instead of failing every cell, and is
    judged like the others."""
    res = run_suite(["wdcmm_qp_timescaled_limits"], ["wmsdm"], trajectories=["circle"], quick=True,
                    out=tmp_path / "s", workers=1, **QUIET)
    (rec,) = res.records.values()
    assert rec["status"] == "ok" and rec["error"] is None and rec["metrics"]["bound_violation_rad_s"] <= 1e-9
