"""``wdcmm-qp simulate``: one run, written as ``<run>.npz`` + ``<run>.json``."""

from __future__ import annotations

import argparse
import json
from typing import Any

from .common import add_compiled_args, add_model_args, add_solver_args, build_config, use_compiled
from .plant_args import add_plant_args, plant_options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="simulate one task under one formulation")
    add_model_args(p)
    add_solver_args(p)
    add_plant_args(p)
    p.add_argument("--out", default="out", help="output directory (default: out)")
    add_compiled_args(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar of the simulated time (on stderr)")
    p.add_argument("--name", default=None, help="run name (default: <task>_<formulation>)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigError, SimulationError
    from ..formulation import ACCELERATION_LAWS
    from ..infra.files import check_out_dir, plain_name
    from ..infra.lock import OutputLock
    from ..infra.progress import simulated_time_bar
    from ..simulator import simulate

    compiled = use_compiled(args)
    cfg, kin = build_config(args)
    cfg.make_law()  # solver names and settings checked before anything is created
    sampled = plant_options(args)
    if sampled and (args.compiled or cfg.formulation.law in ACCELERATION_LAWS):
        raise ConfigError("--plant mujoco / --control-dt run a velocity-level law in the sampled loop, without "
                          "--compiled", name="--plant", value=args.plant)
    name = plain_name(f"{cfg.task.name}_{cfg.formulation.name}" if args.name is None else args.name, "--name")
    out = check_out_dir(args.out)  # created only when the run is written
    try:
        with simulated_time_bar(cfg.task.duration, desc="simulate", enabled=not args.no_progress):
            if cfg.formulation.law in ACCELERATION_LAWS:  # the acceleration level (wdcmm_qp.acceleration)
                res = _simulate_acceleration(cfg, kin)
            else:  # compiled by default (None); --no-compiled: False
                res = simulate(cfg, kinematics=kin, compiled=None if compiled else False, **sampled)
    except SimulationError as exc:
        if exc.result is not None:
            with OutputLock(out, command="wdcmm-qp simulate"):
                exc.result.save(out, name)
            print(f"partial run ({len(exc.result.t)} steps) written to {out / name}.npz/.json")
        raise
    with OutputLock(out, command="wdcmm-qp simulate"):
        npz, js = res.save(out, name)
    m = res.metrics
    keys = ("max_position_error_m", "rms_position_error_m", "max_abs_theta_dot_rad_s", "max_abs_phi_dot_rad_s",
            "saltus_rad_s2", "min_w_arm", "final_w", "w_rises", "max_bound_violation", "solver_success_rate",
            "solve_time_median_us", "solve_time_p95_us", "fallbacks", "solver_failures", "infeasible_steps",
            "max_abs_theta_ddot_rad_s2", "max_abs_phi_ddot_rad_s2", "max_command_jump_wheel_rad_s",
            "max_command_jump_arm_rad_s", "max_wheel_slip_m_s", "max_axle_lateral_speed_m_s", "max_tilt_rad",
            "path_completed", "lag_at_nominal_end_s")
    print(json.dumps({k: m[k] for k in keys if k in m}, indent=1))
    print(f"wrote {npz} and {js}")
    return 0


def _simulate_acceleration(cfg: Any, kin: Any) -> Any:
    from ..acc_simulation import simulate_acceleration

    return simulate_acceleration(cfg, kinematics=kin)
