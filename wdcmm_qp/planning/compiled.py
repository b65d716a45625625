"""The planner's functions as generated C, compiled once and cached.

Two granularities. :func:`compiled_intervals` (the default of :func:`wdcmm_qp.planning.plan`)
compiles the function of one control interval (:func:`.nlp.interval_function`: the exact step, the
errors and w_arm at the interval's samples) with its Jacobian and the Jacobian of that (what
ipopt's Lagrangian Hessian needs, ``jac_`` and ``jac_jac_`` in CasADi's naming of an external's
derivatives); the NLP is then CasADi's graph mapping that library over the intervals. The library
depends on the robot, the control interval and the number of samples only (not on the task), its C is
about 2 MB and compiles in seconds. :func:`compiled_solver` compiles every function ipopt calls for
one whole problem (``Function.generate_dependencies``: objective, constraints, their Jacobian and the
Lagrangian's Hessian, the task's samples included): faster an iteration, but a compile of minutes per
problem.

The source's SHA-256 (with the compiler and its flags) names the library in the kernel cache
(:func:`wdcmm_qp.kernels.cache.cache_dir`), so the same functions are compiled once and loaded
afterwards, and changed functions never meet a stale library. A library is built under a temporary
name and renamed into place. A compile says so on stderr (a line when it starts, one when it ends).
Without a working C compiler the problem is solved on CasADi's graph (same problem, slower), with a
one-line :class:`~wdcmm_qp.kernels.cache.KernelNotice`.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca

from ..kernels.cache import COMPILE_TIMEOUT_S, cache_dir, compiler, notice


def _say(line: str) -> None:
    """One line on stderr (the start and end of a compile, as the kernels say theirs)."""
    print(f"wdcmm-qp: {line}", file=sys.stderr, flush=True)


#: Compiler flags of the planner's libraries. -O1: on the V (load 8-10), a 184 s compile of the whole NLP and
#: about 0.3 s an ipopt iteration, against -O0's 79 s and about 1.5 s; -O2 was not tried.
PLAN_CFLAGS = ("-O1", "-fPIC", "-shared")

_NOT_BUILT: dict[str, Any] = {"compiled": False, "cached": False, "compile_time_s": 0.0, "library": ""}


def _library(name: str, write: Callable[[Path], Path], what: str, cache: str | Path | None
             ) -> tuple[Path | None, dict[str, Any]]:
    """The cached library of the C that ``write(tmp_dir)`` generates (its path), compiled if missing; and what was
    done. None (and a notice) where the cache is not writable or the compile fails."""
    d = cache_dir(cache)
    t0 = time.perf_counter()
    try:
        d.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}_", dir=d))
    except OSError as exc:
        notice(f"planner: kernel cache {str(d)!r} not writable ({exc}); solving on CasADi's graph")
        return None, dict(_NOT_BUILT)
    try:
        src = write(tmp)
        digest = hashlib.sha256(src.read_bytes() + " ".join((*compiler(), *PLAN_CFLAGS)).encode()).hexdigest()[:24]
        lib = d / f"{name}_{digest}.so"
        cached = lib.is_file()
        if not cached:
            so = tmp / f"{name}.so"
            _say(f"compiling {what} to C into {str(d)!r} (once; later runs load it) ...")
            try:
                proc = subprocess.run([*compiler(), *PLAN_CFLAGS, str(src), "-o", str(so), "-lm"], capture_output=True,
                                      text=True, timeout=COMPILE_TIMEOUT_S)
                failed = proc.returncode != 0
                why = (proc.stderr or proc.stdout).strip().splitlines()[:1]
            except (OSError, subprocess.TimeoutExpired) as exc:
                failed, why = True, [str(exc)]
            if failed:
                _say(f"compiling {what} failed after {time.perf_counter() - t0:.1f} s")
                notice(f"planner: {what} could not be compiled ({' '.join(why)}); solving on CasADi's graph")
                return None, dict(_NOT_BUILT)
            os.replace(so, lib)
            _say(f"compiled {what} in {time.perf_counter() - t0:.1f} s: {lib}")
        return lib, {"compiled": True, "cached": cached, "compile_time_s": time.perf_counter() - t0,
                     "library": str(lib)}
    finally:
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()


def compiled_solver(name: str, nlp: dict[str, Any], opts: dict[str, Any], *,
                    cache: str | Path | None = None) -> tuple[Any, dict[str, Any]]:
    """``nlpsol(name, "ipopt", nlp, opts)`` on the whole problem compiled to C (cached), and what was done.

    Returns:
        The solver, and ``{"compiled": bool, "cached": bool, "compile_time_s": float, "library": str}``.
    """
    graph = ca.nlpsol(name, "ipopt", nlp, opts)

    def write(tmp: Path) -> Path:
        cwd = os.getcwd()
        os.chdir(tmp)  # generate_dependencies writes into the working directory
        try:
            graph.generate_dependencies(f"{name}.c")
        finally:
            os.chdir(cwd)
        return tmp / f"{name}.c"

    lib, build = _library(name, write, "the plan's NLP", cache)
    return (graph if lib is None else ca.nlpsol(name, "ipopt", str(lib), opts)), build


def compiled_intervals(F: ca.Function, *, cache: str | Path | None = None) -> tuple[ca.Function, dict[str, Any]]:
    """``F`` (one control interval's function) with its Jacobian and the Jacobian's Jacobian compiled to C
    (cached), loaded as a CasADi external of the same name; ``F`` itself where it cannot be compiled.

    Returns:
        The function, and ``{"compiled": bool, "cached": bool, "compile_time_s": float, "library": str}``.
    """
    J1 = F.jacobian()
    J2 = J1.jacobian()

    def write(tmp: Path) -> Path:
        cg = ca.CodeGenerator(f"{F.name()}.c")
        for f in (F, J1, J2):
            cg.add(f)
        cg.generate(f"{tmp}{os.sep}")
        return tmp / f"{F.name()}.c"

    lib, build = _library(F.name(), write, "the plan's interval functions", cache)
    return (F if lib is None else ca.external(F.name(), str(lib))), build
