"""Argument parsing shared by the commands: KEY=VALUE overrides, the run's options, its configuration."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError

if TYPE_CHECKING:
    from ..config import RunConfig


def parse_value(text: str) -> Any:
    """A KEY=VALUE value: JSON if it parses (numbers, lists, true/false), else the string.

    Raises:
        ConfigError: JSON nested deeper than :data:`wdcmm_qp.infra.inputs.MAX_NESTING`.
    """
    from ..infra.inputs import loads_json

    try:
        return loads_json(text, what="a KEY=VALUE value")
    except json.JSONDecodeError:
        return text


def parse_assignments(items: list[str] | None, what: str) -> dict[str, Any]:
    """``["a=1", "b=[0,1]"]`` -> ``{"a": 1, "b": [0, 1]}``.

    Raises:
        ConfigError: an item without ``=``, or a key given twice (which value was meant is unclear).
    """
    out: dict[str, Any] = {}
    for it in items or []:
        if "=" not in it:
            raise ConfigError(f"{what} {it!r} is not KEY=VALUE", name=what, value=it)
        k, v = (s.strip() for s in it.split("=", 1))
        if k in out:
            raise ConfigError(f"{what} {k} is given twice ({k}={out[k]!r} and {it!r}); give it once",
                              name=what, value=it)
        out[k] = parse_value(v)
    return out


def add_flags(p: argparse.ArgumentParser, flags: dict[str, str]) -> None:
    """On/off options (``store_true``), ``{"--flag": "help text"}``."""
    for flag, text in flags.items():
        p.add_argument(flag, action="store_true", help=text)


def add_model_args(p: argparse.ArgumentParser) -> None:
    """--robot, --task, --task-param, --formulation, --param, --dt, --integrator, --allow-outside-limits,
    --max-steps."""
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
    p.add_argument("--dt", type=float, default=None,
                   help=f"time step [s] (default {DEFAULT_DT}; at most a tenth of the run's duration)")
    p.add_argument("--integrator", default="rk4", help="rk4 (default) or a scipy method: RK45, DOP853, ...")
    p.add_argument("--allow-outside-limits", action="store_true",
                   help="accept initial arm joints outside the URDF's position limits (refused by default)")
    add_max_steps_arg(p)


DEFAULT_DT = 0.01
"""The commands' time step when ``--dt`` is not given [s]."""


def dt_of(args: argparse.Namespace) -> float:
    """The time step of the parsed arguments [s]: ``--dt``, or :data:`DEFAULT_DT`."""
    return DEFAULT_DT if args.dt is None else args.dt


def check_dt(args: argparse.Namespace, duration: float) -> None:
    """Refuse a ``--dt`` given over a tenth of the run's ``duration`` [s] (a run of a few steps of RK4
    measures nothing: one step of a 1 s circle misses it by metres).

    Raises:
        ConfigError: naming both.
    """
    if args.dt is not None and args.dt > duration / 10:
        raise ConfigError(f"--dt {args.dt:g} s is more than a tenth of the run's duration {duration:g} s; give "
                          f"--dt {duration / 10:g} or less", name="--dt", value=args.dt)


def add_max_steps_arg(p: argparse.ArgumentParser) -> None:
    """--max-steps: the cap on the steps of one run (0 lifts it)."""
    from ..budget import MAX_STEPS

    p.add_argument("--max-steps", type=int, default=MAX_STEPS, metavar="N",
                   help=f"refuse a run of more than N steps (duration / dt; default {MAX_STEPS}; 0: no cap)")


def add_solver_args(p: argparse.ArgumentParser) -> None:
    """--solver, --solver-option, --warm-start, --fallback: the QP layer's options (QP formulations)."""
    from ..qp.law import POLICIES

    p.add_argument("--solver", default=None, help="QP solver (formulations with law = 'qp')")
    p.add_argument("--solver-option", action="append", metavar="KEY=VALUE",
                   help="override a solver setting of the formulation (QP formulations)")
    p.add_argument("--warm-start", choices=("on", "off"), default=None,
                   help="override the formulation's [solver] warm_start (QP formulations)")
    p.add_argument("--fallback", choices=POLICIES, default=None,
                   help="override the formulation's [fallback] policy (QP formulations)")


def law_options(args: argparse.Namespace) -> dict[str, Any]:
    """The QP options given on the command line (the ones :func:`add_solver_args` adds, where present)."""
    opts: dict[str, Any] = {}
    if getattr(args, "solver", None) is not None:
        opts["solver"] = args.solver
    settings = parse_assignments(getattr(args, "solver_option", None), "--solver-option")
    if settings:
        opts["settings"] = settings
    if getattr(args, "warm_start", None) is not None:
        opts["warm_start"] = args.warm_start == "on"
    if getattr(args, "fallback", None) is not None:
        opts["fallback"] = args.fallback
    return opts


def build_config(args: argparse.Namespace) -> tuple[RunConfig, Any]:
    """The run configuration of parsed arguments (:func:`wdcmm_qp.config.make_run_config`), validated,
    its trajectory anchored at the robot's start, before any work; and the robot's kinematics."""
    from ..config import make_run_config

    cfg = make_run_config(args.robot, args.formulation, args.task, params=parse_assignments(args.param, "--param"),
                          task_params=parse_assignments(args.task_param, "--task-param"), dt=dt_of(args),
                          integrator=args.integrator, law_options=law_options(args),
                          max_steps=getattr(args, "max_steps", 0) or None,
                          allow_outside_limits=bool(getattr(args, "allow_outside_limits", False)))
    check_dt(args, cfg.task.duration)
    return cfg, cfg.check_start()


def add_compiled_args(p: argparse.ArgumentParser) -> None:
    """--no-compiled (run without generated C) and --compiled (the default; accepted for compatibility)."""
    p.add_argument("--no-compiled", action="store_true",
                   help="run without generated C (the Python loop; slower, the same results)")
    p.add_argument("--compiled", action="store_true", help="run with generated C where it applies (the default)")


def use_compiled(args: argparse.Namespace) -> bool:
    """Whether the command runs compiled; ``--no-compiled`` also reaches the worker processes and every
    ``simulate`` call of the command (``$WDCMM_QP_COMPILED = 0``, :mod:`wdcmm_qp.run_engines`).

    Raises:
        ConfigError: both --compiled and --no-compiled.
    """
    from ..run_engines import opt_out

    return opt_out(bool(getattr(args, "no_compiled", False)), bool(getattr(args, "compiled", False)))


def comma_names(text: str) -> list[str]:
    """An argparse type: the names of a comma-separated list (blanks dropped)."""
    return [s.strip() for s in text.split(",") if s.strip()]


def comma_numbers(text: str) -> list[float]:
    """An argparse type: the numbers of a comma-separated list."""
    try:
        return [float(s) for s in comma_names(text)]
    except ValueError:
        raise argparse.ArgumentTypeError(f"a comma-separated list of numbers, got {text!r}") from None


def add_experiment_args(p: argparse.ArgumentParser) -> None:
    """The options every experiment over simulated runs takes: the QP solver, the step, the worker
    processes, the figures and the progress bar."""
    p.add_argument("--solver", default="daqp", help="QP solver for the QP variants (default daqp)")
    p.add_argument("--dt", type=float, default=0.01, help="time step [s]")
    p.add_argument("--workers", type=int, default=None, help="parallel processes (default: available cores)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (on stderr)")
