"""Command-line interface: ``wdcmm-qp <command> ...``.

Each command lives in its own module under :mod:`wdcmm_qp.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (the handler, returning an exit
code). Library errors (:class:`~wdcmm_qp.errors.WdcmmError`) are printed as one line on stderr with
exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from . import __version__
from .errors import SimulationError, WdcmmError

COMMANDS = ("simulate", "reproduce", "qp_experiment", "acc_experiment", "bench", "sweep")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="wdcmm-qp", description="WDCMM coordinated motion planning "
                                     "of wheeled mobile manipulators (closed form and QP).")
    parser.add_argument("--version", action="version", version=f"wdcmm-qp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f".commands.{name}", __package__)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.endswith(f"commands.{name}"):
                continue  # command not built yet
            raise
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except SimulationError as exc:
        print(f"wdcmm-qp: error: {exc}", file=sys.stderr)
        return 3
    except WdcmmError as exc:
        print(f"wdcmm-qp: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`
        return 0
    except KeyboardInterrupt:
        print("wdcmm-qp: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
