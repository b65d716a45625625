"""The solver-comparison benchmark (wdcmm_qp.bench) on tiny sets: records, resume, crash isolation,
corrupted sets, bad input, references, the law's acceptance of each answer, the older results
format, the qpbenchmark export."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from wdcmm_qp.bench import problem_sets as psm
from wdcmm_qp.bench.runner import BenchConfig, record_key, run_benchmark
from wdcmm_qp.bench.settings import BASELINES, HIGH_ACCURACY
from wdcmm_qp.errors import ConfigError, OutputError

STRIDE = 600  # circle: 6 problems, V: 4 problems
SETS = ["circle_s2", "circle_s2_limits"]


def _cfg(out: Path, **kw) -> BenchConfig:
    base = dict(out=out, sets=SETS, stride=STRIDE, solvers=["daqp", "closed_form_pinv"], kinematics=False,
                progress=False, report=True, timeout=60)
    base.update(kw)
    return BenchConfig(**base)


@pytest.fixture(scope="module")
def bench_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    data = run_benchmark(_cfg(out), log=lambda s: None)
    return out, data


def test_one_record_per_solver_setting_start_and_set(bench_run):
    out, data = bench_run
    keys = set(data["records"])
    variant = "full-s600"
    want = {record_key("closed_form_pinv", "default", False, s, variant, "closed_form") for s in SETS}
    for setting in ("default", "high_accuracy"):
        for warm in (False, True):
            for form in ("textbook", "deviation"):
                want |= {record_key("daqp", setting, warm, s, variant, form) for s in SETS}
    assert keys == want
    recs = data["records"]
    for k in want:
        if k.startswith("closed_form_pinv") and "limits" in k:
            assert recs[k]["status"] == "not_applicable"
        else:
            assert recs[k]["status"] == "ok", recs[k]
            assert recs[k]["n_problems"] == 6
    r = recs[record_key("daqp", "default", False, "circle_s2", variant, "textbook")]
    assert r["success_rate_exact"] == 1.0 and r["err_max"] < 1e-9
    assert r["step_us"]["median"] >= r["solve_us"]["median"] > 0
    assert (out / "report.md").is_file() and (out / "results.json").is_file()
    assert (out / "latency.png").is_file() and (out / "accuracy_vs_time.png").is_file()
    on_disk = json.loads((out / "results.json").read_text())
    assert set(on_disk["records"]) == want
    env = on_disk["runs"][-1]["environment"]
    assert env["cpu"] and env["cores"] and env["versions"]["numpy"]
    report = (out / "report.md").read_text()
    assert "Which solvers are exact enough for eq. (4)" in report and "ratio QP+DAQP / closed form" in report
    # the law's acceptance next to the exact / accurate rates, both QP forms side by side
    assert "certified (law's check)" in report and "certified: textbook / deviation" in report
    for k in want:
        if recs[k]["status"] == "ok":
            assert recs[k]["success_rate_certified"] == 1.0, recs[k]
            assert recs[k]["accepted_bound_violation_max"] <= 1e-9


def test_resume_computes_nothing_new(bench_run, monkeypatch):
    out, data = bench_run
    import wdcmm_qp.bench.runner as runner

    def boom(job, timeout):  # any record actually run would call this
        raise AssertionError(f"record re-run: {job}")

    monkeypatch.setattr(runner, "run_isolated", boom)
    before = json.loads((out / "results.json").read_text())["records"]
    again = run_benchmark(_cfg(out), log=lambda s: None)
    assert again["records"] == before


def test_a_crashing_backend_is_a_failed_record_not_the_end(tmp_path):
    cfg = _cfg(tmp_path, sets=["circle_s2"], solvers=["abort", "exit", "good"], settings=["default"], report=False,
               forms=["textbook"], factories={"abort": "fault_backends:AbortBackend",
                          "exit": "fault_backends:ExitBackend",
                          "good": "fault_backends:ExactBackend"})
    data = run_benchmark(cfg, log=lambda s: None)
    recs = {r["solver"]: r for r in data["records"].values()}
    assert recs["abort"]["status"] == "crashed" and "SIGABRT" in recs["abort"]["message"]
    assert recs["exit"]["status"] == "crashed" and "code 3" in recs["exit"]["message"]
    assert recs["good"]["status"] == "ok" and recs["good"]["success_rate_exact"] == 1.0


def test_a_hanging_backend_times_out(tmp_path):
    cfg = _cfg(tmp_path, sets=["circle_s2"], solvers=["hang"], settings=["default"], report=False, timeout=3,
               forms=["textbook"], factories={"hang": "fault_backends:HangBackend"})
    data = run_benchmark(cfg, log=lambda s: None)
    (rec,) = data["records"].values()
    assert rec["status"] == "timeout"


def test_saved_set_roundtrip_and_corruption(bench_run, tmp_path):
    out, _ = bench_run
    src = psm.set_path(out, "circle_s2", "full-s600")
    ps = psm.load_set(src)
    assert len(ps) == 6 and ps.meta["format_version"] == psm.FORMAT_VERSION
    # flipped bytes in the middle: the zip or the checksum catches it
    bad = tmp_path / "bad.npz"
    raw = bytearray(src.read_bytes())
    mid = len(raw) // 2
    raw[mid:mid + 64] = bytes(64)
    bad.write_bytes(bytes(raw))
    with pytest.raises(ConfigError, match="corrupted|checksum"):
        psm.load_set(bad)
    # a valid npz whose arrays were changed: checksum mismatch
    tampered = tmp_path / "tampered.npz"
    arrays = dict(ps.arrays)
    arrays["q"] = arrays["q"] + 1e-12
    np.savez(tampered, __meta__=np.array(json.dumps(ps.meta)), **arrays)
    with pytest.raises(ConfigError, match="checksum"):
        psm.load_set(tampered)
    garbage = tmp_path / "garbage.npz"
    garbage.write_text("not a zip")
    with pytest.raises(ConfigError, match="corrupted"):
        psm.load_set(garbage)


def test_a_file_at_a_set_path_that_wdcmm_qp_did_not_write_is_kept_and_refused(tmp_path):
    sets = tmp_path / "sets"
    sets.mkdir()
    (sets / "circle_s2-full-s600.npz").write_text("garbage")
    with pytest.raises(OutputError, match="not written by wdcmm-qp"):
        run_benchmark(_cfg(tmp_path, sets=["circle_s2"]), log=lambda s: None)
    assert (sets / "circle_s2-full-s600.npz").read_text() == "garbage"


def test_bad_names_list_the_valid_ones(tmp_path):
    with pytest.raises(ConfigError, match="valid:.*circle_s2"):
        run_benchmark(_cfg(tmp_path, sets=["nope"]), log=lambda s: None)
    with pytest.raises(ConfigError, match="valid:.*closed_form_pinv"):
        run_benchmark(_cfg(tmp_path, solvers=["nosuchsolver"]), log=lambda s: None)
    with pytest.raises(ConfigError, match="valid:.*high_accuracy"):
        run_benchmark(_cfg(tmp_path, settings=["fast"]), log=lambda s: None)


def test_unwritable_out_dir(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(OutputError):
        run_benchmark(_cfg(f / "sub"), log=lambda s: None)


def test_cli_bad_input_exit_code(tmp_path, capsys):
    from wdcmm_qp.cli import main

    assert main(["bench", "--out", str(tmp_path), "--sets", "nope"]) == 2
    assert "valid:" in capsys.readouterr().err


def test_references_are_exact(bench_run):
    out, _ = bench_run
    from wdcmm_qp.laws import wdcmm_velocity

    u = psm.load_set(psm.set_path(out, "circle_s2", "full-s600"))
    a = u.arrays
    for i in range(len(u)):
        p = u.problem(i)
        x = np.linalg.solve(p.H, -p.f)  # the QP's minimizer, another way
        assert np.max(np.abs(x - a["x_ref"][i])) < 1e-8
        ref = wdcmm_velocity(a["J"][i], a["xi"][i], a["r_prime"][i], nu=u.meta["nu"], eta=u.meta["eta"],
                             Lambda=np.array(u.meta["Lambda"]))
        assert np.array_equal(ref, a["x_ref"][i])
    assert np.max(a["ref_kkt"]) < 1e-10
    c = psm.load_set(psm.set_path(out, "circle_s2_limits", "full-s600"))
    assert c.constrained and np.max(c.arrays["ref_kkt"]) < 1e-12 and np.max(c.arrays["ref_viol"]) == 0.0
    assert np.any(c.arrays["n_active"] > 0)  # the limits do bind along the circle
    # independent check of the constrained reference: quadprog agrees
    from wdcmm_qp.bench.reference import _quadprog

    for i in range(len(c)):
        p = c.problem(i)
        assert np.max(np.abs(_quadprog(p.H, p.f, p.lb, p.ub) - c.arrays["x_ref"][i])) < 1e-8
    assert 1e4 < np.median(a["cond_H"]) < 1e7  # eta = 0.01: cond(H) ~ 1e5


def test_high_accuracy_names_match_qpbenchmark():
    """Every option we set is one qpbenchmark 2.7 sets for that solver, except the declared extras."""
    qb = pytest.importorskip("qpbenchmark")
    ss = qb.solver_settings.SolverSettings()
    ss.set_eps_abs(1e-9)
    ss.set_eps_rel(1e-9)
    extras = {"cvxopt": {"abstol", "reltol"}, "ecos": {"abstol", "reltol"}, "proxqp": {"check_duality_gap"}}
    for solver, opts in HIGH_ACCURACY.items():
        known = set(ss[solver]) if solver in ss.IMPLEMENTED_SOLVERS else set()
        assert set(opts) <= known | extras.get(solver, set()), (solver, set(opts) - known)
    assert set(BASELINES) & set(HIGH_ACCURACY) == set()


def test_qpbenchmark_export_loads_and_iterates(bench_run, tmp_path):
    pytest.importorskip("qpbenchmark")
    out, _ = bench_run
    from wdcmm_qp.bench.qpbenchmark_export import WdcmmQpSets, write_test_set_file

    ts = WdcmmQpSets(out / "sets")
    probs = list(ts)
    assert len(probs) == 12 and ts.count_problems() == 12
    assert {"default", "high_accuracy"} <= set(ts.solver_settings)
    p = probs[0]
    assert p.P.shape == (8, 8) and p.name.startswith("circle_s2")
    path = write_test_set_file(out)
    from qpbenchmark.benchmark import load_test_set

    loaded = load_test_set(str(path))
    assert loaded.count_problems() == 12
    with pytest.raises(ConfigError):
        WdcmmQpSets(tmp_path)


def _record(out: Path, set_name: str, solver: str, form: str, *, variant: str = "full-s600") -> dict:
    """One record run in this process (the runner runs the same function in a subprocess)."""
    from wdcmm_qp.bench.worker import run_record

    factory = f"fault_backends:{solver}" if solver[0].isupper() else None
    job = {"solver": solver, "setting": "default", "warm_start": False, "settings": {}, "factory": factory,
           "form": form, "set_path": str(psm.set_path(out, set_name, variant))}
    rec = run_record(job)
    assert rec["summary"]["status"] == "ok", rec["summary"]
    return rec


@pytest.mark.parametrize("form", ["textbook", "deviation"])
def test_an_answer_outside_the_box_is_certified_only_if_its_projection_is_optimal(bench_run, form):
    out, _ = bench_run
    ps = psm.load_set(psm.set_path(out, "circle_s2_limits", "full-s600"))
    active = ps.arrays["n_active"] > 0  # bounds active at the exact reference (an independent solve)
    assert np.any(active) and not np.all(active)
    # a solver that ignores the bounds answers eq. (4): outside the box wherever a bound binds, and
    # its projection into the box is not the minimizer of the M-metric there
    r = _record(out, "circle_s2_limits", "ExactBackend", form)
    a, s = r["arrays"], r["summary"]
    assert np.array_equal(a["certified"], ~active)
    assert np.all(a["viol"][active] > 1e-6) and s["solver_success_rate"] == 1.0
    assert s["cert_fail_reasons"].get("KKT stationarity") == int(active.sum())
    assert np.all(a["acc_viol"] <= 1e-9) and s["accepted_bound_violation_max"] <= 1e-9
    # the minimizer pushed 1e-3 outside the box: its projection is the minimizer, so it is certified
    # and the accepted answer lies in the box
    r = _record(out, "circle_s2_limits", "OutsideBoxBackend", form)
    s = r["summary"]
    assert s["success_rate_certified"] == 1.0 and s["success_rate_accurate"] < 1.0
    assert s["raw_bound_violation_max_certified"] == pytest.approx(1e-3, rel=1e-6)
    assert s["accepted_bound_violation_max"] <= 1e-9 and s["accepted_err_max"] < 1e-9


@pytest.mark.parametrize("form", ["textbook", "deviation"])
def test_a_feasible_non_optimal_answer_is_not_certified(bench_run, form):
    out, _ = bench_run
    for name in SETS:
        s = _record(out, name, "InteriorBackend", form)["summary"]
        assert s["solver_success_rate"] == 1.0 and s["bound_violation_max"] == 0.0
        assert s["success_rate_certified"] == 0.0, s["cert_fail_reasons"]
        s = _record(out, name, "BoxExactBackend", form)["summary"]
        assert s["success_rate_certified"] == 1.0, s["cert_fail_reasons"]


def test_exact_solvers_are_certified(bench_run):
    out, _ = bench_run
    for solver in ("daqp", "quadprog"):
        for form in ("textbook", "deviation"):
            for name in SETS:
                s = _record(out, name, solver, form)["summary"]
                assert s["success_rate_certified"] == 1.0, (solver, form, name, s["cert_fail_reasons"])
                assert s["accepted_bound_violation_max"] <= 1e-9


@pytest.mark.slow
def test_exact_solvers_are_certified_on_the_quick_sets(tmp_path):
    psm.ensure_sets(tmp_path, list(psm.QUICK_SETS), variant="quick", stride=psm.QUICK_STRIDE)
    for solver in ("daqp", "quadprog"):
        for form in ("textbook", "deviation"):
            for name in psm.QUICK_SETS:
                s = _record(tmp_path, name, solver, form, variant="quick")["summary"]
                assert s["success_rate_certified"] == 1.0, (solver, form, name, s["cert_fail_reasons"])
                assert s["accepted_bound_violation_max"] is None or s["accepted_bound_violation_max"] <= 1e-9


def test_the_certificate_tolerance_is_the_laws():
    from wdcmm_qp.bench.acceptance import stationarity_tolerance
    from wdcmm_qp.formulation import load_formulation
    from wdcmm_qp.qp.law import QPLaw

    for name in ("wdcmm_qp_limits", "scheme1_qp_accel"):
        form = load_formulation(name)
        for f in (form, form.with_params(tables={**form.tables, "certificate": {"stationarity": 3e-7}})):
            assert stationarity_tolerance(f.tables) == QPLaw(f, 8, solver="daqp").stationarity_tol


def test_an_older_results_format_is_recomputed_with_a_warning(bench_run, tmp_path):
    from wdcmm_qp.infra.files import ensure_out_dir, write_json

    out, _ = bench_run
    sets = ensure_out_dir(tmp_path / "sets")
    src = psm.set_path(out, "circle_s2", "full-s600")
    psm.save_set(psm.load_set(src), sets / src.name)
    old_key = "closed_form_pinv|default|cold|circle_s2|full-s600"  # as an older wdcmm-qp wrote it
    write_json(tmp_path / "results.json",
               {"format": 1, "runs": [], "sets": {}, "records": {old_key: {"key": old_key, "status": "ok"}}})
    logged: list[str] = []
    data = run_benchmark(_cfg(tmp_path, sets=["circle_s2"], solvers=["closed_form_pinv"], report=False),
                         log=logged.append)
    assert any("older results format 1" in m and "recomputed" in m for m in logged)
    (rec,) = data["records"].values()
    assert rec["key"] == old_key + "|closed_form" and rec["success_rate_certified"] == 1.0
    assert json.loads((tmp_path / "results.json").read_text())["format"] == 2
    write_json(tmp_path / "results.json", {"format": 99, "records": {}})
    with pytest.raises(ConfigError, match="format 99"):
        run_benchmark(_cfg(tmp_path, sets=["circle_s2"], solvers=["closed_form_pinv"]), log=lambda s: None)


# ---------------------------------------------------------------------------------------------
# recovery: whatever a results.json, a record, its arrays or a problem set hold, a resume recomputes
# the damaged part with one warning and never fails with a traceback

def _resume_dir(bench_run, tmp_path: Path) -> Path:
    """A copy of bench_run's circle_s2 set (through the writer, so the manifest lists it) in a fresh --out."""
    from wdcmm_qp.infra.files import ensure_out_dir

    out, _ = bench_run
    src = psm.set_path(out, "circle_s2", "full-s600")
    psm.save_set(psm.load_set(src), ensure_out_dir(tmp_path / "sets") / src.name)
    return tmp_path


def _small(out: Path, **kw) -> BenchConfig:
    return _cfg(out, sets=["circle_s2"], solvers=["daqp"], settings=["default"], forms=["deviation"], warm=False,
                report=False, **kw)


def _count_runs(monkeypatch) -> list[str]:
    import wdcmm_qp.bench.runner as runner

    ran: list[str] = []
    real = runner.run_isolated

    def counting(job, timeout):
        ran.append(job["solver"])
        return real(job, timeout)

    monkeypatch.setattr(runner, "run_isolated", counting)
    return ran


@pytest.mark.parametrize("raw, fragment", [
    (b"[]", "not a benchmark results file (a list)"),
    (b"null", "not a benchmark results file (a NoneType)"),
    (b'"x"', "not a benchmark results file (a str)"),
    (b'{"format": 1}', "older results format 1"),
    (b'{"format": true}', "with format True"),
    (b'{"format": 2}', "no records object"),
    (b'{"format": 2, "records": []}', "no records object (records: a list)"),
    (b'{"format": 2, "runs": 5, "sets": [], "records": {"a": 5}}', "1 damaged record(s)"),
    (b'{"format": 2, "records": {"k": {"key": "k", "status": "ok"}}}', "1 damaged record(s)"),
    (b'{"format": 2, "records', "not readable JSON"),
    (b"\xff\xfe", "not readable JSON"),
], ids=["list", "null", "string", "format1", "format_bool", "no_records", "records_list", "record_int",
        "record_fields", "truncated", "not_utf8"])
def test_a_results_file_of_any_shape_is_recomputed_with_a_warning(bench_run, tmp_path, raw, fragment, monkeypatch):
    from wdcmm_qp.infra.files import atomic_write_bytes

    out = _resume_dir(bench_run, tmp_path)
    atomic_write_bytes(out / "results.json", raw)
    ran = _count_runs(monkeypatch)
    logged: list[str] = []
    data = run_benchmark(_small(out), log=logged.append)
    warnings = [m for m in logged if "warning" in m]
    assert len(warnings) == 1 and fragment in warnings[0], logged
    assert ran == ["daqp"]
    (rec,) = data["records"].values()
    assert rec["status"] == "ok" and rec["success_rate_exact"] == 1.0
    assert json.loads((out / "results.json").read_text())["format"] == 2


def _truncate(p: Path) -> None:
    from wdcmm_qp.infra.files import atomic_write_bytes

    atomic_write_bytes(p, p.read_bytes()[:100])


def _edit(field: str, value):
    def damage(out: Path) -> None:
        from wdcmm_qp.infra.files import write_json

        doc = json.loads((out / "results.json").read_text())
        (rec,) = doc["records"].values()
        rec[field] = value
        write_json(out / "results.json", doc)
    return damage


@pytest.mark.parametrize("damage, fragment", [
    (lambda out: _truncate(next((out / "records").glob("*.npz"))), "does not match its checksum"),
    (lambda out: next((out / "records").glob("*.npz")).unlink(), "is missing"),
    (_edit("err_max", 0.0), "does not match its checksum"),
    (_edit("arrays", "../../elsewhere.npz"), "does not match its checksum"),
    (_edit("checksum", "0" * 64), "does not match its checksum"),
], ids=["truncated_npz", "deleted_npz", "edited_number", "arrays_path", "checksum"])
def test_a_damaged_record_is_recomputed_with_a_warning(bench_run, tmp_path, damage, fragment, monkeypatch):
    out = _resume_dir(bench_run, tmp_path)
    run_benchmark(_small(out), log=lambda s: None)
    damage(out)
    ran = _count_runs(monkeypatch)
    logged: list[str] = []
    data = run_benchmark(_small(out), log=logged.append)
    assert ran == ["daqp"], logged
    assert any("1 damaged record(s)" in m and fragment in m for m in logged), logged
    (rec,) = data["records"].values()
    assert rec["status"] == "ok" and np.load(out / rec["arrays"])["err"].shape == (6,)
    ran.clear()
    run_benchmark(_small(out), log=lambda s: None)  # whole again: nothing to run
    assert ran == []


def test_an_unsealed_record_of_an_older_writer_is_kept_if_whole(bench_run, tmp_path, monkeypatch):
    """A record without the seals (as this format's first writer left it) is kept when its fields and
    arrays are whole; with a truncated arrays file it is recomputed."""
    from wdcmm_qp.infra.files import write_json

    out = _resume_dir(bench_run, tmp_path)
    run_benchmark(_small(out), log=lambda s: None)
    doc = json.loads((out / "results.json").read_text())
    (rec,) = doc["records"].values()
    del rec["checksum"], rec["arrays_sha256"]
    write_json(out / "results.json", doc)
    ran = _count_runs(monkeypatch)
    run_benchmark(_small(out), log=lambda s: None)
    assert ran == []
    write_json(out / "results.json", doc)
    _truncate(out / rec["arrays"])
    logged: list[str] = []
    run_benchmark(_small(out), log=logged.append)
    assert ran == ["daqp"] and any("cannot be read" in m for m in logged), logged


def _nan_set(p: Path) -> None:
    """A NaN put into a saved set, its checksum recomputed (so only the content check can catch it)."""
    from wdcmm_qp.infra.files import atomic_path

    ps = psm.load_set(p)
    arrays = {k: v.copy() for k, v in ps.arrays.items()}
    arrays["J"][2, 1, 3] = np.nan
    meta = {**ps.meta, "checksum": psm.checksum(arrays)}
    with atomic_path(p) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, __meta__=np.array(json.dumps(meta)), **arrays)


def _garbage_set(p: Path) -> None:
    from wdcmm_qp.infra.files import atomic_write_bytes

    atomic_write_bytes(p, b"garbage")


@pytest.mark.parametrize("damage, fragment", [
    (_nan_set, "array 'J' holds a non-finite value at problem 2"),
    (_garbage_set, "corrupted"),
    (_truncate, "corrupted"),
], ids=["nan_with_checksum", "garbage", "truncated"])
def test_a_damaged_problem_set_is_generated_again_with_a_warning(bench_run, tmp_path, damage, fragment):
    out = _resume_dir(bench_run, tmp_path)
    p = psm.set_path(out, "circle_s2", "full-s600")
    good = psm.load_set(p).checksum
    damage(p)
    logged: list[str] = []
    data = run_benchmark(_small(out), log=logged.append)
    assert any("warning" in m and fragment in m for m in logged), logged
    assert psm.load_set(p).checksum == good  # the same instances again
    (rec,) = data["records"].values()
    assert rec["status"] == "ok" and rec["set_checksum"] == good


def test_failed_records_are_kept_on_resume_and_recomputed_with_retry_failed(tmp_path, monkeypatch):
    cfg = dict(sets=["circle_s2"], solvers=["exit", "good"], settings=["default"], report=False, forms=["textbook"],
               factories={"exit": "fault_backends:ExitBackend", "good": "fault_backends:ExactBackend"})
    data = run_benchmark(_cfg(tmp_path, **cfg), log=lambda s: None)
    assert sorted(r["status"] for r in data["records"].values()) == ["crashed", "ok"]
    ran = _count_runs(monkeypatch)
    run_benchmark(_cfg(tmp_path, **cfg), log=lambda s: None)
    assert ran == []
    cfg["factories"] = {"exit": "fault_backends:ExactBackend", "good": "fault_backends:ExactBackend"}  # fixed
    data = run_benchmark(_cfg(tmp_path, retry_failed=True, **cfg), log=lambda s: None)
    assert ran == ["exit"] and [r["status"] for r in data["records"].values()] == ["ok", "ok"]


def test_a_record_process_finds_its_heavy_imports_preloaded(bench_run):
    """The fork server imports what a record needs (RECORD_PRELOAD): a record run right after those
    imports, in a fresh interpreter, imports no further module of numpy, scipy, CasADi or matplotlib
    (each would cost every one of the records' processes again)."""
    import subprocess
    import sys

    out, _ = bench_run
    from wdcmm_qp.bench.problem_set import set_path

    path = str(set_path(out, "circle_s2_limits", f"full-s{STRIDE}"))
    code = (
        "import importlib, json, sys\n"
        "from wdcmm_qp.infra.parallel import PRELOAD\n"
        "from wdcmm_qp.bench.runner import RECORD_PRELOAD\n"
        "for m in (*PRELOAD, *RECORD_PRELOAD): importlib.import_module(m)\n"
        "before = set(sys.modules)\n"
        "from wdcmm_qp.bench.worker import run_record\n"
        f"job = {{'solver': 'daqp', 'setting': 'default', 'warm_start': False, 'form': 'textbook', 'settings': {{}},"
        f" 'factory': None, 'set': 'circle_s2_limits', 'set_path': {path!r}}}\n"
        "rec = run_record(job)\n"
        "heavy = sorted(m for m in set(sys.modules) - before\n"
        "               if m.split('.')[0] in ('numpy', 'scipy', 'casadi', 'matplotlib'))\n"
        "print(json.dumps([rec['summary']['status'], heavy]))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    status, heavy = json.loads(proc.stdout.strip().splitlines()[-1])
    assert status == "ok"
    assert heavy == []


def test_results_file_is_the_text_of_the_whole_document(tmp_path):
    """results.json, rewritten after every record with each record's JSON kept, is byte for byte
    what json_text makes of the whole document, through adds, a replaced record and other sections."""
    from wdcmm_qp.bench.results import Results
    from wdcmm_qp.infra.files import json_text

    res = Results(tmp_path / "results.json", log=lambda s: None)
    assert res.text() == json_text(res.data)  # no records yet: "records": {}
    recs = {
        "a|b": {"status": "ok", "n": 3, "x": [1.5, float("nan"), float("inf")], "nested": {"k": [], "e": {}},
                "text": "caf\u00e9 \"q\" \\ \n line", "none": None, "flag": True},
        "c|d": {"status": "crashed", "message": "killed by signal SIGSEGV", "arr": [[1, 2], [3, 4]]},
        "e\u00e9": {},
    }
    for key, rec in recs.items():
        res.add(key, rec)
        assert (tmp_path / "results.json").read_text() == json_text(res.data)
    res.data["runs"].append({"environment": {"python": "3"}, "config": {"quick": True}})
    res.data["peers"] = {"ratio": 4.5}
    res.add("a|b", {"status": "ok", "n": 4})  # a record replaced: its text is made again
    assert (tmp_path / "results.json").read_text() == json_text(res.data)
    assert json.loads((tmp_path / "results.json").read_text())["records"]["a|b"]["n"] == 4
