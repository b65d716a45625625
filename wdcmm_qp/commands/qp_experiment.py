"""``wdcmm-qp qp-experiment``: speed limits and acceleration bound, QP vs clipped closed form."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("qp-experiment", help="circle under speed/acceleration limits: QP vs naive clipping")
    p.add_argument("--out", default="results/qp_experiment", help="output directory")
    p.add_argument("--solver", default="daqp", help="QP solver for the QP variants (default daqp)")
    p.add_argument("--dt", type=float, default=0.01, help="time step [s]")
    p.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..config import make_run_config
    from ..experiments.limits_experiment import run_limits_experiment

    # the step and the solver, checked as a run configuration of the experiment before any run starts
    make_run_config("wmsdm", "wdcmm_qp_accel", "circle", dt=args.dt, law_options={"solver": args.solver}).make_law()
    exp = run_limits_experiment(args.out, solver=args.solver, dt=args.dt, workers=args.workers,
                                figures=not args.no_figures)
    print((exp.out_dir / "report.md").read_text())
    return 0
