"""``wdcmm-qp physics-experiment``: the closed form, the limited QP and the time-scaled QP on the MuJoCo
plant, on the circle and the V, stiff and soft actuators, two floor frictions."""

from __future__ import annotations

import argparse

from .common import comma_names, comma_numbers


def register(sub: argparse._SubParsersAction) -> None:
    from ..experiments.physics import ACTUATORS, FRICTIONS, LAWS, TASKS

    p = sub.add_parser("physics-experiment", help="the velocity-level laws on the MuJoCo plant (needs the extra "
                       "physics), next to the kinematic runs")
    p.add_argument("--out", default="results/physics_experiment", help="output directory")
    p.add_argument("--laws", type=comma_names, default=None,
                   help=f"comma-separated subset of {list(LAWS)} (default: those the sampled loop runs)")
    p.add_argument("--tasks", type=comma_names, default=None, help=f"comma-separated subset of {list(TASKS)}")
    p.add_argument("--actuators", type=comma_names, default=None, help=f"comma-separated subset of {list(ACTUATORS)}")
    p.add_argument("--frictions", type=comma_numbers, default=None,
                   help=f"comma-separated subset of {list(FRICTIONS)} (wheel-floor sliding friction)")
    p.add_argument("--control-dt", type=float, default=0.01, help="control period [s] (default 0.01)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (on stderr)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..experiments.physics import run_physics_experiment
    from ..infra.lock import deferred_lock

    with deferred_lock(args.out, command="wdcmm-qp physics-experiment"):  # taken once the inputs are checked
        exp = run_physics_experiment(args.out, laws=args.laws, tasks=args.tasks, actuators=args.actuators,
                                     frictions=args.frictions, control_dt=args.control_dt,
                                     progress=not args.no_progress)
    print((exp.out_dir / "report.md").read_text())
    return 0
