"""Paper eq. (4) as an exact QP, its limits, interchangeable solvers, and the law that certifies
each step.

* :mod:`.eq4`: the step's QP in deviation form (``build_wdcmm_step``) and the textbook form in x
  (``build_wdcmm_qp``), exact for every eta >= 0 and every J; derivation in
  ``formulations/qp_derivation.md``.
* :mod:`.problem`: :class:`QPProblem`, the inspectable problem every backend takes.
* :mod:`.limits`: velocity, joint-position and acceleration limits as box constraints.
* :mod:`.step_certificate`: the project's own check of a solution (bounds, KKT, distance to eq. (4)).
* :mod:`.backends`: one module per solver backend behind one signature.
* :mod:`.law`: the QP law used by the simulator (build, solve, certify, fallback).

May import the core (errors, formulation, kinematics, resolution); never the applications.
"""

from .eq4 import WdcmmQP, build_wdcmm_qp, build_wdcmm_step, metric, wdcmm_qp_matrices
from .problem import QPProblem

__all__ = ["QPProblem", "WdcmmQP", "build_wdcmm_qp", "build_wdcmm_step", "metric", "wdcmm_qp_matrices"]
