"""The command line imports only the command it runs; ``--help`` and the errors still see them all."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

from wdcmm_qp import cli


@pytest.mark.parametrize("module", cli.COMMANDS)
def test_each_module_registers_its_command_name(module: str) -> None:
    parser = cli.build_parser(cli.command_name(module))
    sub = next(a for a in parser._actions if a.dest == "command")
    assert list(sub.choices) == [cli.command_name(module)]  # type: ignore[union-attr]
    assert importlib.import_module(f"wdcmm_qp.commands.{module}")


def test_the_full_parser_has_every_command() -> None:
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command")
    assert sorted(sub.choices) == sorted(cli.command_name(m) for m in cli.COMMANDS)  # type: ignore[union-attr]


def test_a_command_does_not_import_the_others() -> None:
    code = ("import sys, wdcmm_qp.cli as c\n"
            "try:\n    c.main(['reproduce', '--help'])\nexcept SystemExit:\n    pass\n"
            "other = sorted(m for m in sys.modules if m.startswith('wdcmm_qp.commands.') and "
            "m not in ('wdcmm_qp.commands.reproduce',))\n"
            "assert not other, other\n"
            "assert 'wdcmm_qp.experiments.constrained' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120, capture_output=True)


def test_an_unknown_command_lists_them_all(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as ei:
        cli.main(["no-such"])
    assert ei.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice" in err and all(f"'{cli.command_name(m)}'" in err for m in cli.COMMANDS)


def test_the_command_preloads_what_reproduce_preloads() -> None:
    from wdcmm_qp.commands.reproduce import WORKER_PRELOAD
    from wdcmm_qp.paper.reproduce import PRELOAD

    assert WORKER_PRELOAD == PRELOAD


def test_the_package_names_resolve_lazily() -> None:
    import wdcmm_qp

    for name in wdcmm_qp.__all__:
        assert getattr(wdcmm_qp, name) is not None, name
    assert set(wdcmm_qp.__all__) - {"__version__"} == {n for names in wdcmm_qp._LAZY.values() for n in names}
    with pytest.raises(AttributeError):
        wdcmm_qp.no_such_name  # noqa: B018
    code = ("import sys, wdcmm_qp.cli\n"
            "heavy = [m for m in ('numpy', 'casadi', 'pydantic', 'wdcmm_qp.config') if m in sys.modules]\n"
            "assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120, capture_output=True)
