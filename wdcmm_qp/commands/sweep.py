"""``wdcmm-qp sweep``: a nu x eta parameter sweep (local process pool or a dask cluster), resumable.

Writes ``<out>/table.csv``, ``table.json``, ``heatmap_<metric>.png``, ``summary.md``, and the
resumable state ``sweep.json`` + ``cells/*.json``. See :mod:`wdcmm_qp.sweep`.
"""

from __future__ import annotations

import argparse
import sys

from .common import add_compiled_args, add_flags, add_model_args, check_dt, dt_of, parse_assignments, use_compiled


def register(sub: argparse._SubParsersAction) -> None:
    from ..budget import MAX_CELLS
    from ..sweep import DEFAULT_ETA, DEFAULT_NU

    p = sub.add_parser(
        "sweep", help="sweep nu x eta: one simulation per cell, table + heatmaps + summary (resumable)",
        description="Sweep the null-space gain nu and the damping coefficient eta of eq. (4). Grids: "
                    "'0,3,6' (list), 'lin:A:B:N', 'log:A:B:N' (A > 0), combined with commas, e.g. "
                    "'0,log:1e-4:1e-1:6'. Each finished cell is saved at once; run the same command again "
                    "to resume an interrupted sweep.")
    add_model_args(p)
    p.add_argument("--nu", default=DEFAULT_NU, metavar="LIST|RANGE",
                   help=f"nu grid (default {DEFAULT_NU!r}: 0, 1, ..., 11)")
    p.add_argument("--eta", default=DEFAULT_ETA, metavar="LIST|RANGE",
                   help=f"eta grid (default {DEFAULT_ETA!r}: 0 and 1e-5 .. 1 in half decades). A grid "
                        "starting with '-' needs the --eta=... form")
    p.add_argument("--solver", default=None, help="QP solver (formulations with law = 'qp'), passed as "
                   "law_options={'solver': S}")
    p.add_argument("--out", default=None, help="output directory (default: out/sweep_<task>_<formulation>)")
    p.add_argument("--workers", type=int, default=None,
                   help="local processes (default: all cores; 1 = in this process), or the LocalCluster's "
                        "workers with --dask local")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a running dask scheduler, e.g. tcp://host:8786 (needs wdcmm-qp[dask] on "
                        "every worker)")
    g.add_argument("--dask", default=None, choices=["local"], help="run on a dask LocalCluster on this machine")
    p.add_argument("--connect-timeout", type=float, default=5.0, metavar="S",
                   help="seconds to wait for the dask scheduler (default 5)")
    add_flags(p, {"--overwrite": "replace a different sweep found in --out (otherwise refused)",
                  "--retry-failed": "recompute the failed cells of a resumed sweep",
                  "--no-progress": "no progress bar", "--no-plots": "skip the heatmaps"})
    add_compiled_args(p)
    p.add_argument("--max-cells", type=int, default=MAX_CELLS, metavar="N",
                   help=f"refuse a sweep of more than N cells (default {MAX_CELLS}; 0: no cap)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..sweep import run_sweep

    task_params = parse_assignments(args.task_param, "--task-param")
    params = parse_assignments(args.param, "--param")
    if set(params) & {"nu", "eta"}:
        raise ConfigError("nu and eta are swept: give them with --nu / --eta, not --param", name="--param",
                          value=sorted(set(params) & {"nu", "eta"}))
    if args.dt is not None:
        from ..trajectories import make_trajectory

        check_dt(args, make_trajectory(args.task, **task_params).duration)
    form_label = args.formulation.rsplit("/", 1)[-1].removesuffix(".toml")
    out = args.out or f"out/sweep_{args.task}_{form_label}"
    table = run_sweep(
        args.task, args.formulation, args.nu, args.eta, solver=args.solver, out=out, workers=args.workers,
        scheduler=args.scheduler, dask=args.dask, overwrite=args.overwrite, retry_failed=args.retry_failed,
        dt=dt_of(args), task_params=task_params, robot=args.robot, integrator=args.integrator, params=params or None,
        progress=not args.no_progress, plots=not args.no_plots, connect_timeout=args.connect_timeout,
        log=lambda msg: print(msg, file=sys.stderr, flush=True), compiled=use_compiled(args),
        max_cells=args.max_cells or None, max_steps=args.max_steps or None,
    )
    print(f"{len(table)} cells ({len(table.failed)} failed): {out}/table.csv, table.json, summary.md"
          + ("" if args.no_plots else ", heatmap_*.png"))
    return 0
