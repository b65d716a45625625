"""The on-disk kernel cache under faults: corrupted or foreign libraries, an unwritable directory,
two processes building at once, a missing or failing C compiler."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from wdcmm_qp.kernels import cache as kc

ROOT = Path(__file__).resolve().parent.parent


def _build(name: str) -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function(name, [x], [ca.vertcat(ca.sin(x[0]) * x[1], ca.sqrt(ca.fabs(x[2])))])


def _value(k: kc.Kernel) -> np.ndarray:
    return np.asarray(k.function(np.array([0.5, 2.0, -9.0]))).ravel()


EXPECTED = np.array([np.sin(0.5) * 2.0, 3.0])


@pytest.fixture(autouse=True)
def fresh_notices(monkeypatch):
    monkeypatch.setattr(kc, "_NOTICES", set())


def _in_subprocess(cache: Path, desc: dict) -> dict:
    """Load the test kernel in a fresh Python process; returns what it reports."""
    code = textwrap.dedent(f"""
        import json, sys
        import numpy as np
        sys.path.insert(0, {str(ROOT / "tests")!r})
        from test_kernel_cache import _build, _value
        from wdcmm_qp.kernels import cache as kc
        k = kc.load_kernel("unit", {desc!r}, _build, cache={str(cache)!r})
        print(json.dumps({{"cached": k.cached, "compiled": k.compiled, "value": _value(k).tolist(),
                          "lib": str(k.library)}}))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_build_once_then_load(tmp_path):
    desc = {"test": "build_once"}
    k1 = kc.load_kernel("unit", desc, _build, cache=tmp_path)
    assert k1.compiled and not k1.cached and k1.build_s > 0
    np.testing.assert_allclose(_value(k1), EXPECTED, rtol=1e-15)
    k2 = kc.load_kernel("unit", desc, _build, cache=tmp_path)
    assert k2.cached and k2.library == k1.library
    meta = json.loads(k1.library.with_suffix(".json").read_text())
    assert meta["key"] == k1.key and meta["casadi"] == ca.CasadiMeta.version()
    # another description (robot, structure) is another library
    k3 = kc.load_kernel("unit", {"test": "other"}, _build, cache=tmp_path)
    assert k3.key != k1.key and k3.library != k1.library


def test_corrupted_library_is_rebuilt(tmp_path):
    desc = {"test": "corrupted"}
    first = _in_subprocess(tmp_path, desc)
    lib = Path(first["lib"])
    data = lib.read_bytes()
    lib.write_bytes(data[: len(data) // 2])  # truncated
    k = kc.load_kernel("unit", desc, _build, cache=tmp_path)
    assert not k.cached and k.compiled
    np.testing.assert_allclose(_value(k), EXPECTED, rtol=1e-15)
    assert json.loads(lib.with_suffix(".json").read_text())["sha256"] == kc._sha256(lib)


def test_garbage_and_missing_metadata_are_rebuilt(tmp_path):
    desc = {"test": "garbage"}
    lib = Path(_in_subprocess(tmp_path, desc)["lib"])
    lib.with_suffix(".json").write_text("{not json")
    again = _in_subprocess(tmp_path, desc)
    assert not again["cached"] and again["value"] == pytest.approx(EXPECTED.tolist(), rel=1e-15)
    lib.with_suffix(".json").unlink()
    assert not _in_subprocess(tmp_path, desc)["cached"]
    assert _in_subprocess(tmp_path, desc)["cached"]


def test_foreign_library_is_rebuilt(tmp_path):
    a, b = {"test": "foreign-a"}, {"test": "foreign-b"}
    lib_a = Path(_in_subprocess(tmp_path, a)["lib"])
    lib_b = Path(_in_subprocess(tmp_path, b)["lib"])
    # the other kernel's library and metadata copied over: the key in the metadata differs
    shutil.copy(lib_a, lib_b)
    shutil.copy(lib_a.with_suffix(".json"), lib_b.with_suffix(".json"))
    assert not _in_subprocess(tmp_path, b)["cached"]
    # a foreign library with metadata forged to match it: the key embedded in the library differs
    shutil.copy(lib_a, lib_b)
    meta = json.loads(lib_b.with_suffix(".json").read_text())
    meta["sha256"] = kc._sha256(lib_b)
    lib_b.with_suffix(".json").write_text(json.dumps(meta))
    res = _in_subprocess(tmp_path, b)
    assert not res["cached"] and res["value"] == pytest.approx(EXPECTED.tolist(), rel=1e-15)
    assert f"wdcmm-kernel-key:{meta['key']}".encode() in lib_b.read_bytes()


def test_unwritable_cache_dir_compiles_into_a_temporary_dir(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache directory should be")
    cache = blocker / "kernels"
    with pytest.warns(kc.KernelNotice, match="not writable"):
        k = kc.load_kernel("unit", {"test": "unwritable"}, _build, cache=cache)
    assert k.compiled and not str(k.library).startswith(str(tmp_path))
    np.testing.assert_allclose(_value(k), EXPECTED, rtol=1e-15)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # shown once
        kc.load_kernel("unit", {"test": "unwritable-2"}, _build, cache=cache)


def test_two_processes_building_at_once_compile_once(tmp_path):
    desc = {"test": "concurrent"}
    # each process spends 1 s building the graph, so both reach the lock while the other holds it
    code = textwrap.dedent(f"""
        import json, sys, time
        sys.path.insert(0, {str(ROOT / "tests")!r})
        from test_kernel_cache import _build, _value
        from wdcmm_qp.kernels import cache as kc
        def slow(name):
            time.sleep(1.0)
            return _build(name)
        k = kc.load_kernel("unit", {desc!r}, slow, cache={str(tmp_path)!r})
        print(json.dumps({{"cached": k.cached, "value": _value(k).tolist()}}))
    """)
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=ROOT)
             for _ in range(2)]
    outs = [json.loads(p.communicate(timeout=120)[0].strip().splitlines()[-1]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert sorted(o["cached"] for o in outs) == [False, True]  # one built, the other waited and loaded
    for o in outs:
        assert o["value"] == pytest.approx(EXPECTED.tolist(), rel=1e-15)
    assert len(list(tmp_path.glob("*.so"))) == 1
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary leftovers


def test_missing_compiler_falls_back_to_the_graph(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.warns(kc.KernelNotice, match="no C compiler"):
        k = kc.load_kernel("unit", {"test": "nocc"}, _build, cache=tmp_path)
    assert not k.compiled and k.library is None
    np.testing.assert_allclose(_value(k), EXPECTED, rtol=1e-15)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kc.load_kernel("unit", {"test": "nocc-2"}, _build, cache=tmp_path)


def test_failing_compiler_message_is_shown_once(tmp_path, monkeypatch):
    cc = tmp_path / "bad-cc"
    cc.write_text("#!/bin/sh\necho 'bad-cc: simulated internal compiler error' >&2\nexit 1\n")
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    with pytest.warns(kc.KernelNotice, match="simulated internal compiler error"):
        k = kc.load_kernel("unit", {"test": "badcc"}, _build, cache=tmp_path / "c")
    assert not k.compiled
    np.testing.assert_allclose(_value(k), EXPECTED, rtol=1e-15)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kc.load_kernel("unit", {"test": "badcc-2"}, _build, cache=tmp_path / "c")
    assert not list((tmp_path / "c").glob("*.so"))


def test_key_changes_with_casadi_version(monkeypatch):
    k1 = kc.kernel_key({"a": 1})
    monkeypatch.setattr(ca.CasadiMeta, "version", lambda: "0.0.0-other")
    assert kc.kernel_key({"a": 1}) != k1


def test_default_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("WDCMM_QP_KERNEL_CACHE", str(tmp_path / "k"))
    assert kc.cache_dir() == tmp_path / "k"
    monkeypatch.delenv("WDCMM_QP_KERNEL_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert kc.cache_dir() == tmp_path / "wdcmm_qp" / "kernels"
    assert os.fspath(kc.cache_dir("x")) == "x"


def test_a_cold_compile_says_one_line(tmp_path, capsys):
    """A cold build prints one line on stderr naming the kernel, its time and the cache folder; a
    load from the cache prints nothing."""
    k = kc.load_kernel("unit", {"test": "one_line"}, _build, cache=tmp_path)
    lines = capsys.readouterr().err.splitlines()
    assert k.compiled and len(lines) == 1, lines
    assert k.name in lines[0] and str(tmp_path) in lines[0] and " s, cached in " in lines[0]
    again = kc.load_kernel("unit", {"test": "one_line"}, _build, cache=tmp_path)
    assert again.cached and capsys.readouterr().err == ""
