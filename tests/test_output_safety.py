"""Outputs never clobber or escape: one writer per directory (lock), files replaced only if
wdcmm-qp wrote them (manifest), no writing through symbolic links, plain run names, atomic writes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from wdcmm_qp import ConfigError, OutputError
from wdcmm_qp.infra.files import (
    TMP_MARK,
    atomic_path,
    atomic_write_text,
    check_out_dir,
    ensure_out_dir,
    plain_name,
    remove_temporaries,
)
from wdcmm_qp.infra.lock import LOCK_NAME, OutputLock
from wdcmm_qp.infra.manifest import MANIFEST_NAME, listed, record, remove_listed

ROOT = Path(__file__).resolve().parent.parent


def _holder(directory: Path, seconds: float) -> subprocess.Popen:
    """A process holding the lock on ``directory`` for ``seconds`` (prints 'locked' once it holds it)."""
    code = textwrap.dedent(f"""
        import sys, time
        from wdcmm_qp.infra.lock import OutputLock
        with OutputLock({str(directory)!r}, command="test holder"):
            print("locked", flush=True)
            time.sleep({seconds})
    """)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    assert p.stdout is not None and p.stdout.readline().strip() == "locked"
    return p


# ---------------------------------------------------------------------------------------------
# the lock

def test_second_writer_is_refused_with_the_holders_pid(tmp_path: Path) -> None:
    p = _holder(tmp_path / "out", 30)
    try:
        with pytest.raises(OutputError, match=rf"in use by test holder \(pid {p.pid}\)"):
            OutputLock(tmp_path / "out", command="second").acquire()
    finally:
        p.kill()
        p.wait()
    # the holder died (SIGKILL, no clean-up): its lock file is left, and taken over
    assert json.loads((tmp_path / "out" / LOCK_NAME).read_text())["pid"] == p.pid
    with OutputLock(tmp_path / "out", command="third") as lock:
        assert lock.took_over is not None and lock.took_over["pid"] == p.pid
        assert json.loads((tmp_path / "out" / LOCK_NAME).read_text())["pid"] == os.getpid()
    assert not (tmp_path / "out" / LOCK_NAME).exists()  # released: removed


def test_a_stale_lock_file_naming_a_dead_pid_is_taken_over(tmp_path: Path) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    d = tmp_path / "out"
    d.mkdir()
    (d / LOCK_NAME).write_text(json.dumps({"pid": dead.pid, "command": "wdcmm-qp sweep"}))
    with OutputLock(d) as lock:
        assert lock.took_over == {"pid": dead.pid, "command": "wdcmm-qp sweep"}


def test_the_lock_nests_within_one_process(tmp_path: Path) -> None:
    with OutputLock(tmp_path) as a:
        with OutputLock(tmp_path):
            assert (tmp_path / LOCK_NAME).exists()
        assert (tmp_path / LOCK_NAME).exists()  # the outer one still holds it
        assert a.took_over is None
    assert not (tmp_path / LOCK_NAME).exists()


RACE = textwrap.dedent("""
    import json, os, sys, time
    from pathlib import Path
    from wdcmm_qp.errors import OutputError
    from wdcmm_qp.infra.lock import OutputLock
    base, me, other, n = Path(sys.argv[1]), sys.argv[2], sys.argv[3], int(sys.argv[4])

    def wait_for(path):
        deadline = time.time() + 60.0
        while not path.exists():
            if time.time() > deadline:
                raise SystemExit(f"timed out waiting for {path}")
            time.sleep(0.001)

    out = []
    for i in range(n):
        (base / f"ready{i}.{me}").touch()      # a barrier: both try at about the same instant
        wait_for(base / f"ready{i}.{other}")
        try:
            with OutputLock(base / f"trial{i}", command="racer"):
                (base / f"tried{i}.{me}").touch()
                wait_for(base / f"tried{i}.{other}")   # hold the lock until the other has tried
            out.append("ok")
        except OutputError as exc:
            (base / f"tried{i}.{me}").touch()
            out.append(str(exc))
    print(json.dumps(out))
""")


def test_two_writers_racing_for_one_directory_one_is_refused_in_each_of_20_trials(tmp_path: Path) -> None:
    """Two processes try to lock one directory at once, 20 times. The holder keeps the lock until
    the other has tried, so the outcome does not depend on scheduling: exactly one may win."""
    n = 20
    procs = [subprocess.Popen([sys.executable, "-c", RACE, str(tmp_path), me, other, str(n)],
                              stdout=subprocess.PIPE, text=True, cwd=ROOT)
             for me, other in (("a", "b"), ("b", "a"))]
    outs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    results = [json.loads(o) for o in outs]
    for i in range(n):
        a, b = results[0][i], results[1][i]
        assert sorted([a == "ok", b == "ok"]) == [False, True], f"trial {i}: {a!r} / {b!r}"
        refused, winner = (a, procs[1]) if b == "ok" else (b, procs[0])
        assert f"(pid {winner.pid})" in refused, refused


# ---------------------------------------------------------------------------------------------
# the manifest: replace only what wdcmm-qp wrote, delete only that

def test_a_file_wdcmm_qp_did_not_write_is_never_replaced(tmp_path: Path) -> None:
    mine = tmp_path / "table.csv"
    mine.write_text("my notes")
    with pytest.raises(OutputError, match="not written by wdcmm-qp"):
        atomic_write_text(mine, "x")
    assert mine.read_text() == "my notes"
    ours = tmp_path / "summary.md"
    atomic_write_text(ours, "first")
    atomic_write_text(ours, "second")  # listed: replaced
    assert ours.read_text() == "second" and listed(tmp_path) == {"summary.md"}


def test_a_symlink_at_a_target_is_refused_and_its_target_untouched(tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    link = tmp_path / "out" / "run.json"
    link.parent.mkdir()
    link.symlink_to(victim)
    record(link)  # even a listed name is not written through a link
    with pytest.raises(OutputError, match="symbolic link"):
        atomic_write_text(link, "x")
    assert victim.read_text() == "precious" and link.is_symlink()


def test_a_run_is_not_saved_through_a_symlink(tmp_path: Path) -> None:
    from wdcmm_qp import simulate
    from wdcmm_qp.trajectories import CircleTrajectory

    res = simulate("wmsdm", "wdcmm", CircleTrajectory(duration=0.05), dt=0.01)
    victim = tmp_path / "victim.npz"
    victim.write_bytes(b"precious")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "r.npz").symlink_to(victim)
    with pytest.raises(OutputError, match="symbolic link"):
        res.save(tmp_path / "out", "r")
    assert victim.read_bytes() == b"precious" and not (tmp_path / "out" / "r.json").exists()
    res.save(tmp_path / "out", "s")
    assert sorted(listed(tmp_path / "out")) == ["s.json", "s.npz"]


def test_remove_listed_deletes_only_listed_owned_files(tmp_path: Path) -> None:
    for name in ("a.json", "b.json", "keep.png"):
        atomic_write_text(tmp_path / name, name)
    (tmp_path / "my_notes.json").write_text("mine")
    (tmp_path / "elsewhere.txt").write_text("target")
    os.unlink(tmp_path / "b.json")
    (tmp_path / "b.json").symlink_to(tmp_path / "elsewhere.txt")  # a listed name now a link: kept
    gone = remove_listed(tmp_path, lambda n: n.endswith(".json"))
    assert gone == [tmp_path / "a.json"]
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == \
        ["b.json", "elsewhere.txt", "keep.png", "my_notes.json"]
    assert listed(tmp_path) == {"b.json", "keep.png"}


def test_a_damaged_manifest_line_lists_nothing(tmp_path: Path) -> None:
    atomic_write_text(tmp_path / "a.txt", "a")
    with open(tmp_path / MANIFEST_NAME, "a") as fh:
        fh.write('{"not": "a name"}\n[1, 2\n"b.txt"\n')
    assert listed(tmp_path) == {"a.txt", "b.txt"}


def test_sweep_overwrite_keeps_the_users_files(tmp_path: Path) -> None:
    from wdcmm_qp.sweep import run_sweep

    out = tmp_path / "sw"
    kw = dict(task_params={"duration": 0.3}, workers=1, progress=False, log=lambda m: None, out=out)
    run_sweep("circle", "wdcmm", "0,6", "0", **kw)  # type: ignore[arg-type]
    (out / "cells" / "my_notes.json").write_text("mine")
    (out / "heatmap_mine.png").write_bytes(b"mine")
    run_sweep("circle", "wdcmm", "0,3", "0", overwrite=True, **kw)  # type: ignore[arg-type]
    assert (out / "cells" / "my_notes.json").read_text() == "mine"
    assert (out / "heatmap_mine.png").read_bytes() == b"mine"
    assert json.loads((out / "sweep.json").read_text())["spec"]["nu"] == [0.0, 3.0]


# ---------------------------------------------------------------------------------------------
# directories, names, temporaries

def test_the_write_probe_never_touches_an_existing_file(tmp_path: Path) -> None:
    (tmp_path / ".wdcmm_write_test").write_text("mine")
    ensure_out_dir(tmp_path)
    assert (tmp_path / ".wdcmm_write_test").read_text() == "mine"
    assert sorted(os.listdir(tmp_path)) == [".wdcmm_write_test"]


def test_check_out_dir_creates_nothing(tmp_path: Path) -> None:
    check_out_dir(tmp_path / "a" / "b")
    assert not (tmp_path / "a").exists()
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputError, match="not a directory"):
        check_out_dir(tmp_path / "f" / "b")


@pytest.mark.parametrize("name", ["../b", "/abs/p", "a/b", "a\\b", ".hidden", "..", ".", "", "  ", "a\0b",
                                  "x" * 201, 5, None])
def test_run_names_are_plain_file_names(name: object) -> None:
    with pytest.raises(ConfigError, match="plain file name"):
        plain_name(name, "--name")


def test_plain_names_pass() -> None:
    assert plain_name("circle_wdcmm-2.v1", "--name") == "circle_wdcmm-2.v1"


def test_atomic_path_keeps_the_suffix_and_leaves_no_temporary_on_failure(tmp_path: Path) -> None:
    target = tmp_path / "r.npz"
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.endswith(TMP_MARK + ".npz")
        np.savez_compressed(tmp, x=np.arange(3))
    assert np.load(target)["x"].tolist() == [0, 1, 2]
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("killed")
    assert np.load(target)["x"].tolist() == [0, 1, 2]
    assert sorted(os.listdir(tmp_path)) == [MANIFEST_NAME, "r.npz"]


def test_remove_temporaries_removes_only_marked_names(tmp_path: Path) -> None:
    (tmp_path / f".a.json.x1{TMP_MARK}.json").write_text("")
    (tmp_path / ".notes.tmp").write_text("mine")
    remove_temporaries(tmp_path)
    assert sorted(os.listdir(tmp_path)) == [".notes.tmp"]
