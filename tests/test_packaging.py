"""The package list in pyproject.toml covers every package of the source tree (non-editable
``pip install .`` must ship all of them, formulations included)."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_every_package_is_listed() -> None:
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "wdcmm_qp").rglob("__init__.py")}
    found.add("wdcmm_qp.formulations")
    assert found <= listed, f"packages missing from pyproject.toml: {sorted(found - listed)}"
    assert (ROOT / "formulations" / "__init__.py").is_file()


def test_installed_package_has_its_data() -> None:
    import wdcmm_qp
    from wdcmm_qp.formulation import available_formulations, formulations_dir
    from wdcmm_qp.robot import ROBOTS_DIR

    assert {"mvn", "scheme1", "wdcmm", "wdcmm_qp"} <= set(available_formulations())
    assert (formulations_dir() / "qp_derivation.md").is_file()
    assert (ROBOTS_DIR / "wmsdm_arm.urdf").is_file()
    assert wdcmm_qp.__version__
