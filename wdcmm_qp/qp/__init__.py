"""Paper eq. (4) as an exact weighted least-squares QP, its limits, and interchangeable solvers.

* :mod:`.problem`: build the QP (``build_wdcmm_qp``) — an inspectable :class:`QPProblem`,
  convertible to ``qpsolvers.Problem``; derivation in ``formulations/qp_derivation.md``.
* :mod:`.limits`: velocity, joint-position and acceleration limits as box constraints.
* :mod:`.backends`: one module per solver backend behind one signature.
* :mod:`.law`: the QP law used by the simulator (build, solve, check, fallback).

Part of the library core: imports the other core modules and :mod:`wdcmm_qp.infra`, never the
applications (:mod:`wdcmm_qp.paper`, :mod:`wdcmm_qp.sweep`, ...).
"""

from .problem import QPProblem, build_wdcmm_qp, wdcmm_qp_matrices

__all__ = ["QPProblem", "build_wdcmm_qp", "wdcmm_qp_matrices"]
