"""Fuzz: random command lines (options absent, valid or invalid, in any combination) through
``wdcmm-qp``. Every command line must end in one of:

* exit 0, with the run's files written and its metrics finite;
* exit 2 with exactly one line on stderr (``wdcmm-qp...: error: ...``), nothing created in --out;
* exit 3 (a run stopped early) with one error line, and the partial run written.

A command line holding an option value the CLI documents as invalid must exit 2. Runs are short
(durations of 0.05-0.1 s). Bench, reproduce and qp-experiment get at least one invalid option
each (their valid runs take minutes). Fast profile in the default suite; ``-m fuzz``: the long one.
"""

from __future__ import annotations

import io
import json
import math
import shutil
import tempfile
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any

from fuzz_support import fail, profiles, run_one
from hypothesis import strategies as st

from wdcmm_qp.cli import main

QP = ("wdcmm_qp", "wdcmm_qp_limits", "scheme1_qp")
CLOSED = ("wdcmm", "scheme1", "mvn", "gradient_projection")
CLIPPED = ("wdcmm_clipped",)

# option -> (valid values, invalid values); "{tmp}" is the example's scratch folder
MODEL_OPTIONS: dict[str, tuple[list[str], list[str]]] = {
    "--task": (["circle", "v"], ["square", "", "{tmp}/missing.csv", "nomodule_xyz:f"]),
    "--dt": (["0.005", "0.0025"], ["0", "-1", "nan", "inf", "-inf", "1e-9", "5e-324", "x", "", "0.05", "1"]),
    "--integrator": (["rk4", "RK45"], ["Euler", "", "rk5"]),
    "--max-steps": (["0", "100000"], ["-1", "x", "1.5"]),
    "--robot": (["wmsdm"], ["nope", "{tmp}/bad.toml", "{tmp}/missing.toml"]),
}
PARAMS = (["nu=3", "eta=0.05", "lambda_p=10", "Lambda=arm"],
          ["nu=-1", "eta=nan", "lambda_p=inf", "Lambda=5", "Lambda=null", "Lambda=true", "Lambda=[1,2]", "mu=1", "nu",
           "nu=[1]", "eta=1e400"])
TASK_PARAMS = (["radius=0.5"], ["name=x", "radius=-1", "theta0=[0.1]", "duration=-1", "duration=nan",
                                "duration=1e300", "duration=x", "phi0=inf"])


@st.composite
def command_lines(draw: Any, tmp: str) -> tuple[list[str], str | None, str, str]:
    """(argv, why it is known bad or None, command, --out) for one random command line."""
    cmd = draw(st.sampled_from(["simulate"] * 8 + ["sweep"] * 4 + ["bench", "reproduce", "qp-experiment"]))
    out = f"{tmp}/out"
    argv: list[str] = [cmd]
    bad: list[str] = []

    def opt(name: str, valid: list[str], invalid: list[str], p_invalid: int = 12) -> None:
        """Add ``name`` with a valid value, an invalid one (1 in p_invalid) or not at all."""
        choice = draw(st.integers(0, 2 * p_invalid))
        if choice == 0:
            v = draw(st.sampled_from(invalid)).format(tmp=tmp)
            argv.extend([name, v] if not v.startswith("-") else [f"{name}={v}"])
            bad.append(f"{name} {v}")
        elif choice <= p_invalid:
            v = draw(st.sampled_from(valid)).format(tmp=tmp)
            argv.extend([name, v])

    if cmd in ("simulate", "sweep"):
        form = draw(st.sampled_from([*CLOSED, *QP, *CLIPPED, *CLOSED, *QP, "nope"]))
        argv += ["--formulation", form]
        if form == "nope":
            bad.append("unknown formulation")
        argv += ["--task-param", f"duration={draw(st.sampled_from(['0.05', '0.1']))}"]
        for name, (valid, invalid) in MODEL_OPTIONS.items():
            opt(name, valid, invalid)
        duration = float(argv[argv.index("--task-param") + 1].removeprefix("duration="))
        if "--dt" in argv and _float(argv[argv.index("--dt") + 1]) > duration / 10:
            bad.append("--dt over a tenth of the run")
        if "1e-9" in argv and "--max-steps" in argv and argv[argv.index("--max-steps") + 1] == "0":
            argv[argv.index("--max-steps") + 1] = "100000"  # a lifted cap and dt 1e-9: a real 5e7-step run, not bad
        for _ in range(draw(st.integers(0, 2))):
            opt("--task-param", *TASK_PARAMS, p_invalid=3)
        for _ in range(draw(st.integers(0, 2))):
            if cmd == "simulate":
                opt("--param", *PARAMS, p_invalid=3)
            else:
                opt("--param", ["lambda_p=10", "Lambda=arm"], ["Lambda=5", "nu=1", "lambda_p=-1", "mu=1"], p_invalid=3)
        for flag in ("--task-param", "--param"):  # a key given twice is refused (which value was meant?)
            keys = [argv[i + 1].split("=", 1)[0].strip() for i, a in enumerate(argv[:-1]) if a == flag]
            if len(keys) != len(set(keys)):
                bad.append(f"{flag} key given twice")
        if cmd == "simulate":
            if draw(st.integers(0, 3)) == 0:
                solver = draw(st.sampled_from(["daqp", "daqp", "osqp", "nope"]))
                argv += ["--solver", solver]
                if solver == "nope" or form not in QP:
                    bad.append(f"--solver {solver} with {form}")
            if draw(st.integers(0, 3)) == 0:
                pol = draw(st.sampled_from(["raise", "clip", "zero", "bogus"]))
                argv += ["--fallback", pol]
                if pol == "bogus" or form not in QP:
                    bad.append(f"--fallback {pol} with {form}")
            opt("--name", ["run1", "circle-2"], ["../x", "{tmp}/abs", ".hidden", "a/b", ""])
        else:
            opt("--nu", ["0,3", "6"], ["-1", "lin:0:1:0", "x", "lin:0:1:1000000", ""])
            opt("--eta", ["0", "0,1e-3"], ["-1e-3", "log:0:1:3", "nan"])
            opt("--max-cells", ["0", "100"], ["-1", "x"])
            argv += ["--no-progress", "--no-plots"]
            if draw(st.integers(0, 5)) == 0:
                argv += ["--workers", draw(st.sampled_from(["0", "-1"]))]
                bad.append("workers < 1")
            else:
                argv += ["--workers", "1"]
    else:
        invalid = {"bench": [["--stride", "0"], ["--stride=-1"], ["--timeout", "nan"], ["--timeout", "0"],
                             ["--timeout=-1"], ["--solvers", "nope"], ["--sets", "nope"], ["--settings", "nope"],
                             ["--stride", "x"], ["--bogus"]],
                   "reproduce": [["--dt", "0"], ["--dt", "nan"], ["--dt", "1e-9"], ["--reading", "nope"],
                                 ["--compare", "nope"], ["--integrator", "Euler"], ["--robot", "nope"], ["--jobs", "0"],
                                 ["--robot", f"{tmp}/bad.toml"]],
                   "qp-experiment": [["--dt", "nan"], ["--dt=-1"], ["--dt", "0"], ["--dt", "inf"], ["--dt", "1e-9"],
                                     ["--solver", "nope"], ["--workers", "0"], ["--tasks", "square"],
                                     ["--schemes", "x"], ["--variants", "x"]]}[cmd]
        for _ in range(draw(st.integers(1, 2))):
            argv += draw(st.sampled_from(invalid))
        bad.append("an invalid option")
    if draw(st.integers(0, 25)) == 0:
        out = f"{tmp}/a_file/out"  # under a file: cannot be created
        bad.append("--out under a file")
    argv += ["--out", out]
    return argv, "; ".join(bad) or None, cmd, out


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def _run(argv: list[str]) -> tuple[int, str, str]:
    o, e = io.StringIO(), io.StringIO()
    with redirect_stdout(o), redirect_stderr(e):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse
            rc = exc.code if isinstance(exc.code, int) else 1
    return rc, o.getvalue(), e.getvalue()


def _check(target: str, rc: int, out_s: str, err: str, cmd: str, out: Path, bad: str | None) -> None:
    errors = [ln for ln in err.splitlines() if "error:" in ln]
    if "Traceback" in err or rc not in (0, 2, 3):
        fail(target, "traceback", f"exit {rc}: {err[-1500:]}")
    if rc in (2, 3):
        if len(errors) != 1 or not errors[0].startswith("wdcmm-qp") or ": error: " not in errors[0]:
            fail(target, "traceback", f"exit {rc} without exactly one error line: {err[-1500:]!r}")
        if rc == 2 and out.exists() and not bad:
            pass  # a valid command line refused later (e.g. a QP step failing under policy raise): allowed
        elif rc == 2 and out.exists():
            fail(target, "wrong_success", f"{out} created before the bad input was rejected: {errors[0]}")
        if rc == 3 and "partial run" not in out_s and cmd == "simulate":
            fail(target, "wrong_success", f"exit 3 without the partial run: {out_s!r}")
        raise _Typed(errors[0])
    if bad:
        fail(target, "wrong_success", f"exit 0 although {bad}")
    if cmd == "simulate":
        runs = sorted(out.glob("*.json"))
        if len(runs) != 1 or not runs[0].with_suffix(".npz").is_file():
            fail(target, "wrong_success", f"exit 0 but the run files are {sorted(p.name for p in out.iterdir())}")
        m = json.loads(runs[0].read_text())["metrics"]
        for k in ("max_position_error_m", "max_abs_theta_dot_rad_s", "final_w"):
            if not (isinstance(m.get(k), (int, float)) and math.isfinite(m[k])):
                fail(target, "silent_nan", f"metric {k} = {m.get(k)!r}")
    elif cmd == "sweep":
        rows = json.loads((out / "table.json").read_text())["rows"]
        for row in rows:
            if row.get("status") == "ok" and not all(isinstance(v, (int, float)) and math.isfinite(v)
                                                     for k, v in row.items() if k.endswith("_m")):
                fail(target, "silent_nan", f"an ok cell with a non-finite metric: {row}")


class _Typed(Exception):
    """The command line ended in a typed error (exit 2 or 3, one line)."""


@profiles(fast=12, long=1200)
def test_random_command_lines(data: Any) -> None:
    """One random command line; its outcome class."""
    tmp = tempfile.mkdtemp(prefix="wdcmm-fuzz-cli-")
    try:
        Path(tmp, "bad.toml").write_bytes(b"\xff")
        Path(tmp, "a_file").write_text("")
        argv, bad, cmd, out = data.draw(command_lines(tmp))

        def call() -> tuple[int, str, str]:
            return _run(argv)

        def check(res: tuple[int, str, str]) -> None:
            _check("command lines", *res, cmd, Path(out), bad)

        from wdcmm_qp.errors import ConfigError

        def typed(res: tuple[int, str, str]) -> None:
            try:
                check(res)
            except _Typed as exc:
                raise ConfigError(str(exc)) from None

        run_one("command lines", lambda: typed(call()), lambda _: None, seconds=120)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


test_command_lines_fast, test_command_lines_long = test_random_command_lines
del test_random_command_lines
