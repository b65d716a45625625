"""The scripts and files under examples/ run."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.mark.parametrize("script", ["second_arm.py",
                                    pytest.param("closed_form_vs_qp.py", marks=pytest.mark.slow)])
def test_example_script_runs(script: str, capsys) -> None:
    runpy.run_path(str(EXAMPLES / script), run_name="__main__")
    out = capsys.readouterr().out
    assert "max error" in out


def test_custom_formulation_file(tmp_path) -> None:
    from wdcmm_qp.cli import main

    assert main(["simulate", "--task", "v", "--task-param", "duration=4", "--formulation",
                 str(EXAMPLES / "custom_formulation.toml"), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "v_custom_wdcmm.npz").is_file()
