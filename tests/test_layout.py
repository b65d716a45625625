"""The package layout: the library core never imports the applications built on it, every package
says what it holds and may import, modules stay small, and moved modules keep their old path."""

from __future__ import annotations

import ast
import importlib
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "wdcmm_qp"
APPLICATIONS = ("paper", "sweep", "suite", "experiments", "bench", "commands", "cli")
MAX_LINES = 400


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Absolute names of the wdcmm_qp modules ``path`` imports (anywhere in the file)."""
    mod = _module_name(path)
    pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("wdcmm_qp")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.startswith("wdcmm_qp"):
                out.add(name)
                out |= {f"{name}.{a.name}" for a in node.names}
    return out


def _core_modules() -> list[Path]:
    return [p for p in ROOT.rglob("*.py")
            if p.relative_to(ROOT).parts[0].removesuffix(".py") not in APPLICATIONS
            and p.name != "reproduce.py"]  # the deprecated shim of wdcmm_qp.paper.reproduce


def test_the_core_never_imports_an_application() -> None:
    bad = {}
    for p in _core_modules():
        apps = {n for n in _imports(p) if n.count(".") and n.split(".")[1] in APPLICATIONS}
        if apps:
            bad[str(p.relative_to(ROOT))] = sorted(apps)
    assert not bad, f"core modules importing applications: {bad}"


def test_the_import_check_sees_relative_imports() -> None:
    # independent check of the parser above, on a module known to import wdcmm_qp.paper.claims
    names = _imports(ROOT / "paper" / "figures.py")
    assert "wdcmm_qp.paper.claims" in names and "wdcmm_qp.errors" in names


def test_every_package_says_what_it_holds_and_may_import() -> None:
    missing = []
    for init in ROOT.rglob("__init__.py"):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        if "import" not in doc.lower():
            missing.append(str(init.relative_to(ROOT)))
    assert not missing, f"packages without a docstring stating what they hold and may import: {missing}"


def test_no_module_is_over_the_size_cap() -> None:
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines()) for p in ROOT.rglob("*.py")}
    big = {name: n for name, n in sizes.items() if n > MAX_LINES}
    assert not big, f"modules over {MAX_LINES} lines: {big}"


def test_old_reproduce_path_works_with_a_deprecation_warning() -> None:
    import sys

    sys.modules.pop("wdcmm_qp.reproduce", None)
    with pytest.warns(DeprecationWarning, match="wdcmm_qp.paper"):
        old = importlib.import_module("wdcmm_qp.reproduce")
    from wdcmm_qp.paper import reproduce

    assert old.reproduce is reproduce


def test_sweep_api_keeps_its_path() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from wdcmm_qp.sweep import SweepTable, parse_values, run_sweep
    assert callable(run_sweep) and callable(parse_values) and SweepTable.__module__ == "wdcmm_qp.sweep.table"
