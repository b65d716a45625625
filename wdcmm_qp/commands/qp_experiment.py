"""``wdcmm-qp qp-experiment``: speed limits and acceleration bound, QP vs clipped closed form."""

from __future__ import annotations

import argparse
import math

from .common import add_max_steps_arg


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("qp-experiment", help="circle under speed/acceleration limits: QP vs naive clipping")
    p.add_argument("--out", default="results/qp_experiment", help="output directory")
    p.add_argument("--solver", default="daqp", help="QP solver for the QP variants (default daqp)")
    p.add_argument("--dt", type=float, default=0.01, help="time step [s]")
    p.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    add_max_steps_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..budget import check_step_count
    from ..errors import ConfigError
    from ..experiments.limits_experiment import run_limits_experiment
    from ..infra.files import check_out_dir
    from ..infra.lock import OutputLock
    from ..qp.backends import make_backend
    from ..trajectories import CircleTrajectory

    # every argument checked before anything is created
    if not math.isfinite(args.dt) or args.dt <= 0:
        raise ConfigError(f"--dt must be a finite positive time step [s], got {args.dt!r}", name="--dt",
                          value=args.dt)
    check_step_count(CircleTrajectory().duration, args.dt, args.max_steps or None)
    if args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}", name="--workers", value=args.workers)
    make_backend(args.solver, 8)
    check_out_dir(args.out)
    with OutputLock(args.out, command="wdcmm-qp qp-experiment"):
        exp = run_limits_experiment(args.out, solver=args.solver, dt=args.dt, workers=args.workers,
                                    figures=not args.no_figures)
    print((exp.out_dir / "report.md").read_text())
    return 0
