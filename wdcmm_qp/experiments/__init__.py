"""Experiments built on the library core, beyond the paper's own figures.

* :mod:`.limits_experiment`: the paper's circle under speed limits and an acceleration bound,
  the QP against the naively clipped closed form (``wdcmm-qp qp-experiment``).

May import the library core (:mod:`wdcmm_qp` top-level modules, :mod:`wdcmm_qp.qp`) and the
shared infrastructure (:mod:`wdcmm_qp.infra`); nothing in the core imports this package.
"""
