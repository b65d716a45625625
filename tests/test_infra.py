"""The shared infrastructure: JSON encoding, atomic writes, number formatting, worker processes."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from wdcmm_qp.errors import OutputError
from wdcmm_qp.infra.files import atomic_write_text, json_text, to_jsonable, write_json
from wdcmm_qp.infra.numbers import fmt_number, fmt_percent
from wdcmm_qp.infra.parallel import PRELOAD, START_METHOD, InlineExecutor, process_pool


def test_to_jsonable_numpy_paths_and_nonfinite() -> None:
    doc = {"a": np.arange(3), "b": np.float64(0.5), "c": np.int32(7), "d": np.bool_(True), "e": (1, Path("x/y")),
           "f": [float("nan"), float("inf"), -np.inf], 3: "k"}
    out = to_jsonable(doc)
    assert out == {"a": [0, 1, 2], "b": 0.5, "c": 7, "d": True, "e": [1, "x/y"], "f": ["nan", "inf", "-inf"],
                   "3": "k"}
    assert type(out["c"]) is int and type(out["d"]) is bool
    assert to_jsonable([np.nan, 1.0], nonfinite="null") == [None, 1.0]
    assert [float(v) for v in out["f"]][1:] == [math.inf, -math.inf]  # the text reads back with float()
    assert json.loads(json_text(doc)) == out  # strict JSON: no NaN literal


def test_json_text_rejects_what_it_cannot_encode() -> None:
    with pytest.raises(TypeError):
        json_text({"x": object()})


def test_atomic_write_replaces_whole_file_and_leaves_no_temporary(tmp_path: Path) -> None:
    p = tmp_path / "sub" / "f.json"
    write_json(p, {"x": 1})
    atomic_write_text(p, "second\n")
    assert p.read_text() == "second\n"
    assert sorted(os.listdir(p.parent)) == [".wdcmm-qp-files", "f.json"]  # the file and its listing


def test_atomic_write_failure_keeps_the_old_file(tmp_path: Path) -> None:
    p = tmp_path / "f.txt"
    p.write_text("old")
    with pytest.raises(TypeError):
        atomic_write_text(p, 123)  # type: ignore[arg-type]  # fails inside the write
    assert p.read_text() == "old"
    assert sorted(os.listdir(tmp_path)) == ["f.txt"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_atomic_write_to_a_read_only_directory_is_an_output_error(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(OutputError, match="cannot write"):
            atomic_write_text(ro / "f.txt", "x")
    finally:
        ro.chmod(0o700)


def test_atomic_write_under_a_file_is_an_output_error(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="cannot write"):
        atomic_write_text(tmp_path / "file" / "f.txt", "x")


@pytest.mark.parametrize(("value", "kw", "text"), [
    (0.000123, {}, "0.000123"), (2.06e-10, {"unit": "m"}, "2.06e-10 m"), (1234.5, {}, "1.23e+03"),
    (0.0, {}, "0"), (12, {}, "12"), (np.int64(3), {}, "3"), (True, {}, "true"), (np.float32(0.5), {}, "0.5"),
    (None, {}, "n/a"), (float("nan"), {"unit": "m"}, "n/a"), (-math.inf, {}, "n/a"), (None, {"missing": "-"}, "-"),
    ("text", {}, "text"), (3.14159, {"digits": 5}, "3.1416"),
])
def test_fmt_number(value: object, kw: dict, text: str) -> None:
    assert fmt_number(value, **kw) == text


def test_fmt_percent() -> None:
    assert fmt_percent(0.834) == "83%"
    assert fmt_percent(0.125, digits=1) == "12.5%"
    assert fmt_percent(None, missing="-") == "-"


def _square(x: int) -> int:
    return x * x


def _fail(x: int) -> int:
    raise ValueError(f"bad {x}")


def test_pool_and_inline_give_the_same_results() -> None:
    assert START_METHOD in ("forkserver", "spawn")
    with process_pool(2) as pool:
        assert list(pool.map(_square, range(5))) == [0, 1, 4, 9, 16]
        with pytest.raises(ValueError, match="bad 3"):
            pool.submit(_fail, 3).result()
    inline = process_pool(1)
    assert isinstance(inline, InlineExecutor)
    assert list(inline.map(_square, range(5))) == [0, 1, 4, 9, 16]
    fut = inline.submit(_fail, 4)  # the error stays in the future, as with a pool
    with pytest.raises(ValueError, match="bad 4"):
        fut.result()


def test_outputs_get_the_usual_file_mode_not_mkstemps_0600(tmp_path) -> None:
    import os
    import stat

    from wdcmm_qp.infra.files import atomic_write_text

    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.json", "{}")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "a.json").st_mode) == 0o644


@pytest.mark.parametrize(("common", "expected"), [(True, (*PRELOAD, "json")), (False, ("json", "wdcmm_qp.simulator"))])
def test_fork_server_preload_with_or_without_the_common_modules(monkeypatch, common, expected) -> None:
    """``common=False`` preloads exactly the given modules (a command whose workers need less)."""
    from wdcmm_qp.infra import parallel

    got: list[list[str]] = []

    class Ctx:
        def set_forkserver_preload(self, mods: list[str]) -> None:
            got.append(list(mods))

    monkeypatch.setattr(parallel, "START_METHOD", "forkserver")
    monkeypatch.setattr(parallel, "_CTX", Ctx())
    monkeypatch.setattr(parallel, "_server_started", lambda: False)
    extra = ("json", "wdcmm_qp.simulator") if not common else ("json", *PRELOAD[:1])
    parallel.mp_context(extra, common=common)
    assert got == [list(expected)]
