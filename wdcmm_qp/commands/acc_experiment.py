"""``wdcmm-qp acc-experiment``: velocity-level vs acceleration-level Scheme 2 (closed form and QP with
limits) on the paper's circle and V."""

from __future__ import annotations

import argparse

from ..experiments.acceleration.runs import DEFAULT_TASKS, DEFAULT_VARIANTS, TASKS, VARIANTS
from .common import add_compiled_args, add_experiment_args, comma_names, use_compiled


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("acc-experiment", help="velocity level vs acceleration level (closed form, QP with "
                       "acceleration and velocity limits) on the circle and the V")
    p.add_argument("--out", default="results/acc_experiment", help="output directory")
    p.add_argument("--tasks", type=comma_names, default=None,
                   help=f"comma-separated subset of {list(TASKS)} (default {','.join(DEFAULT_TASKS)})")
    p.add_argument("--variants", type=comma_names, default=None,
                   help=f"comma-separated subset of {list(VARIANTS)} (default {','.join(DEFAULT_VARIANTS)})")
    add_experiment_args(p)
    add_compiled_args(p)
    p.set_defaults(func=run)


def _check_steps(tasks: list[str] | None, dt: float) -> None:
    """The step of every run, and its count against the step cap, checked before anything is created.

    Raises:
        ConfigError: dt not a finite positive step [s], or a run of more steps than the cap.
    """
    import math

    from ..budget import MAX_STEPS, check_step_count
    from ..errors import ConfigError
    from ..trajectories import make_trajectory

    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"--dt must be a finite positive step, got {dt!r} s", name="dt", value=dt)
    for name in tasks or list(DEFAULT_TASKS):
        if name in TASKS:  # an unknown one is named by the experiment
            kind, params = TASKS[name]
            duration = make_trajectory(kind, **params).duration
            n = check_step_count(duration, dt, None)
            if n > MAX_STEPS:
                raise ConfigError(f"--dt {dt:g}: the {name} run of {duration:g} s takes {n:.4g} steps, more than the "
                                  f"cap of {MAX_STEPS}; use a larger dt", name="dt", value=dt)


def run(args: argparse.Namespace) -> int:
    use_compiled(args)  # --no-compiled: every run of the command in the Python loop
    from ..experiments.acceleration import run_acceleration_experiment
    from ..infra.lock import deferred_lock

    _check_steps(args.tasks, args.dt)
    with deferred_lock(args.out, command="wdcmm-qp acc-experiment"):  # taken once the inputs are checked
        exp = run_acceleration_experiment(args.out, tasks=args.tasks, variants=args.variants, solver=args.solver,
                                          dt=args.dt, workers=args.workers, figures=not args.no_figures,
                                          progress=not args.no_progress)
    print((exp.out_dir / "report.md").read_text())
    return 0
