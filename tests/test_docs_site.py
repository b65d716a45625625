"""The documentation site: every page in the nav, the derivations included (not copied), the API page
generated from the docstrings, the pages installed with the package (``wdcmm-qp docs``), and the
command line's help naming only pages that exist."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from wdcmm_qp import cli
from wdcmm_qp.commands.docs import pages_dir

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
NAV_PAGE = re.compile(r"^\s*- (?:[^:\n]+: )?([\w./-]+\.md)\s*$", re.M)


def _nav_pages() -> list[str]:
    text = (ROOT / "mkdocs.yml").read_text()
    return NAV_PAGE.findall(text[text.index("\nnav:"):])


def test_every_page_is_in_the_nav_and_every_nav_entry_exists() -> None:
    nav = _nav_pages()
    pages = sorted(p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md"))
    missing = sorted(set(pages) - set(nav))
    assert not missing, f"pages missing from the nav of mkdocs.yml (add a line for each): {missing}"
    assert sorted(set(nav) - set(pages)) == [], "nav entries without a page"
    assert len(nav) == len(set(nav)), "a page listed twice"
    assert nav[0] == "index.md"


def test_derivations_are_included_not_copied() -> None:
    for page, source in (("derivations/qp.md", "formulations/qp_derivation.md"),
                         ("derivations/acceleration.md", "formulations/acc_derivation.md"),
                         ("derivations/mpc.md", "formulations/mpc_derivation.md")):
        text = (DOCS / page).read_text()
        assert f'--8<-- "{source}"' in text
        assert (ROOT / source).is_file()
        assert len(text.splitlines()) <= 3  # the include line (and a comment), never a copy


def test_api_page_documents_the_controller() -> None:
    from wdcmm_qp import controller

    api = (DOCS / "api.md").read_text()
    assert "::: wdcmm_qp.controller" in api and controller.Controller.__doc__
    for module in re.findall(r"^::: ([\w.]+)$", api, re.M):
        __import__(module)  # every documented module exists


def _help_texts() -> list[str]:
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.choices and "simulate" in a.choices)  # type: ignore[operator]
    return [parser.format_help(), *(p.format_help() for p in sub.choices.values())]  # type: ignore[union-attr]


def test_cli_names_only_pages_that_exist() -> None:
    pages = pages_dir()
    source = "\n".join(p.read_text() for p in [ROOT / "wdcmm_qp" / "cli.py",
                                                *sorted((ROOT / "wdcmm_qp" / "commands").glob("*.py"))])
    named = set(re.findall(r"docs/([\w./-]+\.md)", "\n".join([source, *_help_texts()])))
    assert named, "the command line names no page (the test would check nothing)"
    assert sorted(n for n in named if not (pages / n).is_file()) == []


def test_pages_are_installed_with_the_package() -> None:
    pages = pages_dir()
    assert (pages / "index.md").is_file() and (pages / "api.md").is_file()
    assert {p.name for p in DOCS.glob("*.md")} <= {p.name for p in pages.glob("*.md")}


def test_docs_command_prints_where_the_pages_are(capsys, monkeypatch) -> None:
    opened: list[str] = []
    monkeypatch.setattr("webbrowser.open", lambda uri: opened.append(uri) or True)
    assert cli.main(["docs"]) == 0
    out = capsys.readouterr().out
    assert str(pages_dir()) in out and "site:" in out and not opened
    assert cli.main(["docs", "--open"]) == 0
    assert len(opened) == 1 and opened[0].startswith("file://")
    assert opened[0].endswith(("/site/index.html", "/index.md"))


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("mkdocs") is None and not (Path(sys.executable).parent / "mkdocs").exists(),
                    reason="the docs extra is not installed (make docs installs it)")
def test_site_builds_strict(tmp_path: Path) -> None:
    mkdocs = shutil.which("mkdocs") or str(Path(sys.executable).parent / "mkdocs")
    proc = subprocess.run([mkdocs, "build", "--strict", "--site-dir", str(tmp_path / "site")], cwd=ROOT,
                          capture_output=True, text=True, timeout=600, env={"NO_MKDOCS_2_WARNING": "1",
                                                                             "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert 'id="wdcmm_qp.controller.Controller"' in (tmp_path / "site" / "api.html").read_text()


def test_sphinx_roles_become_code_in_the_api_reference() -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("sphinx_roles", ROOT / "docs_ext" / "sphinx_roles.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.plain("a :class:`~wdcmm_qp.errors.ConfigError` or :func:`wdcmm_qp.simulate`; :mod:`.infra`") == (
        "a `ConfigError` or `wdcmm_qp.simulate`; `.infra`")
    assert "docs_ext/sphinx_roles.py" in (ROOT / "mkdocs.yml").read_text()
