"""Command-line interface: ``wdcmm-qp <command> ...``.

Each command lives in its own module under :mod:`wdcmm_qp.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (the handler, returning an exit
code). Exit codes:

* 0: done;
* 2: bad input or unusable output -- a :class:`~wdcmm_qp.errors.WdcmmError` (or a malformed
  command line), printed as one line on stderr, never a traceback, before anything is written;
* 3: a run stopped early (:class:`~wdcmm_qp.errors.SimulationError`: a non-finite velocity, a
  failed QP step); what was recorded up to the failure is written, and the error is one line;
* 130: interrupted (Ctrl-C).
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import NoReturn

from .errors import SimulationError, WdcmmError
from .infra.suggest import did_you_mean
from .version import __version__

COMMANDS = ("simulate", "reproduce", "qp_experiment", "acc_experiment", "bench", "sweep", "suite", "animate", "plan",
            "docs", "physics_experiment")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, like every other error (exit code 2), and
    suggest the closest option or choice to a misspelt one (:mod:`wdcmm_qp.infra.suggest`)."""

    def error(self, message: str) -> NoReturn:
        bad = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if bad:
            message += did_you_mean(bad.group(1), re.findall(r"'([^']*)'", bad.group(2)))
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_known_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                         namespace: argparse.Namespace | None = None) -> tuple[argparse.Namespace, list[str]]:
        ns, extras = super().parse_known_args(args, namespace)
        if extras and self._subparsers is None and any(a.startswith("-") for a in extras):
            self.error(f"unrecognized arguments: {' '.join(extras)}{_option_hint(self, extras)}")
        return ns, extras


def _option_hint(parser: argparse.ArgumentParser, extras: Sequence[str]) -> str:
    """``"; did you mean --x?"`` for the first unknown option among ``extras``, or ``""``."""
    options = [o for o in parser._option_string_actions if o.startswith("--")]
    for arg in extras:
        if arg.startswith("--"):
            return did_you_mean(arg.split("=", 1)[0], options, quote=str)
    return ""


def command_name(module: str) -> str:
    """The command a module of :data:`COMMANDS` registers (``qp_experiment`` -> ``qp-experiment``)."""
    return module.replace("_", "-")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every command, or only of the command ``only`` (its module alone is imported:
    a command's start-up does not pay for the others' imports)."""
    parser = _Parser(prog="wdcmm-qp", description="WDCMM coordinated motion planning "
                     "of wheeled mobile manipulators (closed form and QP).")
    parser.add_argument("--version", action="version", version=f"wdcmm-qp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        if only is not None and command_name(name) != only:
            continue
        try:
            mod = importlib.import_module(f".commands.{name}", __package__)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.endswith(f"commands.{name}"):
                continue  # command not built yet
            raise
        mod.register(sub)
    return parser


def _requested(argv: Sequence[str]) -> str | None:
    """The command named by ``argv`` when it is the first argument and a known command, else None."""
    if argv and argv[0] in {command_name(n) for n in COMMANDS}:
        return argv[0]
    return None


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


@contextmanager
def _command_environment() -> Iterator[None]:
    """What a command sets in the environment for its worker processes (``--no-compiled``:
    ``$WDCMM_QP_COMPILED``) ends with the command, so that a second ``main()`` in the same process
    starts from the caller's environment."""
    saved = dict(os.environ)
    try:
        yield
    finally:
        for key in set(os.environ) - set(saved):
            del os.environ[key]
        for key, value in saved.items():
            if os.environ.get(key) != value:
                os.environ[key] = value


def main(argv: Sequence[str] | None = None) -> int:
    args_in = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_requested(args_in))
    args = parser.parse_args(args_in)
    try:
        with warnings.catch_warnings(), _command_environment():  # results are checked, errors are one line
            warnings.simplefilter("ignore", RuntimeWarning)
            return int(args.func(args) or 0)
    except SimulationError as exc:
        print(f"wdcmm-qp: error: {_one_line(exc)}", file=sys.stderr)
        return 3
    except WdcmmError as exc:
        print(f"wdcmm-qp: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`
        return 0
    except KeyboardInterrupt:
        print("wdcmm-qp: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
