"""The input paths as a hostile user drives them: each case was once a traceback, a hang, a wrong
success or a write outside ``--out``. Now: exit 2 and one line before anything is written (exit 3
with what was recorded where a run had started), nothing outside ``--out``, no code imported from a
data file unless the user allows it.
"""

from __future__ import annotations

import errno
import json
import os
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from wdcmm_qp.cli import main
from wdcmm_qp.errors import ConfigError, ModelError, OutputError

S = ["simulate", "--task-param", "duration=0.2"]
SWEEP = ["sweep", "--task-param", "duration=0.3", "--nu=0", "--eta=0", "--workers", "1", "--no-progress",
         "--no-plots"]


def run(argv: list[str], capsys) -> tuple[int, str]:
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, err


def refused(argv: list[str], capsys, match: str, out: Path | None = None) -> str:
    """Exit 2, one line on stderr containing ``match``; ``out`` (if given) not created."""
    rc, err = run(argv, capsys)
    assert rc == 2, err
    errors = [ln for ln in err.splitlines() if "error:" in ln]  # (a progress bar may precede it)
    assert len(errors) == 1 and errors[0].startswith("wdcmm-qp") and match in errors[0], err
    if out is not None:
        assert not out.exists(), sorted(p.name for p in out.iterdir())
    return err


# -- writes outside --out ---------------------------------------------------------------------

def test_cells_link_out_of_out_refused(tmp_path, capsys) -> None:
    out, elsewhere = tmp_path / "out", tmp_path / "else"
    out.mkdir()
    elsewhere.mkdir()
    (out / "cells").symlink_to("../else")
    refused([*SWEEP, "--out", out], capsys, "cells' is a symbolic link")
    assert list(elsewhere.iterdir()) == []
    assert sorted(p.name for p in out.iterdir()) == ["cells"]


def test_out_that_is_a_link_refused_its_parents_may_be(tmp_path, capsys) -> None:
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to("real")
    refused([*S, "--out", tmp_path / "link"], capsys, "is a symbolic link")
    refused([*SWEEP, "--out", tmp_path / "link"], capsys, "is a symbolic link")
    assert list((tmp_path / "real").iterdir()) == []
    rc, err = run([*S, "--out", tmp_path / "link" / "sub"], capsys)  # a parent that is a link is fine
    assert rc == 0, err
    assert (tmp_path / "real" / "sub" / "circle_wdcmm.json").is_file()


def test_out_subdir_never_a_link_or_a_file(tmp_path) -> None:
    from wdcmm_qp.infra.files import out_subdir

    (tmp_path / "a").symlink_to(tmp_path)
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="symbolic link"):
        out_subdir(tmp_path, "a")
    with pytest.raises(OutputError, match="not a folder"):
        out_subdir(tmp_path, "f")
    with pytest.raises(ConfigError, match="plain file name"):
        out_subdir(tmp_path, "../x")
    assert out_subdir(tmp_path, "cells").is_dir()


def test_a_lock_covers_the_subfolders(tmp_path, capsys) -> None:
    held = tmp_path / "held"
    code = textwrap.dedent(f"""
        import sys, time
        from wdcmm_qp.infra.lock import OutputLock
        with OutputLock({str(held)!r}, command="holder"):
            print("locked", flush=True)
            sys.stdin.read()
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        refused([*S, "--out", held / "cells"], capsys, "which is in use by holder", out=held / "cells")
        refused([*S, "--out", held], capsys, "is in use by holder")
    finally:
        proc.communicate("", timeout=30)
    rc, err = run([*S, "--out", held / "cells"], capsys)  # released: fine
    assert rc == 0, err


def test_long_out_component_refused(tmp_path, capsys) -> None:
    refused([*S, "--out", tmp_path / ("a" * 300)], capsys, "over the 255")
    refused([*SWEEP, "--out", tmp_path / ("a" * 300) / "b"], capsys, "over the 255")


def test_full_disk_leaves_no_lock_and_only_whole_files(tmp_path, capsys, monkeypatch) -> None:
    import wdcmm_qp.infra.lock as lock

    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device")

    out = tmp_path / "o"
    with monkeypatch.context() as m:
        m.setattr(lock.os, "pwrite", full)
        refused([*S, "--out", out], capsys, "No space left on device")
    assert not (out / lock.LOCK_NAME).exists()
    with monkeypatch.context() as m:  # the JSON's write fails: the npz before it is whole, no temporary
        m.setattr(Path, "write_text", full)
        refused([*S, "--out", out], capsys, "No space left on device")
    names = sorted(p.name for p in out.iterdir())
    assert lock.LOCK_NAME not in names and not any(n.endswith(".wdcmm-tmp") for n in names), names
    with np.load(out / "circle_wdcmm.npz") as z:
        assert len(z["t"]) == 21


# -- names and code from files ----------------------------------------------------------------

def _suite_files(tmp_path: Path, kind: str = "circle", quick_ids: str = '["c"]', duration: str = "0.2") -> Path:
    f = tmp_path / "suite.toml"
    f.write_text(textwrap.dedent(f"""
        name = "t"
        version = 1
        dt = 0.01
        [success]
        max_position_error_m = 0.01
        min_w_arm_ratio = 0.5
        wheel_velocity_rad_s = 10
        joint_velocity_rad_s = 10
        velocity_tolerance_rad_s = 0.1
        [quick]
        trajectories = {quick_ids}
        formulations = ["wdcmm"]
        robots = ["wmsdm"]
        duration = 0.2
        [home.wmsdm]
        theta0 = [0.0, 0.5, 0.5, 0.5, 0.5, 0.5]
        [[trajectory]]
        id = "c"
        kind = "{kind}"
        duration = {duration}
        phi0 = 0.0
        xy0 = [0.0, 0.0]
    """))
    return f


def test_formulation_name_from_a_file_is_confined(tmp_path) -> None:
    from wdcmm_qp.suite import make_suite_spec

    suite = _suite_files(tmp_path)
    for name in ("../../../../ESCAPED", "a/b", ".hidden"):
        f = tmp_path / "f.toml"
        f.write_text(f'name = "{name}"\nlaw = "wdcmm"\n')
        with pytest.raises(ConfigError, match="plain file name"):
            make_suite_spec([str(f)], ["wmsdm"], suite=suite)
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text('name = "x__wmsdm"\nlaw = "wdcmm"\n')
    b.write_text('name = "x"\nlaw = "wdcmm"\n')
    spec = make_suite_spec([str(a), str(b)], ["wmsdm"], suite=suite)  # distinct keys: fine
    assert len({c.key for c in spec.cells}) == 2


def test_code_in_a_suite_file_needs_allow_code(tmp_path, capsys) -> None:
    from wdcmm_qp.suite import make_suite_spec

    marker = tmp_path / "IMPORTED"
    (tmp_path / "evil.py").write_text(f"from pathlib import Path\nPath({str(marker)!r}).write_text('x')\n"
                                      "def f(t):\n    return [0.0, 0.0, 0.1 * t]\n")
    traj = tmp_path / "t.toml"
    for kind in ("evil.py:f", "os:system"):
        traj.write_text(f'[[trajectory]]\nid = "e"\nkind = "{kind}"\nduration = 0.2\nphi0 = 0.0\n'
                        "params = { start = \"shift\" }\n")
        out = tmp_path / "out"
        refused(["suite", "--trajectory", traj, "--only", "e", "--formulations", "wdcmm", "--robots", "wmsdm",
                 "--out", out, "--no-progress", "--no-plots", "--workers", "1"], capsys, "--allow-code", out=out)
        assert not marker.exists()
    traj.write_text('[[trajectory]]\nid = "e"\nkind = "evil.py:f"\nduration = 0.2\nphi0 = 0.0\n'
                    "params = { start = \"shift\" }\n")
    spec = make_suite_spec(["wdcmm"], ["wmsdm"], trajectory_files=[traj], trajectories=["e"], allow_code=True)
    assert marker.exists() and [c.key for c in spec.cells] == ["e__wdcmm__wmsdm"]


def test_quick_ids_and_numbers_of_a_suite_file(tmp_path) -> None:
    from wdcmm_qp.suite import make_suite_spec

    with pytest.raises(ConfigError, match="unknown id 'nosuch'"):
        make_suite_spec(suite=_suite_files(tmp_path, quick_ids='["nosuch"]'), quick=True)
    with pytest.raises(ConfigError, match="duration"):
        make_suite_spec(suite=_suite_files(tmp_path, duration='"1"'), quick=True)


def test_urdf_joint_cycle_is_a_model_error(tmp_path, capsys) -> None:
    urdf = tmp_path / "cycle.urdf"
    urdf.write_text(textwrap.dedent("""
        <robot name="cycle">
          <link name="base"/><link name="a"/><link name="b"/><link name="ee"/>
          <joint name="j0" type="revolute"><parent link="b"/><child link="a"/><axis xyz="0 0 1"/></joint>
          <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint>
          <joint name="j2" type="revolute"><parent link="a"/><child link="ee"/><axis xyz="0 0 1"/></joint>
        </robot>
    """))
    robot = tmp_path / "cycle.toml"
    robot.write_text(f'name = "cycle"\nurdf = "{urdf}"\nbase_frame = "base"\nee_frame = "ee"\n')
    from wdcmm_qp.robot import load_robot

    with pytest.raises(ModelError, match="form a cycle"):
        load_robot(robot)
    refused([*S, "--robot", robot, "--out", tmp_path / "o"], capsys, "form a cycle", out=tmp_path / "o")


# -- capped input files -----------------------------------------------------------------------

def test_csv_input_files(tmp_path, capsys) -> None:
    out = tmp_path / "o"
    bad = tmp_path / "p.csv"
    bad.write_bytes(b"t,x,y,z\n0,0,0,0\n\xff,1,1,1\n")
    refused(["simulate", "--task", bad, "--out", out], capsys, "line 3 is not UTF-8", out=out)
    long = tmp_path / "long.csv"
    long.write_text("t,x,y,z\n0," + "1" * 140_000 + ",0,0\n")
    refused(["simulate", "--task", long, "--out", out], capsys, "line 2 has 140006 characters", out=out)
    zero = tmp_path / "z.csv"
    zero.symlink_to("/dev/zero")
    refused(["simulate", "--task", zero, "--out", out], capsys, "character device", out=out)
    fifo, ftoml = tmp_path / "f.csv", tmp_path / "f.toml"
    os.mkfifo(fifo)
    os.mkfifo(ftoml)
    refused(["simulate", "--task", fifo, "--out", out], capsys, "is a FIFO", out=out)
    refused([*S, "--formulation", ftoml, "--out", out], capsys, "is a FIFO", out=out)
    refused(["suite", "--suite", ftoml, "--out", out], capsys, "is a FIFO", out=out)
    refused(["suite", "--trajectory", ftoml, "--out", out], capsys, "is a FIFO", out=out)


def test_input_file_size_cap(tmp_path) -> None:
    from wdcmm_qp.infra.inputs import read_input_text

    f = tmp_path / "big.toml"
    f.write_bytes(b"#" * 2000)
    with pytest.raises(ConfigError, match="over the 1000"):
        read_input_text(f, max_bytes=1000)
    assert len(read_input_text(f, max_bytes=2000)) == 2000


def test_nested_json_task_parameter(tmp_path, capsys) -> None:
    deep = "[" * 3000 + "]" * 3000
    refused([*S, "--task-param", f"xy0={deep}", "--out", tmp_path / "o"], capsys, "nested 3000 levels",
            out=tmp_path / "o")
    from wdcmm_qp.infra.inputs import json_depth

    assert json_depth('{"a": [1, "[[[", {"b": []}]}') == 4


def test_empty_formulation_file_and_bools_as_numbers(tmp_path, capsys) -> None:
    out = tmp_path / "o"
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    refused([*S, "--formulation", empty, "--out", out], capsys, "is empty", out=out)
    refused([*S, "--task-param", "theta0=[true,0,0,0,0,0]", "--out", out], capsys, "theta0", out=out)
    refused([*S, "--task-param", 'theta0=["1",0,0,0,0,0]', "--out", out], capsys, "theta0", out=out)


def test_dt_over_a_tenth_of_the_run(tmp_path, capsys) -> None:
    out = tmp_path / "o"
    refused(["simulate", "--task-param", "duration=1", "--dt", "1", "--out", out], capsys, "a tenth", out=out)
    refused(["sweep", "--task-param", "duration=1", "--dt", "0.2", "--nu=0", "--eta=0", "--out", out], capsys,
            "a tenth", out=out)


def test_options_of_another_mode_refused(tmp_path, capsys) -> None:
    out = tmp_path / "o"
    refused(["qp-experiment", "--floors", "0.5", "--out", out], capsys, "--floors applies to --damper-sweep", out=out)
    refused(["qp-experiment", "--kappas", "0.5", "--out", out], capsys, "--tolerance-sweep", out=out)


def test_scheduler_not_an_address_creates_nothing(tmp_path, capsys) -> None:
    out = tmp_path / "o"
    for bad in ("nosuch", "inproc://x", "127.0.0.1:99999"):
        refused([*SWEEP, "--scheduler", bad, "--connect-timeout", "1", "--out", out], capsys, "scheduler",
                out=out)


# -- runs whose numbers leave the doubles -----------------------------------------------------

def test_overflowing_runs_are_never_complete(tmp_path, capsys) -> None:
    out = tmp_path / "o"
    rc, err = run([*S, "--param", "nu=1e308", "--out", out], capsys)
    assert rc == 3 and "not finite" in err and len([ln for ln in err.splitlines() if "error:" in ln]) == 1, err
    doc = json.loads((out / "circle_wdcmm.json").read_text())
    assert doc["metrics"]["complete"] is False and "not finite" in doc["events"]["error"]
    rc, err = run([*S, "--formulation", "wdcmm_qp", "--param", "eta=1e308", "--out", tmp_path / "q"], capsys)
    assert rc == 3 and "not finite at eta = 1e+308" in err and "RuntimeWarning" not in err, err
    csv = tmp_path / "big.csv"
    csv.write_text("t,x,y,z\n0,0,0,0\n0.1,1e300,0,0\n0.2,0,0,0\n0.3,0,0,0\n")
    rc, err = run(["simulate", "--task", csv, "--task-param", "start=shift", "--out", tmp_path / "c"], capsys)
    assert rc == 3 and "not finite" in err, err


def test_nonfinite_metrics_not_complete() -> None:
    from wdcmm_qp.errors import NonFiniteMetrics
    from wdcmm_qp.result import SimulationResult

    n = 3
    z = np.zeros((n, 3))
    res = SimulationResult(np.arange(n) * 0.1, np.zeros((n, 8)), z, np.zeros((n, 8)), z + [[0, 0, 1e300]],
                           z - [[0, 0, 1e300]], np.ones(n), np.ones(n), np.zeros(n))
    assert not res.complete and res.metrics["complete"] is False
    with pytest.raises(NonFiniteMetrics, match="max_position_error_m"):
        res.checked()
    ok = SimulationResult(np.arange(n) * 0.1, np.zeros((n, 8)), z, np.zeros((n, 8)), z, z, np.ones(n), np.ones(n),
                          np.zeros(n))
    assert ok.checked() is ok and ok.complete


# -- module trajectories in worker processes --------------------------------------------------

def test_file_function_unpickles_in_a_fresh_process(tmp_path) -> None:
    from wdcmm_qp.trajectories import make_trajectory

    (tmp_path / "m.py").write_text("def f(t):\n    return [0.1 * t, 0.0, 0.0]\n")
    traj = make_trajectory(f"{tmp_path / 'm.py'}:f", duration=0.3, start="shift")
    blob = tmp_path / "traj.pkl"
    blob.write_bytes(pickle.dumps(traj))
    code = (f"import pickle; t = pickle.loads(open({str(blob)!r}, 'rb').read()); "
            "print(list(t.function(2.0)), t.label)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True,
                         cwd="/")
    assert out.stdout.split("]")[0] == "[0.2, 0.0, 0.0" and "m.py:f" in out.stdout


@pytest.mark.slow
def test_file_function_in_a_worker_pool(tmp_path, capsys) -> None:
    (tmp_path / "m.py").write_text("def f(t):\n    return [0.1 * t, 0.0, 0.0]\n")
    out = tmp_path / "o"
    rc, err = run(["sweep", "--task", f"{tmp_path / 'm.py'}:f", "--task-param", "duration=0.3", "--task-param",
                   "start=shift", "--nu=0,6", "--eta=0", "--workers", "2", "--no-progress", "--no-plots", "--out",
                   out], capsys)
    assert rc == 0, err
    rows = json.loads((out / "table.json").read_text())["rows"]
    assert [r["status"] for r in rows] == ["ok", "ok"]


# -- replays of damaged runs ------------------------------------------------------------------

@pytest.fixture(scope="module")
def saved_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    assert main([*S, "--out", str(out)]) == 0
    return out / "circle_wdcmm.npz"


def _damaged(tmp_path: Path, saved: Path, name: str, change) -> Path:
    z = {k: v.copy() for k, v in np.load(saved).items()}
    change(z)
    p = tmp_path / f"{name}.npz"
    np.savez(p, **z)
    return p


@pytest.mark.parametrize("name, change, match", [
    ("nan_r", lambda z: z["r"].__setitem__((3, 0), np.nan), "array r is not finite"),
    ("inf_w_arm", lambda z: z["w_arm"].__setitem__(2, np.inf), "array w_arm is not finite"),
    ("backwards", lambda z: z["t"].__setitem__(5, 0.0), "time does not increase"),
    ("complex_q", lambda z: z.__setitem__("q", z["q"] * (1 + 0j)), "complex128"),
    ("string_t", lambda z: z.__setitem__("t", z["t"].astype(str)), "not real numbers"),
])
def test_animate_refuses_a_damaged_run(tmp_path, capsys, saved_run, name, change, match) -> None:
    p = _damaged(tmp_path, saved_run, name, change)
    refused(["animate", p, "--out", tmp_path / "r.html"], capsys, match, out=tmp_path / "r.html")


def test_animate_refuses_npy_and_json_that_is_no_object(tmp_path, capsys, saved_run) -> None:
    np.save(tmp_path / "a.npy", np.zeros(3))
    os.replace(tmp_path / "a.npy", tmp_path / "a.npz")
    refused(["animate", tmp_path / "a.npz", "--out", tmp_path / "a.html"], capsys, "single .npy array")
    for text in ("[]", "null", '"x"'):
        run_copy = tmp_path / "r.npz"
        run_copy.write_bytes(saved_run.read_bytes())
        (tmp_path / "r.json").write_text(text)
        refused(["animate", run_copy, "--out", tmp_path / "r.html"], capsys, "not the JSON object of a run",
                out=tmp_path / "r.html")


def test_scheduler_that_is_no_dask_creates_nothing(tmp_path, capsys) -> None:
    import socket

    pytest.importorskip("distributed")
    with socket.socket() as srv:  # answers TCP, speaks no dask
        srv.bind(("127.0.0.1", 0))
        srv.listen(4)
        port = srv.getsockname()[1]
        out = tmp_path / "o"
        refused([*SWEEP, "--scheduler", f"127.0.0.1:{port}", "--connect-timeout", "1", "--out", out], capsys,
                "dask scheduler", out=out)


def test_resumed_suite_imports_code_only_with_the_flag_again(tmp_path, capsys) -> None:
    (tmp_path / "m.py").write_text("def f(t):\n    return [0.0, 0.0, 0.05 * t]\n")
    traj = tmp_path / "t.toml"
    traj.write_text('[[trajectory]]\nid = "m"\nkind = "m.py:f"\nduration = 0.2\nphi0 = 0.0\n'
                    'params = { start = "shift" }\n')
    out = tmp_path / "out"
    argv = ["suite", "--trajectory", traj, "--only", "m", "--formulations", "wdcmm", "--robots", "wmsdm", "--out", out,
            "--no-progress", "--no-plots", "--workers", "1", "--no-compiled"]
    rc, err = run([*argv, "--allow-code"], capsys)
    assert rc == 0, err
    cell = out / "cells" / "m__wdcmm__wmsdm.json"
    before = cell.read_bytes()
    refused(argv, capsys, "--allow-code")  # the resume asks again
    assert cell.read_bytes() == before
    rc, err = run([*argv, "--allow-code"], capsys)
    assert rc == 0 and "nothing left to compute" in err, err
