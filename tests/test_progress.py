"""The progress bar of a batch of jobs (wdcmm_qp.infra.progress): on stderr, drawn before the first job,
at the total when done, off when asked; the results in submission order; a job's error raised."""

from __future__ import annotations

import pytest

from wdcmm_qp.infra.parallel import InlineExecutor
from wdcmm_qp.infra.progress import run_with_progress


def _square(x: int) -> int:
    if x < 0:
        raise ValueError(f"negative {x}")
    return x * x


def test_bar_on_stderr_and_results_in_order(capsys) -> None:
    assert run_with_progress(InlineExecutor(), _square, [(3,), (1,), (2,)], desc="demo") == [9, 1, 4]
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "demo:" in captured.err and "0/3" in captured.err and "3/3" in captured.err


def test_bar_off(capsys) -> None:
    assert run_with_progress(InlineExecutor(), _square, [(2,)], desc="demo", enabled=False) == [4]
    assert capsys.readouterr().err == ""


def test_a_failed_job_is_raised_after_all_finished(capsys) -> None:
    with pytest.raises(ValueError, match="negative -1"):
        run_with_progress(InlineExecutor(), _square, [(1,), (-1,), (2,)], desc="demo")
    assert "3/3" in capsys.readouterr().err


def test_simulated_time_bar_follows_the_run(capsys) -> None:
    import wdcmm_qp as w
    from wdcmm_qp.infra.progress import simulated_time_bar, tick

    seen: list[float] = []
    tick(1.0)  # outside a bar: nothing happens
    with simulated_time_bar(2.0, desc="demo"):
        res = w.simulate(task=w.CircleTrajectory(duration=2.0), dt=0.05)
        seen.append(len(res.t))
    err = capsys.readouterr().err
    assert "demo:" in err and "0.0/2.0 s simulated" in err and "2.0/2.0 s simulated" in err
    assert seen == [41]


def test_simulated_time_bar_stops_where_the_run_stopped(capsys) -> None:
    from wdcmm_qp.infra.progress import simulated_time_bar, tick

    with pytest.raises(RuntimeError), simulated_time_bar(10.0, desc="demo"):
        tick(2.5)
        raise RuntimeError("stopped")
    err = capsys.readouterr().err
    assert "2.5/10.0 s simulated" in err and "10.0/10.0" not in err


def test_simulate_command_draws_the_bar_unless_told_not_to(tmp_path, capsys) -> None:
    from wdcmm_qp.cli import main

    assert main(["simulate", "--task-param", "duration=1", "--dt", "0.05", "--out", str(tmp_path / "a")]) == 0
    assert "1.0/1.0 s simulated" in capsys.readouterr().err
    assert main(["simulate", "--task-param", "duration=1", "--dt", "0.05", "--no-progress",
                 "--out", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().err == ""


def test_a_count_without_total(capsys) -> None:
    from wdcmm_qp.infra.progress import tick, ticked_bar

    with ticked_bar(None, desc="frames", unit="frame"):
        for k in range(5):
            tick(k + 1)
    err = capsys.readouterr().err
    assert "frames:5frame" in err.replace(" ", "")
