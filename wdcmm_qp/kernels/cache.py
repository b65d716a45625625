"""Compile CasADi functions to C once and keep the shared libraries in an on-disk cache.

A kernel is identified by a key: the SHA-256 of its description (robot, formulation structure,
kernel kind; given by the caller), the CasADi version, the source of this package (so a change of
the generated mathematics never meets a stale library), the compiler command and the machine.
The library ``<name>_<key>.so`` sits beside ``<name>_<key>.json`` (key and the library's SHA-256).

* Loading checks the digest and the key embedded in the library (the string returned by its
  ``<name>_kernel_key()``), on the file's bytes before it is opened: a corrupted, truncated or
  foreign library is rebuilt, never loaded. A library is never rewritten in place.
* Building takes an exclusive lock (``fcntl.flock`` on ``<name>_<key>.lock``) and re-checks, so two
  processes building the same kernel at once compile it once; files are written under temporary
  names and renamed into place (``os.replace``), so a reader never sees half a library.
* An unwritable cache directory: the kernel is compiled into a private temporary directory (not
  cached), with a one-line notice.
* No C compiler, or a failing one: the CasADi graph is used (same results, slower), with a
  one-line notice carrying the compiler's message, shown once per reason.
* A compile (seconds a kernel) says so on stderr in one line when it ends: which kernel, how long
  it took, where it is cached (or that it failed, after how long).
* A large generated file is split into translation units compiled in parallel, one per core up to
  :data:`MAX_UNITS` (:mod:`.split_c`: the big straight-line functions in their own units), and
  linked into the one library; the unit count is part of the key.

Cache directory: the ``cache_dir`` argument, else ``$WDCMM_QP_KERNEL_CACHE``, else
``$XDG_CACHE_HOME/wdcmm_qp/kernels`` (``~/.cache/wdcmm_qp/kernels``). Compiler: ``$CC`` or ``cc``.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

CFLAGS = ("-O2", "-fPIC", "-shared")
#: Most translation units a kernel is compiled in at once (the generated file split, :mod:`.split_c`).
MAX_UNITS = 4
#: Generated files shorter than this many lines are compiled whole.
SPLIT_LINES = 3000
COMPILE_TIMEOUT_S = 600.0
_NOTICES: set[str] = set()


class KernelNotice(UserWarning):
    """A compiled kernel is not available as asked (graph fallback, uncached build)."""


def notice(message: str, once: str | None = None) -> None:
    """Warn (category :class:`KernelNotice`) once per ``once`` key (default: the message)."""
    key = once or message
    if key not in _NOTICES:
        _NOTICES.add(key)
        warnings.warn(message, KernelNotice, stacklevel=3)


def _say(line: str) -> None:
    """One line on stderr (the start and end of a compile)."""
    print(f"wdcmm-qp: {line}", file=sys.stderr, flush=True)


def _compile_reported(name: str, key: str, f: ca.Function, extra_c: str, out_dir: Path, lib: Path,
                      flags: tuple[str, ...], graph_s: float) -> Path:
    """:func:`_compile`, with one line on stderr when it ends: the kernel, how long it took (the
    CasADi graph included) and where it is cached; or that it failed, after how long."""
    t0 = time.perf_counter()
    try:
        path = _compile(name, key, f, extra_c, out_dir, lib, flags)
    except (_CompileError, OSError):
        _say(f"compiling kernel {name} to C failed after {time.perf_counter() - t0 + graph_s:.1f} s")
        raise
    _say(f"compiled kernel {name} to C in {time.perf_counter() - t0 + graph_s:.1f} s, cached in {str(out_dir)!r} "
         "(once: later runs load it from there)")
    return path


def cache_dir(path: str | Path | None = None) -> Path:
    """The cache directory in use (see module docstring)."""
    if path is not None:
        return Path(path)
    env = os.environ.get("WDCMM_QP_KERNEL_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "wdcmm_qp" / "kernels"


def compiler() -> list[str]:
    """The C compiler command (``$CC`` split on spaces, default ``cc``)."""
    return (os.environ.get("CC") or "cc").split()


@functools.cache
def _source_digest() -> str:
    h = hashlib.sha256()
    for f in sorted(Path(__file__).parent.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def kernel_key(description: dict[str, Any]) -> str:
    """The cache key of a kernel described by ``description`` (JSON-serialisable)."""
    doc = {"description": description, "casadi": ca.CasadiMeta.version(), "source": _source_digest(),
           "compiler": compiler(), "cflags": CFLAGS, "units": _units(), "machine": platform.machine()}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:24]


def _units() -> int:
    """Extra translation units a large kernel is split into (one per core, at most MAX_UNITS)."""
    return max(1, min(MAX_UNITS, os.cpu_count() or 1))


def _run_compiler(src: Path, so: Path, flags: tuple[str, ...]) -> None:
    """Compile ``src`` into the shared library ``so``: whole, or split into units compiled in
    parallel and linked (module docstring; a split build the compiler refuses is retried whole);
    raises :class:`_CompileError` with the compiler's message."""
    from .split_c import split_source

    text = src.read_text()
    units = split_source(text, _units()) if text.count("\n") >= SPLIT_LINES and _units() > 1 else [text]
    if len(units) > 1:
        try:
            _build_units(src, so, flags, units)
            return
        except _CompileTimeout:
            raise
        except _CompileError:
            pass
    _build_units(src, so, flags, [text])


def _build_units(src: Path, so: Path, flags: tuple[str, ...], units: list[str]) -> None:
    """:func:`_run_compiler` for the given units (one: ``src`` itself)."""
    cc = compiler()
    libs = [f for f in flags if f.startswith(("-l", "-L")) or not f.startswith("-")]  # link only
    opts = [f for f in flags if f not in libs]  # -I, -D, -fopenmp, ...: compile and link
    if len(units) == 1:
        cmds = [[*cc, *CFLAGS, str(src), "-o", str(so), *flags, "-lm"]]
    else:
        objs = []
        cmds = []
        for k, u in enumerate(units):
            part = src.with_name(f"{src.stem}_{k}.c")
            part.write_text(u)
            objs.append(str(part.with_suffix(".o")))
            cmds.append([*cc, *[f for f in CFLAGS if f != "-shared"], "-c", str(part), "-o", objs[-1], *opts])
    t_end = time.monotonic() + COMPILE_TIMEOUT_S
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for c in cmds]
    try:
        outs = [p.communicate(timeout=max(1.0, t_end - time.monotonic()))[0] for p in procs]
    except subprocess.TimeoutExpired as exc:
        for p in procs:
            p.kill()
            p.wait()
        raise _CompileTimeout([f"no result within {COMPILE_TIMEOUT_S:g} s"]) from exc
    for p, out in zip(procs, outs, strict=True):
        if p.returncode != 0:
            raise _CompileError(out.strip().splitlines()[:3])
    if len(units) > 1:
        try:
            proc = subprocess.run([*cc, "-shared", *objs, "-o", str(so), *opts, *libs, "-lm"], capture_output=True,
                                  text=True, timeout=max(1.0, t_end - time.monotonic()))
        except subprocess.TimeoutExpired as exc:
            raise _CompileTimeout([f"no result within {COMPILE_TIMEOUT_S:g} s"]) from exc
        if proc.returncode != 0:
            raise _CompileError((proc.stderr or proc.stdout).strip().splitlines()[:3])


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass
class Kernel:
    """A loaded kernel.

    Attributes:
        name: function name. key: cache key. function: the CasADi function (external or graph).
        library: path of the shared library (None for the graph fallback).
        compiled: True when ``function`` runs generated C.
        build_s: time spent generating and compiling in this process [s] (0 when loaded from cache).
        cached: True when it was loaded from the cache without building.
    """

    name: str
    key: str
    function: ca.Function
    library: Path | None
    compiled: bool
    build_s: float = 0.0
    cached: bool = False


def _valid(lib: Path, meta: Path, key: str) -> bool:
    """The library exists, matches the digest recorded beside it and embeds our key (checked on
    the bytes, before anything is loaded: a library is only ever opened once it is known good)."""
    try:
        doc = json.loads(meta.read_text())
        data = lib.read_bytes()
    except (OSError, ValueError):
        return False
    return (isinstance(doc, dict) and doc.get("key") == key and doc.get("sha256") == hashlib.sha256(data).hexdigest()
            and f"wdcmm-kernel-key:{key}".encode() in data)


def _compile(name: str, key: str, f: ca.Function, extra_c: str, out_dir: Path, lib: Path,
             flags: tuple[str, ...] = ()) -> Path:
    """Generate C for ``f`` (+ ``extra_c`` and the key symbol), compile (with the extra ``flags``:
    include paths, libraries) into a temporary directory inside ``out_dir``, rename into
    ``out_dir``; returns the library path."""
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}_", dir=out_dir))
    try:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(f)
        cg.generate(str(tmp) + os.sep)
        src = tmp / f"{name}.c"
        with src.open("a") as fh:
            fh.write(f"\nCASADI_SYMBOL_EXPORT const char* {name}_kernel_key(void) "
                     f'{{ return "wdcmm-kernel-key:{key}"; }}\n')
            fh.write(extra_c)
        so = tmp / f"{name}.so"
        _run_compiler(src, so, flags)
        meta = lib.with_suffix(".json")
        meta_tmp = tmp / "meta.json"
        meta_tmp.write_text(json.dumps({"key": key, "sha256": _sha256(so), "name": name,
                                        "casadi": ca.CasadiMeta.version(), "compiler": compiler(),
                                        "date": time.strftime("%Y-%m-%dT%H:%M:%S")}))
        os.replace(so, lib)
        os.replace(meta_tmp, meta)
        return lib
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


class _CompileError(Exception):
    pass


class _CompileTimeout(_CompileError):
    pass


def _writable(d: Path) -> str | None:
    """None if ``d`` can hold the cache, else the reason."""
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe = Path(tempfile.mkstemp(prefix=".probe_", dir=d)[1])
        probe.unlink()
    except OSError as exc:
        return str(exc)
    return None


def load_kernel(base: str, description: dict[str, Any], build: Callable[[str], ca.Function], *,
                extra_c: Callable[[str], str] | None = None, flags: tuple[str, ...] = (),
                cache: str | Path | None = None) -> Kernel:
    """The kernel ``base`` for ``description``: from the cache, else built by ``build(name)`` and
    compiled (see module docstring for the faults handled).

    Args:
        base: start of the C identifier; the function is named ``<base>_<key prefix>`` (distinct
            libraries never export the same symbol).
        description: what identifies the kernel (robot, structure, kind), JSON-serialisable.
        build: makes the CasADi function of the given name (called only when the cache has no
            valid library).
        extra_c: C code appended to the generated source for the given function name (drivers).
        flags: extra compiler arguments (include paths, libraries to link); part of the key.
        cache: cache directory (default: see :func:`cache_dir`).
    """
    key = kernel_key({**description, "flags": list(flags)} if flags else description)
    name = f"{base}_{key[:16]}"
    d = cache_dir(cache)
    lib, meta = d / f"{base}_{key}.so", d / f"{base}_{key}.json"
    if _valid(lib, meta, key):
        return Kernel(name, key, ca.external(name, str(lib)), lib, True, cached=True)
    t0 = time.perf_counter()
    f = build(name)
    graph_s = time.perf_counter() - t0
    if shutil.which(compiler()[0]) is None:
        notice(f"wdcmm-qp: no C compiler ({' '.join(compiler())!r} not found); kernels run on the CasADi "
               "graph (same results, slower)", once="no-compiler")
        return Kernel(name, key, f, None, False, build_s=time.perf_counter() - t0)
    reason = _writable(d)
    try:
        if reason is not None:
            notice(f"wdcmm-qp: kernel cache {str(d)!r} is not writable ({reason}); compiling into a "
                   "temporary directory (not cached)", once=f"unwritable:{d}")
            tmpd = Path(tempfile.mkdtemp(prefix="wdcmm_kernels_"))
            lib = _compile_reported(name, key, f, extra_c(name) if extra_c else "", tmpd, tmpd / lib.name, flags,
                                    graph_s)
        else:
            with (d / f"{base}_{key}.lock").open("a") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)
                if _valid(lib, meta, key):  # built by another process meanwhile
                    return Kernel(name, key, ca.external(name, str(lib)), lib, True, cached=True)
                lib = _compile_reported(name, key, f, extra_c(name) if extra_c else "", d, lib, flags, graph_s)
    except (_CompileError, OSError) as exc:
        msg = " / ".join(exc.args[0]) if isinstance(exc, _CompileError) else str(exc)
        notice(f"wdcmm-qp: the C compiler failed ({msg}); kernels run on the CasADi graph (same results, "
               "slower)", once=f"compile:{compiler()}")
        return Kernel(name, key, f, None, False, build_s=time.perf_counter() - t0)
    return Kernel(name, key, ca.external(name, str(lib)), lib, True, build_s=time.perf_counter() - t0)
