"""The planner's NLP functions as generated C, compiled once and cached.

CasADi generates the C of every function ipopt calls (objective, constraints, their Jacobian and
the Lagrangian's Hessian: ``Function.generate_dependencies``); the source's SHA-256 names the
library in the kernel cache (:func:`wdcmm_qp.kernels.cache.cache_dir`), so the same problem (robot,
task samples, weights, limits) is compiled once and loaded afterwards, and a changed problem never
meets a stale library. The library is built under a temporary name and renamed into place.
A compile says so on stderr (a line when it starts, one when it ends). Without a working C compiler
the problem is solved on CasADi's graph (same problem, slower), with a one-line
:class:`~wdcmm_qp.kernels.cache.KernelNotice`.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import casadi as ca

from ..kernels.cache import COMPILE_TIMEOUT_S, cache_dir, compiler, notice


def _say(line: str) -> None:
    """One line on stderr (the start and end of a compile, as the kernels say theirs)."""
    print(f"wdcmm-qp: {line}", file=sys.stderr, flush=True)


#: Compiler flags of the planner's libraries. -O1: on the V (load 8-10), a 184 s compile and about 0.3 s an
#: ipopt iteration, against -O0's 79 s and about 1.5 s; -O2 was not tried.
PLAN_CFLAGS = ("-O1", "-fPIC", "-shared")


def compiled_solver(name: str, nlp: dict[str, Any], opts: dict[str, Any], *,
                    cache: str | Path | None = None) -> tuple[Any, dict[str, Any]]:
    """``nlpsol(name, "ipopt", nlp, opts)`` on compiled C (cached), and what was done.

    Returns:
        The solver, and ``{"compiled": bool, "cached": bool, "compile_time_s": float, "library": str}``.
    """
    graph = ca.nlpsol(name, "ipopt", nlp, opts)
    d = cache_dir(cache)
    t0 = time.perf_counter()
    try:
        d.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}_", dir=d))
    except OSError as exc:
        notice(f"planner: kernel cache {str(d)!r} not writable ({exc}); solving on CasADi's graph")
        return graph, {"compiled": False, "cached": False, "compile_time_s": 0.0, "library": ""}
    try:
        cwd = os.getcwd()
        os.chdir(tmp)  # generate_dependencies writes into the working directory
        try:
            graph.generate_dependencies(f"{name}.c")
        finally:
            os.chdir(cwd)
        src = tmp / f"{name}.c"
        digest = hashlib.sha256(src.read_bytes() + " ".join((*compiler(), *PLAN_CFLAGS)).encode()).hexdigest()[:24]
        lib = d / f"{name}_{digest}.so"
        cached = lib.is_file()
        if not cached:
            so = tmp / f"{name}.so"
            _say(f"compiling the plan's NLP to C into {str(d)!r} (once per problem; later runs load it) ...")
            try:
                proc = subprocess.run([*compiler(), *PLAN_CFLAGS, str(src), "-o", str(so), "-lm"], capture_output=True,
                                      text=True, timeout=COMPILE_TIMEOUT_S)
                failed = proc.returncode != 0
                why = (proc.stderr or proc.stdout).strip().splitlines()[:1]
            except (OSError, subprocess.TimeoutExpired) as exc:
                failed, why = True, [str(exc)]
            if failed:
                _say(f"compiling the plan's NLP failed after {time.perf_counter() - t0:.1f} s")
                notice(f"planner: the NLP could not be compiled ({' '.join(why)}); solving on CasADi's graph")
                return graph, {"compiled": False, "cached": False, "compile_time_s": 0.0, "library": ""}
            os.replace(so, lib)
            _say(f"compiled the plan's NLP in {time.perf_counter() - t0:.1f} s: {lib}")
        solver = ca.nlpsol(name, "ipopt", str(lib), opts)
        return solver, {"compiled": True, "cached": cached, "compile_time_s": time.perf_counter() - t0,
                        "library": str(lib)}
    finally:
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()
