"""``wdcmm-qp reproduce``: the paper's section IV - four runs, figures, ``claims.json`` and ``report.md``."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper's experiments (runs, figures, claims report)")
    p.add_argument("--out", default="results/paper", help="output directory (default: results/paper)")
    p.add_argument("--dt", type=float, default=0.01, help="time step of every run [s] (default 0.01)")
    p.add_argument("--reading", default=None, metavar="NAME",
                   help="the reading of the choices the paper does not print (default: the one the study "
                        "supports; see docs/readings.md)")
    p.add_argument("--compare", default="all", metavar="NAMES",
                   help="readings to evaluate every claim under as well: all (default), none, or a comma list")
    p.add_argument("--integrator", default=None,
                   help="rk4 or a scipy method (RK45, DOP853, ...) for every run (default: each reading's own)")
    p.add_argument("--robot", default="wmsdm", help="shipped robot name or robot .toml path (default: wmsdm)")
    p.add_argument("--jobs", type=int, default=None,
                   help="worker processes (default: the cores available, at most 4); 1 = no worker processes")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-replays", action="store_true", help="skip the runs' replay pages <run>.html")
    p.add_argument("--quiet", action="store_true", help="print only the summary (no progress lines on stderr)")
    p.add_argument("--no-compiled", action="store_true",
                   help="run without generated C (the Python loop; slower, the same results)")
    p.add_argument("--compiled", action="store_true", help="run with generated C where it applies (the default)")
    p.set_defaults(func=run)


def _short(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 3] + "..."


WORKER_PRELOAD = ("wdcmm_qp.simulator", "wdcmm_qp.paper.jobs")
"""What the fork server imports for the workers: :data:`wdcmm_qp.paper.reproduce.PRELOAD` (written out
here: the paper package is not imported yet when the server starts)."""


def run(args: argparse.Namespace) -> int:
    if args.no_compiled:  # every run of the command in the Python loop
        from ..run_engines import opt_out

        opt_out(args.no_compiled, args.compiled)
    from ..infra.parallel import available_cores, start_workers

    # the fork server's imports run while this process imports the library and checks the inputs
    start_workers(args.jobs if args.jobs is not None else available_cores(), WORKER_PRELOAD, common=False)
    from ..infra.files import check_out_dir
    from ..paper import reproduce
    from ..paper.readings import DEFAULT_READING, get_reading

    reading = get_reading(args.reading or DEFAULT_READING).name  # ConfigError before any work
    compare = None if args.compare == "all" else [] if args.compare == "none" else \
        [get_reading(n.strip()).name for n in args.compare.split(",") if n.strip()]
    out = check_out_dir(args.out)  # OutputError before any work, nothing created yet
    rep = reproduce(out, reading=reading, compare=compare, dt=args.dt, integrator=args.integrator,
                    robot=args.robot, figures=not args.no_figures, workers=args.jobs, replays=not args.no_replays,
                    progress=None if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True)))
    w = max(len(c.id) for c in rep.claims)
    print()
    print(f"{'claim':<{w}}  holds  {'paper':<24}  measured")
    print(f"{'-' * w}  -----  {'-' * 24}  {'-' * 40}")
    for c in rep.claims:
        print(f"{c.id:<{w}}  {'yes' if c.holds else 'NO ':<5}  {_short(c.paper_value, 24):<24}  "
              f"{_short(c.measured_value, 90)}")
    print()
    print(f"{rep.n_holds} of {len(rep.claims)} claims hold under reading {rep.reading!r}; details and reasons in "
          f"{rep.paths['report']}")
    if len(rep.readings) > 1:
        names = list(rep.readings)
        cw = max(len(n) for n in names)
        print()
        print(f"{'claim':<{w}}  " + "  ".join(f"{n:<{cw}}" for n in names))
        for i, c in enumerate(rep.claims):
            print(f"{c.id:<{w}}  " + "  ".join(f"{'yes' if rep.readings[n].claims[i].holds else 'NO':<{cw}}"
                                                for n in names))
        print(f"{'claims that hold':<{w}}  " + "  ".join(f"{rep.readings[n].n_holds:<{cw}}" for n in names))
    for name, err in rep.errors.items():
        print(f"run {name} stopped early: {err}")
    print(f"wrote {len(rep.paths)} files to {rep.out_dir}; wall time {rep.wall_time_s:.1f} s "
          f"({rep.params['workers']} worker process(es))")
    return 3 if rep.errors else 0
