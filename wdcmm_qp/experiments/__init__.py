"""Experiments built on the library core, beyond the paper's own figures.

* :mod:`.constrained`: the paper's circle and V under velocity limits: the closed form, clipping,
  the weighted, tracking-first and time-scaled QPs, and the manipulability damper's trade-off
  (``wdcmm-qp qp-experiment``).
* :mod:`.acceleration`: velocity level vs acceleration level (``wdcmm-qp acc-experiment``).
* :mod:`.physics`: the velocity-level laws on the MuJoCo plant (``wdcmm-qp physics-experiment``).

May import the library core (:mod:`wdcmm_qp` top-level modules, :mod:`wdcmm_qp.qp`) and the
shared infrastructure (:mod:`wdcmm_qp.infra`); nothing in the core imports this package.
"""
