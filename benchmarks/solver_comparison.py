"""The solver comparison (same runner as ``wdcmm-qp bench``): ``python benchmarks/solver_comparison.py [--quick]``.

Sets and settings are declared in the installed package (wdcmm_qp.bench.problem_sets.SETS,
wdcmm_qp.bench.settings), so the CLI and this script run the very same benchmark.
"""

from __future__ import annotations

import sys

from wdcmm_qp.cli import main

if __name__ == "__main__":  # the guard matters: the benchmark's worker processes must not re-run this
    sys.exit(main(["bench", *sys.argv[1:]]))
