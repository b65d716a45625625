"""The plant options of the commands that run the sampled loop: --plant, --control-dt, --plant-param, --plant-file."""

from __future__ import annotations

import argparse
from typing import Any

from .common import parse_assignments


def add_plant_args(p: argparse.ArgumentParser) -> None:
    """--plant, --control-dt, --plant-param KEY=VALUE, --plant-file FILE.toml."""
    from ..plants import PLANTS

    p.add_argument("--plant", choices=PLANTS, default="kinematic",
                   help="kinematic (default: the project's model) or mujoco (a physics model generated from the "
                        "robot; needs the extra: pip install 'wdcmm-qp[physics]'; docs/physics.md)")
    p.add_argument("--control-dt", type=float, default=None, metavar="S",
                   help="control period [s]: the law sampled at this rate, zero-order hold (default: the kinematic "
                        "plant evaluates the law continuously; the mujoco plant at --dt)")
    p.add_argument("--plant-param", action="append", metavar="KEY=VALUE",
                   help="set a [plant] value of the mujoco plant, e.g. wheel_kv=2, arm_kv=5, wheel_friction=0.5")
    p.add_argument("--plant-file", default=None, metavar="FILE.toml",
                   help="a TOML file with a [plant] table (the --plant-param values override it)")


def plant_options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments of :func:`wdcmm_qp.simulate` (``plant``, ``control_dt``, ``plant_settings``), the
    [plant] table validated (an error names the bad key before anything runs)."""
    from ..errors import ConfigError
    from ..physics.settings import load_plant_file, plant_settings

    table: dict[str, Any] = load_plant_file(args.plant_file) if args.plant_file else {}
    table.update(parse_assignments(args.plant_param, "--plant-param"))
    if table and args.plant != "mujoco":
        raise ConfigError("--plant-param / --plant-file apply to --plant mujoco", name="--plant-param",
                          value=sorted(table))
    if table:
        plant_settings(table)
    if args.plant != "kinematic":
        from ..plants import resolve_plant

        resolve_plant(args.plant, table)  # MuJoCo missing: refused here, before any output (a progress bar too)
    opts: dict[str, Any] = {}
    if args.plant != "kinematic":
        opts["plant"] = args.plant
    if args.control_dt is not None:
        opts["control_dt"] = args.control_dt
    if table:
        opts["plant_settings"] = table
    return opts
