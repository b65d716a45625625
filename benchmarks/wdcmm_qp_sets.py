"""qpbenchmark test set of the wdcmm-qp benchmark sets (``$WDCMM_QP_SETS_DIR``, default out/bench/sets)::

    wdcmm-qp bench --quick --out out/bench        # makes out/bench/sets/*.npz
    qpbenchmark benchmarks/wdcmm_qp_sets.py --results-path out/bench/qpbenchmark.csv run --author NAME
"""

from wdcmm_qp.bench.qpbenchmark_export import WdcmmQpSets  # noqa: F401  (qpbenchmark loads this class)
