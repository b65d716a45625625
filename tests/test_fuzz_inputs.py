"""Fuzz: the input files and values of the newer commands -- trajectory CSVs, module trajectories
(``file.py:function``), ``--task-param`` values, suite files, the runs ``animate`` replays, and
``--out`` paths (links, long names, files in the way). Every input must end as a typed error or a
finite result (tests/fuzz_support.py); an input the documented rules call bad must be refused;
nothing may be written outside ``--out``, and no code named in a suite file may be imported.

Fast profile in the default suite; ``-m fuzz`` runs the long one.
"""

from __future__ import annotations

import io
import json
import math
import os
import shutil
import tempfile
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fuzz_support import fail, profiles, require_finite, run_one, toml_text
from hypothesis import strategies as st

from wdcmm_qp import make_run_config, simulate
from wdcmm_qp.cli import main

_SCRATCH: list[Path] = []


def _scratch() -> Path:
    """A fresh empty folder for one input."""
    if not _SCRATCH:
        _SCRATCH.append(Path(tempfile.mkdtemp(prefix="wdcmm-fuzz-inputs-")))
    d = Path(tempfile.mkdtemp(dir=_SCRATCH[0]))
    return d


@pytest.fixture(scope="module", autouse=True)
def _cleanup() -> Any:
    yield
    for d in _SCRATCH:
        shutil.rmtree(d, ignore_errors=True)


def _finite_run(target: str, res: Any) -> None:
    m = res.metrics
    for k in ("max_position_error_m", "max_abs_theta_dot_rad_s", "max_abs_phi_dot_rad_s", "final_w"):
        if not (isinstance(m.get(k), (int, float)) and math.isfinite(m[k])):
            fail(target, "silent_nan", f"metric {k} = {m.get(k)!r}")
    if not m["complete"]:
        fail(target, "wrong_success", "a run returned without an error but is not complete")


# -- trajectory CSV files ---------------------------------------------------------------------

cells = st.one_of(st.floats(-2, 2), st.sampled_from(["nan", "inf", "-inf", "1e300", "", "x", "0x10", " 1 "]))


@st.composite
def csv_files(draw: Any) -> tuple[bytes | None, str, str | None]:
    """(content or None for a special file, its kind, why it is bad or None)."""
    kind = draw(st.sampled_from(["good"] * 5 + ["cells", "bad_utf8", "long_line", "binary", "fifo", "device",
                                                 "directory", "few", "unordered"]))
    n = draw(st.integers(4, 12))
    t = np.cumsum([0.0, *draw(st.lists(st.floats(0.01, 0.05), min_size=n - 1, max_size=n - 1))])
    pts = np.array(draw(st.lists(st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3), min_size=n, max_size=n)))
    rows = [[repr(float(ti)), *(repr(float(v)) for v in p)] for ti, p in zip(t, np.cumsum(pts, axis=0), strict=True)]
    header = ["t,x,y,z"] if draw(st.booleans()) else []
    bad: str | None = None
    if kind == "cells":
        i, j = draw(st.integers(0, n - 1)), draw(st.integers(0, 3))
        v = draw(cells)
        rows[i][j] = v if isinstance(v, str) else repr(v)
        try:
            x = float(rows[i][j])
            bad = None if math.isfinite(x) and abs(x) < 1e6 else "a non-finite or huge sample"
            if j == 0 and bad is None:  # a time moved: the order or the start may break
                tt = [float(r[0]) for r in rows]
                bad = None if tt[0] == 0 and all(b > a for a, b in zip(tt, tt[1:], strict=False)) else "time order"
        except ValueError:
            bad = "a cell that is no number"
    elif kind == "few":
        rows = rows[: draw(st.integers(0, 3))]
        bad = "fewer than 4 samples"
    elif kind == "unordered":
        rows[1][0], rows[2][0] = rows[2][0], rows[1][0]
        bad = "times not increasing"
    text = "\n".join([*header, *(",".join(r) for r in rows)]) + "\n"
    if kind == "bad_utf8":
        return b"\xff" + text.encode(), kind, "not UTF-8"
    if kind == "long_line":
        return text.encode() + b"0," + b"1" * draw(st.integers(5000, 200_000)) + b",0,0\n", kind, "a line too long"
    if kind == "binary":
        return draw(st.binary(min_size=1, max_size=200)), kind, None
    if kind in ("fifo", "device", "directory"):
        return None, kind, f"a {kind}"
    return text.encode(), kind, bad


@profiles(fast=12, long=400)
def test_random_csv_files(data: Any) -> None:
    """A random trajectory CSV: a typed error, or a run with finite metrics."""
    raw, kind, bad = data.draw(csv_files())
    d = _scratch()
    path = d / "p.csv"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "device":
        path.symlink_to("/dev/zero")
    elif kind == "directory":
        path.mkdir()
    else:
        path.write_bytes(raw)  # type: ignore[arg-type]

    def call() -> Any:
        cfg = make_run_config("wmsdm", "wdcmm", str(path), task_params={"start": "shift"}, dt=0.01)
        return simulate(cfg)

    run_one("CSV files", call, lambda res: _finite_run("CSV files", res), bad=bad, seconds=60)


test_csv_files_fast, test_csv_files_long = test_random_csv_files
del test_random_csv_files


# -- module trajectories ----------------------------------------------------------------------

BODIES = {
    "line": ("return [0.05 * t, 0.0, 0.0]", None),
    "pair": ("return ([0.05 * t, 0.0, 0.0], [0.05, 0.0, 0.0])", None),
    "array": ("import numpy as np\n    return np.array([0.0, 0.05 * t, 0.0])", None),
    "short": ("return [t, 0.0]", "a position of 2 numbers"),
    "nan": ("return [float('nan'), 0.0, 0.0]", "a NaN position"),
    "strings": ("return ['a', 'b', 'c']", "strings"),
    "none": ("return None", "None"),
    "raises": ("raise RuntimeError('boom')", "raises"),
    "nan_late": ("return [0.0, 0.0, 0.0] if t < 0.05 else [float('nan'), 0.0, 0.0]", None),
    "huge_late": ("return [0.0, 0.0, 0.0] if t < 0.05 else [1e300, 0.0, 0.0]", None),
    "nested": ("return [[0.0], [0.0], [0.0]]", "a nested list"),
}


@profiles(fast=11, long=300)
def test_random_module_trajectories(data: Any) -> None:
    """A ``file.py:f`` trajectory of a random body: a typed error (exit 2 or 3), or a finite run."""
    name = data.draw(st.sampled_from(sorted(BODIES)))
    body, bad = BODIES[name]
    attr = data.draw(st.sampled_from(["f", "f", "missing", "CONST"]))
    if attr != "f":
        bad = f"the attribute {attr!r}"
    d = _scratch()
    (d / "m.py").write_text(f"CONST = 3\n\ndef f(t):\n    {body}\n")
    duration = data.draw(st.sampled_from([0.1, 0.2]))

    def call() -> Any:
        cfg = make_run_config("wmsdm", "wdcmm", f"{d / 'm.py'}:{attr}",
                              task_params={"duration": duration, "start": "shift"}, dt=0.01)
        return simulate(cfg)

    run_one("module trajectories", call, lambda res: _finite_run("module trajectories", res), bad=bad, seconds=60)


test_module_trajectories_fast, test_module_trajectories_long = test_random_module_trajectories
del test_random_module_trajectories


# -- --task-param values ----------------------------------------------------------------------

json_values = st.recursive(st.one_of(st.floats(allow_nan=False, allow_infinity=False, width=32), st.integers(-3, 9),
                                     st.booleans(), st.none(), st.text(max_size=4)),
                           lambda inner: st.lists(inner, max_size=6), max_leaves=12)


def _numbers(v: Any, n: int | None) -> bool:
    return (isinstance(v, list) and (n is None or len(v) == n)
            and all(not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x) for x in v))


def _bad_task_param(key: str, v: Any) -> str | None:
    """Why ``key = v`` breaks a documented rule for the circle (docs/trajectories.md), or None."""
    num = not isinstance(v, bool) and isinstance(v, (int, float))
    if key == "theta0" and not _numbers(v, 6):
        return "theta0 is not 6 numbers"
    if key == "xy0" and not _numbers(v, 2):
        return "xy0 is not 2 numbers"
    if key in ("phi0",) and not (num and math.isfinite(v)):
        return f"{key} is not a number"
    if key in ("duration", "radius") and not (num and math.isfinite(v) and v > 0):
        return f"{key} is not a positive number"
    if key == "start" and v not in ("check", "shift"):
        return "start is neither check nor shift"
    return None


@profiles(fast=30, long=1500)
def test_random_task_parameters(data: Any) -> None:
    """``--task-param KEY=VALUE`` with a random JSON value (or text, or deep nesting): a typed error or
    a configuration whose initial state is finite."""
    from wdcmm_qp.commands.common import parse_assignments

    key = data.draw(st.sampled_from(["theta0", "xy0", "phi0", "duration", "radius", "start"]))
    mode = data.draw(st.sampled_from(["json"] * 6 + ["good", "text", "deep"]))
    good = {"theta0": [0.0, 0.5, 0.5, 0.5, 0.5, 0.5], "xy0": [0.1, 0.0], "phi0": 0.3, "duration": 0.5,
            "radius": 0.4, "start": "shift"}
    if mode == "good":
        text = json.dumps(good[key])
    elif mode == "text":
        text = data.draw(st.text(alphabet="[]{}\",:0123456789.-etruaflsn ", max_size=12))
    elif mode == "deep":
        depth = data.draw(st.integers(60, 20_000))
        text = "[" * depth + "]" * depth
    else:
        text = json.dumps(data.draw(json_values))
    try:
        value: Any = json.loads(text) if mode != "deep" else None
    except ValueError:
        value = text.strip()  # parse_value takes text that is no JSON as a string
    bad = "nested too deep" if mode == "deep" and depth > 64 else _bad_task_param(key, value)
    if mode == "deep" and depth <= 64:
        bad = _bad_task_param(key, json.loads(text))
    params = {"duration": 0.5} if key != "duration" else {}

    def call() -> Any:
        tp = {**params, **parse_assignments([f"{key}={text}"], "--task-param")}
        cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params=tp, dt=0.01)
        return cfg, cfg.check_start()

    def check(res: Any) -> None:
        cfg = res[0]
        require_finite("task parameters", "initial state", cfg.task.initial_p(6))
        if not (math.isfinite(cfg.task.duration) and cfg.task.duration > 0):
            fail("task parameters", "wrong_success", f"duration {cfg.task.duration!r}")

    run_one("task parameters", call, check, bad=bad)


test_task_parameters_fast, test_task_parameters_long = test_random_task_parameters
del test_random_task_parameters


# -- suite files ------------------------------------------------------------------------------

def _suite_doc() -> dict[str, Any]:
    return {"name": "fz", "version": 1, "dt": 0.01,
            "success": {"max_position_error_m": 0.01, "min_w_arm_ratio": 0.5, "wheel_velocity_rad_s": 10.0,
                        "joint_velocity_rad_s": 10.0, "velocity_tolerance_rad_s": 0.1},
            "quick": {"trajectories": ["c"], "formulations": ["wdcmm"], "robots": ["wmsdm"], "duration": 0.2},
            "home": {"wmsdm": {"theta0": [0.0, 0.5, 0.5, 0.5, 0.5, 0.5]}},
            "trajectory": [{"id": "c", "kind": "circle", "duration": 0.5, "phi0": 0.0}]}


def _suite_text(doc: dict[str, Any]) -> str:
    """``doc`` as TOML, its trajectories as ``[[trajectory]]`` tables and ``home`` as nested tables."""
    rest = {k: v for k, v in doc.items() if k not in ("trajectory", "home")}
    text = toml_text(rest)
    home = doc.get("home")
    if isinstance(home, dict):
        for robot, table in home.items():
            text += f"[home.{json.dumps(str(robot))}]\n" + toml_text(table if isinstance(table, dict) else {"x": 1})
    elif home is not None:
        text = f"home = {json.dumps(home)}\n" + text
    for t in doc.get("trajectory", []):
        text += "[[trajectory]]\n" + "\n".join(f"{k} = {json.dumps(v)}" for k, v in t.items()) + "\n"
    return text


@st.composite
def suite_docs(draw: Any) -> tuple[dict[str, Any], str | None]:
    """A valid small suite file with 0-3 mutations, and why it is bad (or None)."""
    doc = _suite_doc()
    bad: str | None = None
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(["number_text", "bool", "quick_id", "code", "unknown", "dup", "id", "name",
                                     "inf", "kind"]))
        t = doc["trajectory"][0]
        if kind == "number_text":
            key = draw(st.sampled_from(["duration", "phi0"]))
            t[key] = str(t[key])
            bad = f"{key} written as text"
        elif kind == "bool":
            doc["dt"] = True
            bad = "dt = true"
        elif kind == "quick_id":
            doc["quick"]["trajectories"] = ["nosuch"]
            bad = "an unknown [quick] id"
        elif kind == "code":
            t["kind"] = draw(st.sampled_from(["os:system", "evil.py:f", "subprocess:run", "shutil:rmtree"]))
            bad = "a kind that imports code"
        elif kind == "unknown":
            t[draw(st.sampled_from(["durationn", "kindd", "extra"]))] = 1
            bad = "an unknown key"
        elif kind == "dup":
            doc["trajectory"].append(dict(t))
            bad = "a duplicate id"
        elif kind == "id":
            t["id"] = draw(st.sampled_from(["../x", "A", "a/b", ".h", "x" * 60, ""]))
            bad = "an id that is no short name"
            doc["quick"]["trajectories"] = [t["id"]]
        elif kind == "name":
            doc["name"] = draw(st.sampled_from(["", 5]))
            bad = "a bad suite name"
        elif kind == "inf":
            doc["success"]["max_position_error_m"] = math.inf
            bad = "an infinite bound"
        else:
            t["kind"] = draw(st.sampled_from(["square", "missing.csv", ""]))
            bad = "an unknown kind"
    return doc, bad


@profiles(fast=25, long=1500)
def test_random_suite_files(data: Any) -> None:
    """A random suite file through ``make_suite_spec`` (the quick subset; nothing is run): a typed
    error, or a spec whose cell files are plain, distinct names; never an import of the file's code."""
    from wdcmm_qp.infra.files import plain_name
    from wdcmm_qp.suite import make_suite_spec

    doc, bad = data.draw(suite_docs())
    d = _scratch()
    marker = d / "IMPORTED"
    (d / "evil.py").write_text(f"open({str(marker)!r}, 'w').close()\ndef f(t):\n    return [0.0, 0.0, 0.0]\n")
    path = d / "suite.toml"
    mode = data.draw(st.sampled_from(["text"] * 8 + ["bad_utf8", "binary"]))
    raw = _suite_text(doc).encode()
    if mode == "bad_utf8":
        raw, bad = b"\xff" + raw, "not UTF-8"
    elif mode == "binary":
        raw, bad = data.draw(st.binary(min_size=1, max_size=80)), None
    path.write_bytes(raw)

    def call() -> Any:
        cwd = os.getcwd()
        os.chdir(d)  # a relative evil.py would be found here
        try:
            return make_suite_spec(suite=path, quick=True)
        finally:
            os.chdir(cwd)

    def check(spec: Any) -> None:
        keys = [c.key for c in spec.cells]
        if len(set(keys)) != len(keys):
            fail("suite files", "wrong_success", f"two cells share a file: {keys}")
        for k in keys:
            plain_name(k)

    try:
        run_one("suite files", call, check, bad=bad if mode != "binary" else None)
    finally:
        if marker.exists():
            fail("suite files", "wrong_success", "a kind named in the suite file was imported")


test_suite_files_fast, test_suite_files_long = test_random_suite_files
del test_random_suite_files


# -- runs replayed by animate -----------------------------------------------------------------

_RUN: list[Path] = []


def _saved_run() -> Path:
    if not _RUN:
        d = _scratch()
        cfg = make_run_config("wmsdm", "wdcmm", "circle", task_params={"duration": 0.1}, dt=0.01)
        simulate(cfg).save(d, "run")
        _RUN.append(d / "run.npz")
    return _RUN[0]


DAMAGE = {
    "none": None,
    "nan_r": "array r is not finite", "inf_w_arm": "w_arm", "backwards": "time", "complex_q": "complex",
    "string_t": "strings", "short_pose": "shape", "missing_q": "missing", "npy": "a .npy", "json_list": "JSON list",
    "json_null": "JSON null", "json_deep": "nested JSON", "json_binary": "binary JSON", "no_json": None,
    "robot_junk": "a robot of junk", "empty": "no step",
}


@profiles(fast=16, long=600)
def test_random_damaged_runs(data: Any) -> None:
    """A saved run with one random damage, through ``animate`` (an HTML of 5 frames): exit 2 for a
    damaged one, exit 0 with the page written for a sound one."""
    damage = data.draw(st.sampled_from(sorted(DAMAGE)))
    bad = DAMAGE[damage]
    d = _scratch()
    src = _saved_run()
    z = {k: v.copy() for k, v in np.load(src).items()}
    doc = json.loads(src.with_suffix(".json").read_text())
    json_text: str | bytes | None = json.dumps(doc)
    k = data.draw(st.integers(1, len(z["t"]) - 2))
    if damage == "nan_r":
        z["r"][k, data.draw(st.integers(0, 2))] = math.nan
    elif damage == "inf_w_arm":
        z["w_arm"][k] = data.draw(st.sampled_from([math.inf, -math.inf, math.nan]))
    elif damage == "backwards":
        z["t"][k] = z["t"][k - 1] - data.draw(st.floats(0, 1))
    elif damage == "complex_q":
        z["q"] = z["q"] * (1 + 1j)
    elif damage == "string_t":
        z["t"] = z["t"].astype(str)
    elif damage == "short_pose":
        z["pose"] = z["pose"][:-1]
    elif damage == "missing_q":
        z.pop("q")
    elif damage == "json_list":
        json_text = "[]"
    elif damage == "json_null":
        json_text = "null"
    elif damage == "json_deep":
        json_text = "[" * 100_000 + "]" * 100_000
    elif damage == "json_binary":
        json_text = data.draw(st.binary(min_size=1, max_size=40)).replace(b"{", b"") or b"\xff"
    elif damage == "no_json":
        json_text = None
    elif damage == "robot_junk":
        doc["params"]["robot"] = {"urdf": data.draw(st.sampled_from(["/dev/zero", "/", "x.urdf"])),
                                  "base_frame": "a", "ee_frame": "b", "name": "nosuch"}
        json_text = json.dumps(doc)
    elif damage == "empty":
        z = {key: v[:0] for key, v in z.items()}
    run = d / "r.npz"
    if damage == "npy":
        np.save(d / "r.npy", z["q"])
        os.replace(d / "r.npy", run)
    else:
        np.savez(run, **z)
    if isinstance(json_text, str):
        (d / "r.json").write_text(json_text)
    elif isinstance(json_text, bytes):
        (d / "r.json").write_bytes(json_text)
    page = d / "r.html"
    argv = ["animate", str(run), "--out", str(page), "--frames", "5"]

    def call() -> tuple[int, str]:
        e = io.StringIO()
        with redirect_stdout(io.StringIO()), redirect_stderr(e):
            rc = main(argv)
        err = e.getvalue()
        if "Traceback" in err or rc not in (0, 2):
            fail("damaged runs", "traceback", f"exit {rc}: {err[-800:]}")
        if rc == 2:
            from wdcmm_qp.errors import ConfigError

            errors = [ln for ln in err.splitlines() if "error:" in ln]
            if len(errors) != 1 or page.exists():
                fail("damaged runs", "wrong_success", f"exit 2 not one error line, or the page written: {err!r}")
            raise ConfigError(errors[0])
        return rc, err

    def check(_res: Any) -> None:
        if not page.is_file() or page.stat().st_size < 1000:
            fail("damaged runs", "wrong_success", "exit 0 without the page")

    run_one("damaged runs", call, check, bad=bad, seconds=60)


test_damaged_runs_fast, test_damaged_runs_long = test_random_damaged_runs
del test_random_damaged_runs


# -- --out paths ------------------------------------------------------------------------------

@profiles(fast=10, long=300)
def test_random_out_paths(data: Any) -> None:
    """``simulate`` or ``sweep`` into a hostile ``--out``: a link, a link in the cells' place, a name
    over 255 bytes, a file in the way, or a folder under a link (fine). Nothing is ever written
    outside ``--out``."""
    d = _scratch()
    outside = d / "outside"
    outside.mkdir()
    kind = data.draw(st.sampled_from(["plain", "link", "parent_link", "cells_link", "long", "file", "nested"]))
    cmd = data.draw(st.sampled_from(["simulate", "simulate", "sweep"]))
    out: Path = d / "out"
    bad: str | None = None
    if kind == "link":
        out = d / "link"
        out.symlink_to(outside)
        bad = "--out is a link"
    elif kind == "parent_link":
        (d / "plink").symlink_to(outside)
        out = d / "plink" / "sub"
    elif kind == "cells_link":
        out.mkdir()
        (out / "cells").symlink_to(outside)
        bad = "cells is a link" if cmd == "sweep" else None
    elif kind == "long":
        out = d / ("a" * data.draw(st.integers(256, 400)))
        bad = "a name over 255 bytes"
    elif kind == "file":
        (d / "f").write_text("")
        out = d / "f" / "out"
        bad = "--out under a file"
    elif kind == "nested":
        out = d / "a" / "b" / "c"
    argv = [cmd, "--task-param", "duration=0.1", "--out", str(out)]
    if cmd == "sweep":
        argv += ["--nu=0", "--eta=0", "--workers", "1", "--no-progress", "--no-plots"]

    def call() -> int:
        e = io.StringIO()
        with redirect_stdout(io.StringIO()), redirect_stderr(e):
            rc = main(argv)
        err = e.getvalue()
        if "Traceback" in err or rc not in (0, 2):
            fail("out paths", "traceback", f"exit {rc}: {err[-800:]}")
        if rc == 2:
            from wdcmm_qp.errors import OutputError

            errors = [ln for ln in err.splitlines() if "error:" in ln]
            if len(errors) != 1:
                fail("out paths", "traceback", f"exit 2 without exactly one error line: {err!r}")
            raise OutputError(errors[0])
        return rc

    def check(_rc: Any) -> None:
        written = list(outside.rglob("*"))
        if kind != "parent_link" and written:
            fail("out paths", "wrong_success", f"written outside --out: {written}")

    try:
        run_one("out paths", call, check, bad=bad, seconds=120)
    finally:
        if kind not in ("parent_link",) and list(outside.rglob("*")):
            fail("out paths", "wrong_success", f"written outside --out: {list(outside.rglob('*'))}")


test_out_paths_fast, test_out_paths_long = test_random_out_paths
del test_random_out_paths
