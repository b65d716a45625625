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
