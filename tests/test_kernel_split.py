"""A generated C file split into translation units (wdcmm_qp.kernels.split_c) compiles, links and
computes what the CasADi graph computes; a file without leaf functions stays whole."""

from __future__ import annotations

import os
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from wdcmm_qp.kernels import split_c


def _graph() -> ca.Function:
    x = ca.SX.sym("x", 4)
    a = ca.Function("a", [x], [ca.vertcat(ca.fmax(ca.sin(x[0]) * x[1], ca.fabs(x[2])), ca.sumsqr(x))])
    b = ca.Function("b", [x], [ca.vertcat(ca.fmin(x[3], ca.sqrt(ca.fabs(x[0]))), ca.if_else(x[1] > 0, x[2], -x[2]))])
    y = ca.MX.sym("y", 4)
    return ca.Function("two", [y], [ca.vertcat(a(y), b(y * 2.0) + a(-y))])


@pytest.mark.skipif(shutil.which(os.environ.get("CC") or "cc") is None, reason="no C compiler")
def test_split_units_compute_what_the_graph_computes(tmp_path, monkeypatch):
    monkeypatch.setattr(split_c, "MIN_LINES", 1)
    f = _graph()
    cg = ca.CodeGenerator("two.c", {"with_header": False})
    cg.add(f)
    cg.generate(str(tmp_path) + os.sep)
    units = split_c.split_source((tmp_path / "two.c").read_text(), 2)
    assert len(units) == 3  # the main unit and one unit per leaf
    assert all("hidden" in u for u in units[1:])
    objs = []
    cc = (os.environ.get("CC") or "cc").split()
    for k, u in enumerate(units):
        src = tmp_path / f"u{k}.c"
        src.write_text(u)
        objs.append(str(tmp_path / f"u{k}.o"))
        subprocess.run([*cc, "-O1", "-fPIC", "-c", str(src), "-o", objs[-1]], check=True, capture_output=True)
    so = tmp_path / "two.so"
    subprocess.run([*cc, "-shared", *objs, "-o", str(so), "-lm"], check=True, capture_output=True)
    ext = ca.external("two", str(so))
    for x in (np.array([0.3, -1.2, 2.0, 0.5]), np.array([-2.0, 0.7, -0.1, 4.0])):
        assert np.array_equal(np.array(ext(x)).ravel(), np.array(f(x)).ravel())


def test_a_file_without_leaves_stays_whole():
    text = "#include <math.h>\nint main(void) { return 0; }\n"
    assert split_c.split_source(text, 4) == [text]


@pytest.mark.skipif(shutil.which(os.environ.get("CC") or "cc") is None, reason="no C compiler")
@pytest.mark.parametrize("refuse_units", [False, True])
def test_load_kernel_builds_split_or_whole(tmp_path, monkeypatch, refuse_units):
    """Through the cache: the split build gives the graph's values; a compiler that refuses the
    units (here: any ``-c``) gets the whole file instead, and the kernel is still compiled."""
    from wdcmm_qp.kernels import cache as kc

    monkeypatch.setattr(split_c, "MIN_LINES", 1)
    monkeypatch.setattr(kc, "SPLIT_LINES", 0)
    monkeypatch.setattr(kc, "_units", lambda: 2)
    real = shutil.which(os.environ.get("CC") or "cc")
    if refuse_units:
        cc = tmp_path / "cc.sh"
        log = tmp_path / "calls"
        cc.write_text(f'#!/bin/sh\necho "$@" >> {log}\nfor a in "$@"; do [ "$a" = "-c" ] && exit 1; done\n'
                      f'exec {real} "$@"\n')
        cc.chmod(0o755)
        monkeypatch.setenv("CC", str(cc))
    f = _graph()
    k = kc.load_kernel("split_test", {"test": "split", "refuse": refuse_units},
                       lambda name: ca.Function(name, f.mx_in(), f.call(f.mx_in())), cache=tmp_path / "c")
    assert k.compiled and k.library is not None
    x = np.array([0.3, -1.2, 2.0, 0.5])
    assert np.array_equal(np.array(k.function(x)).ravel(), np.array(f(x)).ravel())
    if refuse_units:
        calls = (tmp_path / "calls").read_text().splitlines()
        assert any(" -c " in c for c in calls) and " -c " not in calls[-1]  # units tried, then the whole file
