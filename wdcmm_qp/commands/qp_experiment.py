"""``wdcmm-qp qp-experiment``: circle and V under velocity limits, closed form vs clipping vs the QPs;
``--damper-sweep``: the tracking-first QP's damper trade-off instead; ``--tolerance-sweep``: the
effect of its tracking tolerance kappa."""

from __future__ import annotations

import argparse

from ..errors import ConfigError
from ..experiments.constrained.damper_sweep import FLOORS, GAINS
from ..experiments.constrained.runs import SCHEMES, TASKS, VARIANTS
from ..experiments.constrained.tolerance_sweep import KAPPAS
from .common import add_compiled_args, add_experiment_args, add_max_steps_arg, comma_names, comma_numbers, use_compiled


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("qp-experiment", help="circle and V under velocity limits: closed form, clipping, "
                       "weighted / tracking-first / time-scaled QP")
    p.add_argument("--out", default="results/qp_experiment", help="output directory")
    p.add_argument("--tasks", type=comma_names, default=None,
                   help=f"comma-separated subset of {list(TASKS)} (default all; the damper sweep: circle)")
    p.add_argument("--schemes", type=comma_names, default=None,
                   help=f"comma-separated subset of {list(SCHEMES)} (default all; the damper sweep: wdcmm)")
    p.add_argument("--variants", type=comma_names, default=None,
                   help=f"comma-separated subset of {list(VARIANTS)} (default all)")
    p.add_argument("--no-plan", action="store_true",
                   help="skip the whole-task plan rows (wdcmm_qp.planning; cached in --out, minutes when not)")
    add_experiment_args(p)
    p.add_argument("--damper-sweep", action="store_true",
                   help="run the tracking-first QP over damper floor x gain instead of the experiment")
    p.add_argument("--floors", type=comma_numbers, default=None,
                   help=f"damper floors for --damper-sweep, fractions of w_arm(0) (default {list(FLOORS)})")
    p.add_argument("--gains", type=comma_numbers, default=None,
                   help=f"damper gains for --damper-sweep [1/s] (default {list(GAINS)})")
    p.add_argument("--tolerance-sweep", action="store_true",
                   help="run the tracking-first QP over tracking tolerances kappa instead of the experiment")
    p.add_argument("--kappas", type=comma_numbers, default=None,
                   help=f"tracking tolerances for --tolerance-sweep [-] (default {list(KAPPAS)})")
    add_max_steps_arg(p)
    add_compiled_args(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    use_compiled(args)  # --no-compiled: every run of the command in the Python loop
    from ..config import make_run_config
    from ..experiments.constrained import run_constrained_experiment, run_damper_sweep
    from ..infra.lock import deferred_lock

    # the step, its cap and the solver, checked as one run configuration before anything is created
    for task in args.tasks or list(TASKS):
        make_run_config(formulation="wdcmm_qp", task=task if task in TASKS else "circle", dt=args.dt,
                        law_options={"solver": args.solver}, max_steps=args.max_steps or None).make_law()

    common = {"tasks": args.tasks, "schemes": args.schemes, "solver": args.solver, "dt": args.dt,
              "workers": args.workers, "figures": not args.no_figures, "progress": not args.no_progress}
    if args.damper_sweep and args.tolerance_sweep:
        raise ConfigError("give --damper-sweep or --tolerance-sweep, not both", name="tolerance_sweep", value=True)
    for opt, value, mode, on in (("--floors", args.floors, "--damper-sweep", args.damper_sweep),
                                 ("--gains", args.gains, "--damper-sweep", args.damper_sweep),
                                 ("--kappas", args.kappas, "--tolerance-sweep", args.tolerance_sweep)):
        if value is not None and not on:
            raise ConfigError(f"{opt} applies to {mode} only; add {mode}, or leave {opt} out", name=opt, value=value)
    with deferred_lock(args.out, command="wdcmm-qp qp-experiment"):  # taken once the inputs are checked
        if args.tolerance_sweep:
            from ..experiments.constrained.tolerance_sweep import run_tolerance_sweep

            if args.variants is not None:
                raise ConfigError("--variants does not apply to --tolerance-sweep", name="variants",
                                  value=args.variants)
            common.pop("figures")
            tol = run_tolerance_sweep(args.out, kappas=tuple(KAPPAS if args.kappas is None else args.kappas), **common)
            print((tol.out_dir / "tolerance_sweep.md").read_text())
            return 0
        if args.damper_sweep:
            if args.variants is not None:
                raise ConfigError("--variants does not apply to --damper-sweep (it runs the tracking-first QP "
                                  "and its references)", name="variants", value=args.variants)
            sweep = run_damper_sweep(args.out, floors=tuple(FLOORS if args.floors is None else args.floors),
                                     gains=tuple(GAINS if args.gains is None else args.gains), **common)
            print((sweep.out_dir / "damper_sweep.md").read_text())
            return 0
        variants = args.variants
        if args.no_plan:
            variants = [v for v in (variants or list(VARIANTS)) if v != "plan"]
        exp = run_constrained_experiment(args.out, variants=variants, **common)
    print((exp.out_dir / "report.md").read_text())
    return 0
