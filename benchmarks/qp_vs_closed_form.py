"""Target: the QP formulation with DAQP costs at most 2x the closed-form control step.

Runs the benchmark's closed-form baseline (numpy pinv, eq. (4) as the law computes it) and the QP
with DAQP (defaults, cold start) on the same unconstrained sequences in one run and prints the
control-step (kinematics + build + solve) median and p95 of both and their ratio (the QP in its
textbook form, and in the deviation form the law solves)::

    python benchmarks/qp_vs_closed_form.py [--out DIR] [--quick]
"""

from __future__ import annotations

import argparse
import sys

from wdcmm_qp.bench.runner import BenchConfig, installed_solvers, run_benchmark


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/qp_vs_closed_form")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    daqp = next(s for s in installed_solvers() if s.removeprefix("qpsolvers:") == "daqp")
    sets = ["circle_s2", "v_s2", "circle_s1", "v_s1"] if not args.quick else ["circle_s2", "v_s1"]
    data = run_benchmark(BenchConfig(out=args.out, quick=args.quick, solvers=["closed_form_pinv", daqp],
                                     sets=sets, settings=["default"], warm=False, kinematics=False),
                         log=lambda s: None)
    info = data.get("closed_form_vs_daqp", {})
    if not info:
        print("no comparison (a record failed; see the report)")
        return 1
    print(f"control step, unconstrained sets {sets}:")
    cm, cp = info["closed_form_median_us"], info["closed_form_p95_us"]
    dm, dp = info["daqp_median_us"], info["daqp_p95_us"]
    print(f"  closed form (pinv):   median {cm:.1f} us, p95 {cp:.1f} us")
    print(f"  QP + DAQP ({info['daqp_name']}): median {dm:.1f} us, p95 {dp:.1f} us")
    print(f"  ratio: median {info['ratio_median']:.2f}, p95 {info['ratio_p95']:.2f} (target <= 2)")
    if info.get("ratio_deviation_median") is not None:
        print(f"  QP + DAQP, deviation form (as the law solves it): median {info['daqp_deviation_median_us']:.1f} us, "
              f"p95 {info['daqp_deviation_p95_us']:.1f} us; ratio median {info['ratio_deviation_median']:.2f}, "
              f"p95 {info['ratio_deviation_p95']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
