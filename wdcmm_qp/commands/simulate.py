"""``wdcmm-qp simulate``: one run, written as ``<run>.npz`` + ``<run>.json``."""

from __future__ import annotations

import argparse
import json
from typing import Any

from .common import add_model_args, build_inputs, parse_assignments


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="simulate one task under one formulation")
    add_model_args(p)
    p.add_argument("--solver", default=None, help="QP solver (formulations with law = 'qp')")
    p.add_argument("--solver-option", action="append", metavar="KEY=VALUE",
                   help="override a solver setting of the formulation (QP formulations)")
    p.add_argument("--warm-start", choices=("on", "off"), default=None,
                   help="override the formulation's [solver] warm_start (QP formulations)")
    p.add_argument("--fallback", choices=("raise", "clip", "zero"), default=None,
                   help="override the formulation's [fallback] policy (QP formulations)")
    p.add_argument("--out", default="out", help="output directory (default: out)")
    p.add_argument("--compiled", action="store_true", help="run with generated C (wdcmm_qp.kernels; same arrays)")
    p.add_argument("--name", default=None, help="run name (default: <task>_<formulation>)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import SimulationError
    from ..result import ensure_out_dir
    from ..simulator import simulate

    robot, form, task = build_inputs(args)
    out = ensure_out_dir(args.out)
    law_options = {}
    if args.solver is not None:
        law_options["solver"] = args.solver
    so = parse_assignments(args.solver_option, "--solver-option")
    if so:
        law_options["settings"] = so
    if args.warm_start is not None:
        law_options["warm_start"] = args.warm_start == "on"
    if args.fallback is not None:
        law_options["fallback"] = args.fallback
    if law_options and form.law not in ("qp", "acc_qp"):
        from ..errors import ConfigError

        raise ConfigError(f"--solver/--solver-option/--warm-start/--fallback apply to QP formulations; "
                          f"{form.name!r} has law {form.law!r}", name="--solver", value=args.solver)
    name = args.name or f"{task.name}_{form.name}"
    try:
        if form.law.startswith("acc_"):  # acceleration level (wdcmm_qp.acceleration)
            res = _simulate_acceleration(args, robot, form, task, law_options)
        else:
            res = simulate(robot, form, task, dt=args.dt, integrator=args.integrator, law_options=law_options,
                           compiled=args.compiled)
    except SimulationError as exc:
        if exc.result is not None:
            exc.result.save(out, name)
            print(f"partial run ({len(exc.result.t)} steps) written to {out / name}.npz/.json")
        raise
    npz, js = res.save(out, name)
    m = res.metrics
    keys = ("max_position_error_m", "rms_position_error_m", "max_abs_theta_dot_rad_s", "max_abs_phi_dot_rad_s",
            "saltus_rad_s2", "min_w_arm", "final_w", "w_rises", "max_bound_violation", "solver_success_rate",
            "solve_time_median_us", "solve_time_p95_us", "fallbacks", "solver_failures", "infeasible_steps",
            "max_abs_theta_ddot_rad_s2", "max_abs_phi_ddot_rad_s2")
    print(json.dumps({k: m[k] for k in keys if k in m}, indent=1))
    print(f"wrote {npz} and {js}")
    return 0


def _simulate_acceleration(args: argparse.Namespace, robot: Any, form: Any, task: Any,
                           law_options: dict[str, Any]) -> Any:
    from ..acceleration import simulate_acceleration
    from ..errors import ConfigError

    if args.compiled:
        raise ConfigError("--compiled applies to velocity-level formulations", name="--compiled", value=True)
    return simulate_acceleration(robot, form, task, dt=args.dt, integrator=args.integrator,
                                 law_options=law_options or None)
