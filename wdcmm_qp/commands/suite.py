"""``wdcmm-qp suite``: the standard trajectory suite against formulations and robots (resumable, parallel).

Writes ``<out>/results.json``, ``leaderboard.csv``, ``report.md``, ``errors.png``, ``w_arm.png``
and the resumable state ``suite.json`` + ``cells/*.json``. See :mod:`wdcmm_qp.suite`.
"""

from __future__ import annotations

import argparse
import sys

from .common import add_compiled_args, add_flags, add_max_steps_arg, use_compiled


def _list(text: str) -> list[str]:
    return [t.strip() for t in text.split(",")]


def register(sub: argparse._SubParsersAction) -> None:
    from ..suite import DEFAULT_FORMULATIONS, DEFAULT_ROBOTS

    p = sub.add_parser(
        "suite", help="the standard trajectory suite: every trajectory x formulation x robot, leaderboard "
                      "+ report + figures (resumable)",
        description="Run the standard wheeled-mobile-manipulator trajectory suite (docs/suite.md) against "
                    "formulations and robots. Each finished run is saved at once; run the same command again "
                    "to resume an interrupted suite.")
    p.add_argument("--formulations", type=_list, default=None, metavar="NAME|FILE.toml,...",
                   help=f"formulations, comma-separated (default: {','.join(DEFAULT_FORMULATIONS)}); "
                        "+NAME adds to the defaults: --formulations +my.toml runs yours beside them")
    p.add_argument("--robots", type=_list, default=None, metavar="NAME|FILE.toml,...",
                   help=f"robots, comma-separated (default: {','.join(DEFAULT_ROBOTS)}); +NAME adds to them")
    p.add_argument("--trajectory", action="append", default=[], metavar="FILE.toml",
                   help="a file of [[trajectory]] tables to add to the suite (repeatable)")
    p.add_argument("--only", type=_list, default=None, metavar="ID,...", help="run only these trajectory ids")
    p.add_argument("--suite", default=None, metavar="FILE.toml", help="another suite file (default: standard v1)")
    p.add_argument("--out", default="out/suite", help="output directory (default: out/suite)")
    p.add_argument("--workers", type=int, default=None,
                   help="local processes (default: all cores; 1 = in this process), or the LocalCluster's "
                        "workers with --dask local")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on a running dask scheduler")
    g.add_argument("--dask", default=None, choices=["local"], help="run on a dask LocalCluster on this machine")
    p.add_argument("--connect-timeout", type=float, default=5.0, metavar="S",
                   help="seconds to wait for the dask scheduler (default 5)")
    add_flags(p, {"--quick": "the suite's small [quick] subset (two short trajectories, two formulations)",
                  "--overwrite": "replace a different suite run found in --out (otherwise refused)",
                  "--retry-failed": "recompute the runs that stopped early",
                  "--no-progress": "no progress bar", "--no-plots": "skip the figure grids",
                  "--allow-code": "let a trajectory file's kind import and run Python code (module:function, "
                                  "file.py:function); refused otherwise"})
    add_compiled_args(p)
    add_max_steps_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..suite import run_suite

    res = run_suite(args.formulations, args.robots, trajectory_files=args.trajectory, trajectories=args.only,
                    suite=args.suite, quick=args.quick, out=args.out, workers=args.workers,
                    scheduler=args.scheduler, dask=args.dask, overwrite=args.overwrite,
                    retry_failed=args.retry_failed, compiled=use_compiled(args), progress=not args.no_progress,
                    plots=not args.no_plots, connect_timeout=args.connect_timeout, max_steps=args.max_steps or None,
                    allow_code=args.allow_code, log=lambda msg: print(msg, file=sys.stderr, flush=True))
    n_ok = sum(bool(r.get("success")) for r in res.records.values())
    what = "a smoke run, successes not scored" if args.quick else f"{n_ok} successes"
    print(f"{len(res.records)} runs ({what}, {len(res.failed)} stopped early): {args.out}/report.md, "
          "results.json, leaderboard.csv" + ("" if args.no_plots else ", errors.png, w_arm.png"))
    return 0
