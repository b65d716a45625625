"""Argument parsing shared by the commands: KEY=VALUE overrides, task and formulation options."""

from __future__ import annotations

import argparse
import json
from typing import Any

from ..errors import ConfigError


def parse_value(text: str) -> Any:
    """A KEY=VALUE value: JSON if it parses (numbers, lists, true/false), else the string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_assignments(items: list[str] | None, what: str) -> dict[str, Any]:
    """``["a=1", "b=[0,1]"]`` -> ``{"a": 1, "b": [0, 1]}``.

    Raises:
        ConfigError: an item without ``=``.
    """
    out: dict[str, Any] = {}
    for it in items or []:
        if "=" not in it:
            raise ConfigError(f"{what} {it!r} is not KEY=VALUE", name=what, value=it)
        k, v = it.split("=", 1)
        out[k.strip()] = parse_value(v.strip())
    return out


def add_model_args(p: argparse.ArgumentParser) -> None:
    """--robot, --task, --task-param, --formulation, --param, --dt, --integrator, --max-steps."""
    p.add_argument("--robot", default="wmsdm", help="shipped robot name or robot .toml path (default: wmsdm)")
    p.add_argument("--task", default="circle", metavar="NAME|FILE.csv|MODULE:FUNCTION",
                   help="the trajectory: circle, v, waypoints, a CSV of t,x,y,z samples, or module:function "
                        "(or file.py:function) giving the position at t (default: circle; docs/trajectories.md)")
    p.add_argument("--task-param", action="append", metavar="KEY=VALUE",
                   help="set a trajectory parameter, e.g. radius=1.0, duration=20, theta0=[...], phi0=0.5, "
                        "xy0=[0,0], start=shift")
    p.add_argument("--formulation", default="wdcmm", help="shipped formulation name or .toml path")
    p.add_argument("--param", action="append", metavar="KEY=VALUE",
                   help="override a formulation parameter, e.g. nu=3, eta=0.05")
    p.add_argument("--dt", type=float, default=0.01, help="time step [s] (default 0.01)")
    p.add_argument("--integrator", default="rk4", help="rk4 (default) or a scipy method: RK45, DOP853, ...")
    add_max_steps_arg(p)


def add_max_steps_arg(p: argparse.ArgumentParser) -> None:
    """--max-steps: the cap on the steps of one run (0 lifts it)."""
    from ..budget import MAX_STEPS

    p.add_argument("--max-steps", type=int, default=MAX_STEPS, metavar="N",
                   help=f"refuse a run of more than N steps (duration / dt; default {MAX_STEPS}; 0: no cap)")


def build_inputs(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    """(robot, formulation, task) from parsed arguments; validated, before any work."""
    from ..formulation import load_formulation
    from ..kinematics import Kinematics
    from ..robot import load_robot
    from ..trajectories import make_trajectory

    robot = load_robot(args.robot)
    form = load_formulation(args.formulation)
    over = parse_assignments(args.param, "--param")
    if over:
        if "Lambda" in over and isinstance(over["Lambda"], list):
            over["Lambda"] = tuple(over["Lambda"])
        unknown = set(over) - {"nu", "eta", "lambda_p", "Lambda"}
        if unknown:
            raise ConfigError(f"unknown formulation parameters {sorted(unknown)}", name="--param",
                              value=sorted(unknown))
        form = form.with_params(**over)
    task = make_trajectory(args.task, **parse_assignments(args.task_param, "--task-param"))
    task.reference(Kinematics(robot).evaluate(task.initial_p(robot.n_arm)).position)  # checks the start
    form.Lambda_diag(robot.n_q)
    return robot, form, task
