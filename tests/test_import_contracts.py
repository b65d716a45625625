"""The import contracts of pyproject.toml (``[tool.importlinter]``, docs/architecture.md): the layers
infra < core < optional plants < applications, and no two modules of a package importing each other.

The contracts are checked on the package's real import graph, and each is shown to fail on the same
graph with one offending import added (a core module importing an application; a cycle)."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import grimp
import pytest
from importlinter import configuration
from importlinter.application.use_cases import read_user_options
from importlinter.contracts.acyclic_siblings import AcyclicSiblingsContract
from importlinter.contracts.layers import LayersContract

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"
configuration.configure()  # import-linter's adapters (file readers), as its command line sets them
KINDS = {"layers": LayersContract, "acyclic_siblings": AcyclicSiblingsContract}


@pytest.fixture(scope="module")
def setup() -> tuple[Any, dict[str, Any]]:
    opts = read_user_options(str(PYPROJECT))
    skip_type_checking = opts.session_options["exclude_type_checking_imports"] == "True"
    graph = grimp.build_graph(*opts.session_options["root_packages"], exclude_type_checking_imports=skip_type_checking)
    contracts = {c["type"]: c for c in opts.contracts_options}
    return graph, {"session": opts.session_options, "contracts": contracts}


def _check(kind: str, graph: Any, setup: dict[str, Any]) -> bool:
    c = setup["contracts"][kind]
    contract = KINDS[kind](name=c["name"], session_options=setup["session"], contract_options=c)
    return bool(contract.check(graph, verbose=False).kept)


def test_the_contracts_are_the_two_declared() -> None:
    opts = read_user_options(str(PYPROJECT))
    assert sorted(c["type"] for c in opts.contracts_options) == ["acyclic_siblings", "layers"]
    assert opts.session_options["root_packages"] == ["wdcmm_qp"]


@pytest.mark.parametrize("kind", ["layers", "acyclic_siblings"])
def test_the_package_keeps_its_contracts(setup: tuple[Any, dict[str, Any]], kind: str) -> None:
    graph, s = setup
    assert _check(kind, graph, s)


@pytest.mark.parametrize("importer, imported", [
    ("wdcmm_qp.kinematics", "wdcmm_qp.sweep.run"),        # core -> application
    ("wdcmm_qp.qp.law", "wdcmm_qp.commands.simulate"),    # core -> application (a command)
    ("wdcmm_qp.errors", "wdcmm_qp.robot"),                 # bottom layer -> core
    ("wdcmm_qp.infra.files", "wdcmm_qp.simulator"),        # infra -> core
])
def test_the_layers_contract_fails_on_an_upward_import(setup: tuple[Any, dict[str, Any]], importer: str,
                                                        imported: str) -> None:
    graph, s = setup
    g = copy.deepcopy(graph)
    g.add_import(importer=importer, imported=imported, line_number=1, line_contents=f"import {imported}")
    assert not _check("layers", g, s)


@pytest.mark.parametrize("importer, imported", [
    ("wdcmm_qp.robot", "wdcmm_qp.kinematics"),             # kinematics imports robot
    ("wdcmm_qp.kernels.functions", "wdcmm_qp.kernels.qp_data"),
    ("wdcmm_qp.formulation", "wdcmm_qp.acceleration.law"),
])
def test_the_cycle_contract_fails_on_a_cycle(setup: tuple[Any, dict[str, Any]], importer: str,
                                             imported: str) -> None:
    graph, s = setup
    assert graph.find_shortest_chain(importer=imported, imported=importer) is not None  # the way back exists
    g = copy.deepcopy(graph)
    g.add_import(importer=importer, imported=imported, line_number=1, line_contents=f"import {imported}")
    assert not _check("acyclic_siblings", g, s)


def test_a_new_top_level_module_must_be_placed_in_a_layer(setup: tuple[Any, dict[str, Any]]) -> None:
    graph, s = setup
    g = copy.deepcopy(graph)
    g.add_module("wdcmm_qp.unplaced")
    assert not _check("layers", g, s)


def test_the_moved_names_keep_working() -> None:
    import wdcmm_qp as w
    import wdcmm_qp.acceleration as acc
    from wdcmm_qp.acc_simulation import simulate_acceleration
    from wdcmm_qp.acc_spec import check_formulation as moved
    from wdcmm_qp.acceleration.spec import check_formulation
    from wdcmm_qp.simulator import simulate_adaptive

    with pytest.warns(DeprecationWarning, match="acc_simulation"):
        assert acc.simulate_acceleration is simulate_acceleration
    assert w.simulate_acceleration is simulate_acceleration and w.simulate_adaptive is simulate_adaptive
    assert check_formulation is moved
    with pytest.raises(AttributeError):
        acc.no_such_name  # noqa: B018
