"""``wdcmm-qp plan``: the whole task as one trajectory optimisation, re-simulated and written as a run."""

from __future__ import annotations

import argparse
import json

from ..planning.defaults import COMPILE_MODES, CONTROL_DT, FLOOR, REGULARISATION, WARM_STARTS
from .common import parse_assignments


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="plan the whole task under a formulation's limits (ipopt), re-simulate it as a run")
    p.add_argument("--robot", default="wmsdm", help="shipped robot name or robot .toml path (default: wmsdm)")
    p.add_argument("--task", default="circle", metavar="NAME|FILE.csv|MODULE:FUNCTION",
                   help="the trajectory, as for simulate (default: circle)")
    p.add_argument("--task-param", action="append", metavar="KEY=VALUE", help="set a trajectory parameter")
    p.add_argument("--formulation", default="wdcmm_qp_limits",
                   help="velocity-level formulation whose limits bound the plan (default: wdcmm_qp_limits)")
    p.add_argument("--param", action="append", metavar="KEY=VALUE", help="override a formulation parameter")
    p.add_argument("--dt", type=float, default=0.01,
                   help="the run's step [s]: re-simulation and sampling (default 0.01)")
    p.add_argument("--control-dt", type=float, default=CONTROL_DT,
                   help=f"control interval [s], a whole number of steps (default {CONTROL_DT})")
    p.add_argument("--floor", type=float, default=FLOOR,
                   help=f"manipulability floor w_arm >= FLOOR w_arm(0) at every sample (default {FLOOR}; 0: none)")
    p.add_argument("--regularisation", default="auto", metavar="RHO|auto",
                   help="rho [m^2] of the regulariser lambda_p^2 rho mean((qdot/limit)^2); 0: none (default auto: "
                        f"{REGULARISATION:g} where the formulation's damping eta Lambda vanishes, else none)")
    p.add_argument("--max-iter", type=int, default=1000, help="ipopt's iteration cap (default 1000)")
    p.add_argument("--warm-start", choices=WARM_STARTS, default="closed_form",
                   help="where ipopt starts: the per-step eq. (4) without limits (default), the formulation's own "
                        "per-step run, or at rest")
    p.add_argument("--compile", choices=COMPILE_MODES, default="intervals",
                   help="what runs as generated C, compiled once and cached: the interval functions (default; a "
                        "library per robot and control interval, seconds to build), the whole NLP (a library per "
                        "problem, minutes to build, each iteration faster), or nothing (CasADi's graph)")
    p.add_argument("--compiled", dest="compile", action="store_const", const="nlp",
                   help="the same as --compile nlp")
    p.add_argument("--out", default="out", help="output directory (default: out)")
    p.add_argument("--name", default=None, help="run name (default: <task>_<formulation>_plan)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..infra.files import check_out_dir, plain_name
    from ..infra.lock import OutputLock
    from ..planning import plan

    rho: float | str = args.regularisation
    if rho != "auto":
        try:
            rho = float(rho)
        except ValueError:
            raise ConfigError(f"--regularisation must be 'auto' or a number [m^2], got {rho!r}",
                              name="--regularisation", value=rho) from None
    if isinstance(args.max_iter, bool) or args.max_iter < 1:
        raise ConfigError(f"--max-iter must be >= 1, got {args.max_iter!r}", name="--max-iter", value=args.max_iter)
    task_name = str(args.task).rsplit("/", 1)[-1].split(":")[0].removesuffix(".csv")
    form_name = str(args.formulation).rsplit("/", 1)[-1].removesuffix(".toml")
    name = plain_name(f"{task_name}_{form_name}_plan" if args.name is None else args.name, "--name")
    out = check_out_dir(args.out)  # created only when the run is written
    res = plan(args.robot, args.formulation, args.task, control_dt=args.control_dt, dt=args.dt, floor=args.floor,
               params=parse_assignments(args.param, "--param"),
               task_params=parse_assignments(args.task_param, "--task-param"),
               ipopt_options={"max_iter": int(args.max_iter)}, warm_start=args.warm_start, compiled=args.compile,
               regularisation=rho)
    with OutputLock(out, command="wdcmm-qp plan"):
        npz, js = res.save(out, name)
    m = res.metrics
    keys = ("max_position_error_m", "rms_position_error_m", "min_w_arm", "max_abs_theta_dot_rad_s",
            "max_abs_phi_dot_rad_s", "max_bound_violation", "max_joint_position_violation_rad", "plan_status",
            "plan_iterations", "plan_solve_time_s", "plan_resimulation_gap_m")
    print(json.dumps({k: m[k] for k in keys if k in m}, indent=1))
    print(f"wrote {npz} and {js}")
    return 0
