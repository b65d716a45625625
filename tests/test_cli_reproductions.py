"""Adversarial command lines, each once a traceback, a hang or a wrong success: every one now exits 2
with one line on stderr naming the bad value, before anything is created in --out.

``S`` is ``simulate --task-param duration=0.05 --out OUT``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from wdcmm_qp.cli import main

S = ["simulate", "--task-param", "duration=0.05"]
SWEEP = ["sweep", "--task-param", "duration=0.05", "--no-progress", "--no-plots", "--workers", "1"]

FILES = {
    "limits5": 'law="qp"\nlimits=5\n[solver]\nname="daqp"\n',
    "parameters5": 'law="qp"\nparameters=5\n',
    "solver_str": 'law="qp"\nsolver="daqp"\n',
    "fallback5": 'law="qp"\nfallback=5\n[solver]\nname="daqp"\n',
    "settings5": 'law="qp"\n[solver]\nname="daqp"\nsettings=5\n',
    "parameters_array": 'law="qp"\n[[parameters]]\nnu=1\n',
    "lambda5": 'law="wdcmm"\n[parameters]\nLambda = 5\n',
    "deep": "a=" + "[" * 5000 + "]" * 5000 + "\n",
    "limitz": 'law="qp"\n[limitz]\njoint_velocity=0.3\n[solver]\nname="daqp"\n',
    "limits_closed_form": 'law="wdcmm"\n[limits]\njoint_velocity=0.3\n',
    "fallback_unknown": 'law="qp"\n[solver]\nname="daqp"\n[fallback]\npolicy="zero"\nextra=1\n',
    "solver_on_clipped": 'law="clipped"\n[solver]\nname="daqp"\n',
    "warm_start2": 'law="qp"\n[solver]\nname="daqp"\nwarm_start=2\n',
    "name_table": 'law="qp"\nname={a=1}\n',
}

CASES: dict[str, tuple[list[str], str]] = {
    # formulation tables of the wrong type
    "limits=5": ([*S, "--formulation", "{limits5}"], "[limits] must be a table"),
    "parameters=5": ([*S, "--formulation", "{parameters5}"], "[parameters] must be a table"),
    'solver="daqp"': ([*S, "--formulation", "{solver_str}"], "[solver] must be a table"),
    "fallback=5": ([*S, "--formulation", "{fallback5}"], "[fallback] must be a table"),
    "[solver] settings=5": ([*S, "--formulation", "{settings5}"], "settings"),
    "[[parameters]]": ([*S, "--formulation", "{parameters_array}"], "[parameters] must be a table"),
    # a scalar Lambda
    "--param Lambda=5": ([*S, "--param", "Lambda=5"], "got 5"),
    "--param Lambda=null": ([*S, "--param", "Lambda=null"], "got None"),
    "--param Lambda=true": ([*S, "--param", "Lambda=true"], "got True"),
    "TOML Lambda = 5": ([*S, "--formulation", "{lambda5}"], "got 5"),
    "sweep --param Lambda=5": ([*SWEEP, "--nu", "1", "--eta", "0", "--param", "Lambda=5"], "got 5"),
    # non-UTF-8 formulation and robot files
    "simulate --formulation b.toml": ([*S, "--formulation", "{b}"], "UTF-8"),
    "simulate --robot b.toml": ([*S, "--robot", "{b}"], "b.toml"),
    "reproduce --robot b.toml": (["reproduce", "--robot", "{b}"], "b.toml"),
    "sweep --formulation b.toml": ([*SWEEP, "--nu", "1", "--eta", "0", "--formulation", "{b}"], "UTF-8"),
    "sweep --robot b.toml": ([*SWEEP, "--nu", "1", "--eta", "0", "--robot", "{b}"], "b.toml"),
    # task parameters, nesting, time steps
    "--task-param name=x": ([*S, "--task-param", "name=x"], "'name'"),
    "5000-deep TOML": ([*S, "--formulation", "{deep}"], "TOML"),
    "--dt 5e-324": ([*S, "--dt", "5e-324"], "5e-324"),
    "--integrator RK45 --dt 1e-300": ([*S, "--integrator", "RK45", "--dt", "1e-300"], "5e+298 steps"),
    # bench arguments
    "bench --stride 0": (["bench", "--stride", "0"], "--stride"),
    "bench --stride -1": (["bench", "--stride", "-1"], "--stride"),
    "bench --timeout nan": (["bench", "--timeout", "nan"], "got nan"),
    "bench --timeout 0": (["bench", "--timeout", "0"], "got 0.0"),
    "bench --timeout -1": (["bench", "--timeout", "-1"], "got -1.0"),
    # hangs: caps on steps and cells, the count in the message
    "--dt 1e-9": ([*S, "--dt", "1e-9"], "5e+07 steps"),
    "duration=1e300": (["simulate", "--task-param", "duration=1e300"], "1e+302 steps"),
    "duration twice": ([*S, "--task-param", "duration=1e300"], "duration is given twice"),
    "sweep 1000 x 1000": ([*SWEEP, "--nu", "lin:0:1:1000", "--eta", "lin:0:1:1000", "--formulation", "wdcmm_qp",
                           "--solver", "daqp"], "1000000 cells"),
    "sweep --nu lin:0:1:1000000 --eta 0": ([*SWEEP, "--nu", "lin:0:1:1000000", "--eta", "0"], "1000000"),
    "sweep --dt 1e-9": ([*SWEEP, "--nu", "1", "--eta", "0", "--dt", "1e-9"], "5e+07 steps"),
    # wrong successes
    "[limitz]": ([*S, "--formulation", "{limitz}"], "did you mean [limits]?"),
    "[limits] on a closed-form law": ([*S, "--formulation", "{limits_closed_form}"], "reads no table"),
    "unknown [fallback] key": ([*S, "--formulation", "{fallback_unknown}"], "extra"),
    "[solver] on a clipped law": ([*S, "--formulation", "{solver_on_clipped}"], "solver"),
    "warm_start = 2": ([*S, "--formulation", "{warm_start2}"], "warm_start"),
    "name = {a=1}": ([*S, "--formulation", "{name_table}"], "name must be a string"),
    "qp-experiment --dt nan": (["qp-experiment", "--dt", "nan"], "got nan"),
    "qp-experiment --dt -1": (["qp-experiment", "--dt", "-1"], "got -1.0"),
    "qp-experiment --dt 0": (["qp-experiment", "--dt", "0"], "got 0.0"),
    "qp-experiment --dt inf": (["qp-experiment", "--dt", "inf"], "got inf"),
    "reproduce --dt 1e-9": (["reproduce", "--dt", "1e-9"], "steps"),
    # outputs that escape
    "--name ../b": ([*S, "--name", "../b"], "plain file name"),
    "--name /abs/p": ([*S, "--name", "{tmp}/abs/p"], "plain file name"),
}


@pytest.fixture
def files(tmp_path: Path) -> dict[str, str]:
    out = {"tmp": str(tmp_path)}
    for stem, text in FILES.items():
        (tmp_path / f"{stem}.toml").write_text(text)
        out[stem] = str(tmp_path / f"{stem}.toml")
    (tmp_path / "b.toml").write_bytes(b"\xff")  # not UTF-8
    out["b"] = str(tmp_path / "b.toml")
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_each_reproduction_exits_2_with_one_line_before_any_output(case: str, files: dict[str, str],
                                                                   tmp_path: Path, capsys) -> None:
    args, fragment = CASES[case]
    out = tmp_path / "OUT"
    argv = [a.format(**files) for a in args] + ["--out", str(out)]
    rc = main(argv)
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert rc == 2, (rc, cap.err[-2000:])
    assert len(lines) == 1 and lines[0].startswith("wdcmm-qp: error: "), cap.err[-2000:]
    assert fragment in lines[0], (fragment, lines[0])
    assert cap.out == ""
    assert not out.exists(), "created before the input was rejected"
    assert not (tmp_path / "b.npz").exists() and not (tmp_path / "abs").exists()
