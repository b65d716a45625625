"""``wdcmm-qp acc-experiment``: velocity-level vs acceleration-level Scheme 2 (closed form and QP with
limits) on the paper's circle and V."""

from __future__ import annotations

import argparse

from ..experiments.acceleration.runs import DEFAULT_TASKS, DEFAULT_VARIANTS, TASKS, VARIANTS


def _names(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("acc-experiment", help="velocity level vs acceleration level (closed form, QP with "
                       "acceleration and velocity limits) on the circle and the V")
    p.add_argument("--out", default="results/acc_experiment", help="output directory")
    p.add_argument("--tasks", type=_names, default=None,
                   help=f"comma-separated subset of {list(TASKS)} (default {','.join(DEFAULT_TASKS)})")
    p.add_argument("--variants", type=_names, default=None,
                   help=f"comma-separated subset of {list(VARIANTS)} (default {','.join(DEFAULT_VARIANTS)})")
    p.add_argument("--solver", default="daqp", help="QP solver for the QP variants (default daqp)")
    p.add_argument("--dt", type=float, default=0.01, help="time step [s]")
    p.add_argument("--workers", type=int, default=None, help="parallel processes (default: available cores)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..experiments.acceleration import run_acceleration_experiment

    exp = run_acceleration_experiment(args.out, tasks=args.tasks, variants=args.variants, solver=args.solver,
                                      dt=args.dt, workers=args.workers, figures=not args.no_figures)
    print((exp.out_dir / "report.md").read_text())
    return 0
