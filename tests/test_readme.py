"""The README is a front page (at most 200 lines, its links resolve), and its Python examples, and those
of the library's page (docs/usage.md), run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
USAGE = README.parent / "docs" / "usage.md"


def test_readme_python_example_runs(tmp_path, monkeypatch) -> None:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python example"
    monkeypatch.chdir(tmp_path)
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    assert (tmp_path / "out" / "circle_scheme2.npz").is_file()


def test_usage_page_python_examples_run(tmp_path, monkeypatch) -> None:
    blocks = re.findall(r"```python\n(.*?)```", USAGE.read_text(), flags=re.S)
    assert len(blocks) >= 3, "docs/usage.md lost its examples"
    monkeypatch.chdir(tmp_path)
    for code in blocks:
        exec(compile(code, "docs/usage.md", "exec"), {"__name__": "usage"})
    assert (tmp_path / "out" / "circle_scheme2.npz").is_file()


def test_readme_is_a_front_page() -> None:
    lines = README.read_text().splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines; move the rest into a page of docs/"
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", "\n".join(lines))
    local = [t for t in links if "://" not in t and not t.startswith("mailto:")]
    assert local, "README links to no page"
    assert [t for t in local if not (README.parent / t).exists()] == []
    assert (README.parent / "docs" / "index.md").is_file()


def test_readme_names_the_test_command() -> None:
    text = README.read_text()
    assert "make test" in text and "make reproduce" in text
    ci = (README.parent / ".ci" / "run").read_text().splitlines()
    assert "make test" in ci and "make lint" in ci


@pytest.mark.parametrize("name", ["mvn", "scheme1", "wdcmm", "wdcmm_qp", "scheme1_qp", "wdcmm_qp_joint_limits"])
def test_readme_formulations_exist(name: str) -> None:
    from wdcmm_qp.formulation import available_formulations

    assert name in available_formulations() and f"`{name}" in README.read_text()


def test_readme_links_every_page_and_names_every_command() -> None:
    from wdcmm_qp.cli import build_parser

    text = README.read_text()
    pages = sorted(p.name for p in (README.parent / "docs").glob("*.md") if p.name != "index.md")
    assert [p for p in pages if f"(docs/{p})" not in text] == []
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    assert [c for c in sub.choices if f"`{c}`" not in text and f"wdcmm-qp {c}" not in text] == []
