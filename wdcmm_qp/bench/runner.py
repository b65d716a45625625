"""Run the benchmark: one record per solver x setting x start (cold/warm) x QP form x problem set.

Each record runs in its own subprocess (:func:`wdcmm_qp.infra.parallel.mp_context`: forked from a
clean single-threaded server that has imported the numeric stack once), with a timeout. A record
whose process dies (segfault, abort, ``os._exit``) or runs past the timeout is recorded as a
failure of that solver (``status = "crashed"`` with the exit code / signal, or ``"timeout"``);
the benchmark goes on. Records run one after another (never two timed at once on the 2 cores).

Results are written as they complete: ``<out>/results.json`` (atomically rewritten after every
record) and the per-problem arrays in ``<out>/records/<key>.npz``. Re-running with the same
``--out`` skips every record already there for the same set checksum (resume); ``retry_failed``
(``--retry-failed``) also recomputes the crashed, timed-out and failed ones. What is read back is
checked, not trusted (:mod:`.results`): a damaged results.json, record or arrays file, or problem set
(:mod:`.problem_sets`), is recomputed with a warning.
"""

from __future__ import annotations

import json
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..infra.files import ensure_out_dir, write_json
from ..infra.manifest import check_target
from ..infra.parallel import mp_context, start_workers
from .environment import environment
from .problem_set import set_path
from .problem_sets import FULL_STRIDE, QUICK_SETS, QUICK_STRIDE, SETS, ensure_sets
from .results import Results, write_arrays
from .settings import BASELINE_FORM, BASELINES, FORMS, SETTINGS, solver_settings

RECORD_PRELOAD = ("wdcmm_qp.bench.worker", "wdcmm_qp.qp.certificate", "wdcmm_qp.kernels.qp_law",
                  "wdcmm_qp.bench.acc_sets")
"""What a record's process imports besides :data:`wdcmm_qp.infra.parallel.PRELOAD` (scipy.optimize, for
the certificate, among it: ~0.25 s of CPU a process): imported once by the fork server, which
:func:`run_benchmark` starts with it before anything else starts a process."""

DEFAULT_SETS = tuple(SETS)


@dataclass
class BenchConfig:
    """What to run (CLI ``wdcmm-qp bench``).

    Attributes:
        out: output directory.
        quick: subsampled sets (QUICK_SETS, stride QUICK_STRIDE) instead of every step of every set.
        solvers: solver / baseline names (None: every installed solver + the closed-form baselines).
        sets: set names (None: QUICK_SETS with quick, else all).
        settings: setting names (None: all of SETTINGS).
        forms: QP forms (None: all of FORMS, textbook and deviation).
        warm: also run warm-start records for backends that support it.
        timeout: per record [s] (None: 60 quick, 600 full).
        factories: extra backends ``name -> "module:Class"``, imported in the record's process (on this
            process's ``sys.path``); the tests inject crashing and hanging backends this way.
        stride: override the subsampling stride.
        kinematics: also time CasADi vs generated C vs Pinocchio kinematics.
        peers: also time our compiled control step against pink's ``solve_ik`` (:mod:`.peers`; the CLI does).
        progress: tqdm bar on stderr.
        retry_failed: recompute the records that crashed, timed out or failed (kept otherwise).
    """

    out: str | Path = "out/bench"
    quick: bool = False
    solvers: Sequence[str] | None = None
    sets: Sequence[str] | None = None
    settings: Sequence[str] | None = None
    forms: Sequence[str] | None = None
    warm: bool = True
    timeout: float | None = None
    factories: dict[str, str] = field(default_factory=dict)
    stride: int | None = None
    kinematics: bool = True
    peers: bool = False
    progress: bool = True
    report: bool = True
    retry_failed: bool = False


def installed_solvers() -> list[str]:
    """Every installed QP solver once: the direct backend's name if it constructs, else
    ``qpsolvers:<name>`` (the registry's bare name falls back to nothing while a direct backend is
    declared but not importable)."""
    from ..qp.backends import available_solvers, make_backend

    names = available_solvers()
    bare = sorted({n.removeprefix("qpsolvers:") for n in names})
    out = []
    for b in bare:
        for cand in (b, f"qpsolvers:{b}"):
            if cand not in names:
                continue
            try:
                make_backend(cand, 2)
            except ConfigError:
                continue
            out.append(cand)
            break
    return out


def check_solvers(names: Sequence[str], factories: dict[str, str]) -> list[str]:
    """Raise ConfigError for a name that is neither installed, a baseline nor a factory."""
    from ..qp.backends import available_solvers

    valid = set(available_solvers()) | set(BASELINES) | set(factories)
    bad = [n for n in names if n not in valid]
    if bad:
        raise ConfigError(f"unknown solver(s) {bad}; valid: {sorted(valid)}", name="solvers", value=bad)
    return list(names)


def supports_warm(name: str, factories: dict[str, str]) -> bool:
    if name in BASELINES or name in factories:
        return False
    from ..qp.backends import make_backend

    try:
        make_backend(name, 2, warm_start=True)
    except ConfigError:
        return False
    return True


def record_key(solver: str, setting: str, warm: bool, set_name: str, variant: str, form: str) -> str:
    return f"{solver}|{setting}|{'warm' if warm else 'cold'}|{set_name}|{variant}|{form}"


def plan(solvers: Sequence[str], settings: Sequence[str], sets: Sequence[str], *, warm: bool,
         factories: dict[str, str], forms: Sequence[str] = tuple(FORMS)) -> list[dict[str, Any]]:
    """The records to compute, in run order (solver by solver; a baseline has no QP form)."""
    jobs = []
    for s in solvers:
        starts = [False] + ([True] if warm and supports_warm(s, factories) else [])
        for setting in (("default",) if s in BASELINES or s in factories else settings):
            for form in ((BASELINE_FORM,) if s in BASELINES else forms):
                for w in starts:
                    for name in sets:
                        jobs.append({"solver": s, "setting": setting, "warm_start": w, "set": name, "form": form,
                                     "settings": solver_settings(s, setting) if s not in factories else {},
                                     "factory": factories.get(s)})
    return jobs


def run_isolated(job: dict[str, Any], timeout: float) -> dict[str, Any]:
    """Run :func:`worker.child_main` in a subprocess; crashes and timeouts become failure outcomes."""
    from .worker import child_main

    ctx: Any = mp_context(RECORD_PRELOAD)
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=child_main, args=(job, send), daemon=True)
    t0 = time.perf_counter()
    proc.start()
    send.close()
    out: dict[str, Any] | None = None
    try:
        if recv.poll(timeout):
            try:
                out = recv.recv()
            except (EOFError, OSError):
                out = None
        else:
            proc.kill()
            proc.join(5)
            return {"summary": {"status": "timeout", "message": f"no result within {timeout:g} s; process killed"},
                    "arrays": {}}
    finally:
        recv.close()
    proc.join(10)
    if out is None:
        code = proc.exitcode
        if code is not None and code < 0:
            try:
                what = f"killed by signal {signal.Signals(-code).name}"
            except ValueError:
                what = f"killed by signal {-code}"
        else:
            what = f"exited with code {code}"
        return {"summary": {"status": "crashed", "message": f"solver process {what} after "
                            f"{time.perf_counter() - t0:.2f} s without a result", "exitcode": code}, "arrays": {}}
    return out


def run_benchmark(cfg: BenchConfig, *, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run (or resume) the benchmark described by ``cfg``; returns the results.json content.

    Raises:
        ConfigError: unknown solver, set or setting name (listing the valid ones); a results.json of a
            newer format.
        OutputError: the output directory cannot be written, or holds a results.json, record or set
            file that wdcmm-qp did not write.
    """
    log = log or (lambda s: print(s, file=sys.stderr))
    factories = dict(cfg.factories)
    sets = list(cfg.sets) if cfg.sets else list(QUICK_SETS if cfg.quick else DEFAULT_SETS)
    from .problem_sets import check_set_names

    check_set_names(sets)
    settings = list(cfg.settings) if cfg.settings else list(SETTINGS)
    bad = [s for s in settings if s not in SETTINGS]
    if bad:
        raise ConfigError(f"unknown setting(s) {bad}; valid: {sorted(SETTINGS)}", name="settings", value=bad)
    forms = list(cfg.forms) if cfg.forms else list(FORMS)
    bad = [f for f in forms if f not in FORMS]
    if bad:
        raise ConfigError(f"unknown QP form(s) {bad}; valid: {sorted(FORMS)}", name="forms", value=bad)
    solvers = check_solvers(cfg.solvers, factories) if cfg.solvers else installed_solvers() + list(BASELINES)
    variant = "quick" if cfg.quick else "full"
    stride = cfg.stride if cfg.stride is not None else (QUICK_STRIDE if cfg.quick else FULL_STRIDE)
    if cfg.stride is not None:
        variant = f"{variant}-s{stride}"
    timeout = cfg.timeout if cfg.timeout is not None else (60.0 if cfg.quick else 600.0)
    out = ensure_out_dir(cfg.out)
    ensure_out_dir(out / "records")
    start_workers(2, RECORD_PRELOAD)  # the records' fork server, with their imports (the sets' pool uses it too)
    results = Results(out / "results.json", log=log)
    t0 = time.perf_counter()
    log(f"bench: problem sets {sets} ({variant}, stride {stride}) ...")
    psets = ensure_sets(out, sets, variant=variant, stride=stride, log=log)
    for name, ps in psets.items():
        a = ps.arrays
        results.data["sets"][f"{name}-{variant}"] = {
            **{k: v for k, v in ps.meta.items()}, "n_problems": len(ps),
            "cond_H": {"median": float(np.median(a["cond_H"])), "max": float(np.max(a["cond_H"]))},
            "active_fraction": float(np.mean(a["n_active"] > 0)),
            "ref_kkt_max": float(np.max(a["ref_kkt"])), "ref_viol_max": float(np.max(a["ref_viol"])),
            "x_ref_inf": {"median": float(np.median(np.abs(a["x_ref"]).max(1))),
                          "max": float(np.max(np.abs(a["x_ref"])))},
            "path": str(set_path(out, name, variant)),
        }
    results.data["runs"].append({"environment": environment(), "config": {
        "quick": cfg.quick, "solvers": solvers, "sets": sets, "settings": settings, "forms": forms, "warm": cfg.warm,
        "timeout_s": timeout, "stride": stride, "variant": variant}})
    results.save()
    jobs = plan(solvers, settings, sets, warm=cfg.warm, factories=factories, forms=forms)
    todo = []
    for j in jobs:
        ps = psets[j["set"]]
        key = record_key(j["solver"], j["setting"], j["warm_start"], j["set"], variant, j["form"])
        if not results.done(key, ps.checksum, retry_failed=cfg.retry_failed):
            todo.append((key, j))
    log(f"bench: {len(jobs)} records, {len(jobs) - len(todo)} already done, {len(todo)} to run "
        f"({time.perf_counter() - t0:.1f} s so far)")
    bar = None
    if cfg.progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), file=sys.stderr, unit="rec", dynamic_ncols=True)
    try:
        for key, j in todo:
            ps = psets[j["set"]]
            if bar is not None:
                bar.set_description(f"{j['solver']} {j['setting']} {'warm' if j['warm_start'] else 'cold'} "
                                    f"{j['form']} {j['set']}")
            head = {"key": key, "solver": j["solver"], "setting": j["setting"], "warm_start": j["warm_start"],
                    "set": j["set"], "variant": variant, "form": j["form"], "set_checksum": ps.checksum,
                    "constrained": ps.constrained, "settings_passed": j["settings"],
                    "exact_declared": _declared_exact(j["solver"], factories)}
            if j["solver"] in BASELINES and ps.constrained:
                outcome = {"summary": {"status": "not_applicable", "n_problems": len(ps),
                                       "message": "closed form ignores the bounds"}, "arrays": {}}
            else:
                job = {**j, "set_path": str(set_path(out, j["set"], variant))}
                outcome = run_isolated(job, timeout)
            arrays: dict[str, Any] = outcome.get("arrays") or {}
            rec = {**head, **outcome["summary"], "date": time.strftime("%Y-%m-%dT%H:%M:%S")}
            if arrays:
                rec["arrays"], rec["arrays_sha256"] = write_arrays(out, key, arrays)
            results.add(key, rec)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    if cfg.kinematics:
        kt = out / "kinematics_timing.json"
        timing = _saved_timing(kt, log)
        if timing is None:
            log("bench: kinematics timing (CasADi graph / generated C / Pinocchio) ...")
            from .kinematics_timing import time_kinematics

            first = psets[sets[0]]
            timing = time_kinematics(first.arrays["p"], repeats=200 if cfg.quick else 2000)
            write_json(kt, timing)
            timing = json.loads(kt.read_text())
        results.data["kinematics_timing"] = timing
        results.save()
    if cfg.peers:
        from .peers import peer_comparison

        log("bench: peer column (our compiled step vs pink and mink solve_ik) ...")
        results.data["peers"] = peer_comparison(steps=1000 if cfg.quick else 3001)
        from .step_profile import control_steps

        log("bench: per-step profile of the compiled control steps ...")
        results.data["step_profile"] = control_steps(n=600 if cfg.quick else 3001)
        results.save()
    results.data["elapsed_s_last_run"] = time.perf_counter() - t0
    results.save()
    if cfg.report:
        from .report import write_report

        write_report(out, results.data, variant=variant, log=log)
    return results.data


def _saved_timing(path: Path, log: Callable[[str], None]) -> dict[str, Any] | None:
    """The kinematics timing saved by an earlier run, or None (none, or damaged: recomputed with a warning)."""
    if not path.exists() and not path.is_symlink():
        return None
    check_target(path)
    try:
        doc = json.loads(path.read_bytes().decode("utf-8"))
        if isinstance(doc, dict) and all(k in doc for k in ("repeats", "n_states", "max_abs_J_difference_vs_graph")) \
                and isinstance(doc.get("variants"), dict) and all(
                    isinstance(v, dict) and all(k in v for k in ("computes", "median_us", "p95_us", "max_us"))
                    for v in doc["variants"].values()):
            return doc
        why = "not a kinematics timing"
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        why = f"{type(exc).__name__}: {str(exc)[:80]}"
    log(f"bench: warning: {str(path)!r} is damaged ({why}); recomputed")
    return None


def _declared_exact(name: str, factories: dict[str, str]) -> bool | None:
    if name in BASELINES:
        return True
    if name in factories:
        return None
    from ..qp.backends import is_exact

    return bool(is_exact(name))
