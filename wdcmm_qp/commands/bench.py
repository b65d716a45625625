"""``wdcmm-qp bench``: the QP solver comparison (results.json, report.md, plots in --out)."""

from __future__ import annotations

import argparse
import math

from .common import add_compiled_args, add_flags, use_compiled


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="compare QP solvers on the QP sequences of the paper's tasks",
                       description="Compare QP solvers (and the closed form) on the QPs met along the circle "
                       "and V tasks; resumable: re-running with the same --out skips finished records.")
    p.add_argument("--out", default="out/bench", help="output directory (default: out/bench)")
    p.add_argument("--quick", action="store_true", help="subsampled sets (< 60 s on 2 cores)")
    p.add_argument("--solvers", nargs="+", metavar="S", help="solvers / baselines (default: all installed + "
                   "closed_form_pinv, closed_form_lstsq, closed_form_cholesky)")
    p.add_argument("--sets", nargs="+", metavar="SET", help="problem sets (default: all; --quick: a subset)")
    p.add_argument("--settings", nargs="+", metavar="NAME", help="default and/or high_accuracy (default: both)")
    p.add_argument("--forms", nargs="+", metavar="FORM", help="QP forms: textbook (in x, stresses solvers) and/or "
                   "deviation (in d = x - x4, what the QP law solves) (default: both)")
    p.add_argument("--timeout", type=float, default=None, help="per record [s] (default 60 quick, 600 full)")
    p.add_argument("--stride", type=int, default=None, help="use every k-th step of the tasks")
    add_flags(p, {"--no-warm": "skip the warm-start records",
                  "--no-kinematics": "skip the kinematics timing section",
                  "--no-peers": "skip the peer column (pink and mink solve_ik vs our step)",
                  "--retry-failed": "recompute the records that crashed, timed out or failed (kept on resume)",
                  "--export-qpbenchmark": "also write <out>/qpbenchmark/wdcmm_qp_sets.py, a qpbenchmark test set "
                                          "of these sets"})
    add_compiled_args(p)
    p.set_defaults(func=run)


def _check_args(args: argparse.Namespace) -> None:
    """--stride an integer >= 1, --timeout a finite number of seconds > 0 (before anything is created)."""
    from ..errors import ConfigError

    if args.stride is not None and args.stride < 1:
        raise ConfigError(f"--stride must be an integer >= 1, got {args.stride}", name="--stride", value=args.stride)
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout > 0):
        raise ConfigError(f"--timeout must be a finite number of seconds > 0, got {args.timeout!r}",
                          name="--timeout", value=args.timeout)


def run(args: argparse.Namespace) -> int:
    use_compiled(args)  # --no-compiled: every run of the command in the Python loop
    from ..bench.runner import BenchConfig, run_benchmark
    from ..infra.lock import deferred_lock

    _check_args(args)

    cfg = BenchConfig(out=args.out, quick=args.quick, solvers=args.solvers, sets=args.sets, settings=args.settings,
                      forms=args.forms, warm=not args.no_warm, timeout=args.timeout, stride=args.stride,
                      kinematics=not args.no_kinematics, peers=not args.no_peers,
                      retry_failed=args.retry_failed)
    with deferred_lock(args.out, command="wdcmm-qp bench"):  # taken once the runner has checked its inputs
        data = run_benchmark(cfg, log=print)
        if args.export_qpbenchmark:
            from ..bench.qpbenchmark_export import write_test_set_file

            path = write_test_set_file(args.out)
            print(f"qpbenchmark test set: {path}  (run: qpbenchmark {path} --results-path "
                  f"{path.parent / 'results.csv'} run --author NAME)")
    fails = [r for r in data["records"].values() if r.get("status") not in ("ok", "not_applicable")]
    if fails:
        print(f"{len(fails)} record(s) failed (crash / timeout / rejected settings): see report.md")
    return 0
