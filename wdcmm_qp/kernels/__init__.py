"""Compiled kernels: a control step or a whole RK4 trajectory as generated C (CasADi codegen).

One concept per module:

* :mod:`.linalg`: stable small dense linear algebra as CasADi expressions (one-sided Jacobi SVD,
  pseudo-inverse with numpy's cut-off, ridge solve);
* :mod:`.closed_form`: paper eq. (4) in the partitioned, well-conditioned form;
* :mod:`.functions`: the CasADi functions compiled (control step, RK4 step) and their loaders;
* :mod:`.cache`: code generation, compilation, the on-disk cache and its fault handling;
* :mod:`.buffer`: in-place calls through CasADi's buffer interface;
* :mod:`.law`: :class:`CompiledClosedForm`, one control step from Python;
* :mod:`.trajectory`: the C loop over RK4 steps and what it records;
* :mod:`.run`: ``simulate(..., compiled=True)`` for closed-form laws;
* :mod:`.qp_data`, :mod:`.qp_law`: the QP step's data (x4, metric) in one compiled call, and the
  QP law on it (compiled QP runs where the C loop does not apply);
* :mod:`.qp_step`: the lean QP step (the box, eq. (4) inside it without a solve, the box-only
  certificate);
* :mod:`.qp_kernel`: the whole QP control step (data, box, DAQP, certificate) and its RK4 step
  as generated functions; :mod:`.qp_control`: :class:`CompiledQPStep`, that step from Python;
  :mod:`.qp_run`: a QP law's whole RK4 trajectory in one C loop (``simulate(..., compiled=True)``);
* :mod:`.acc_kernel`, :mod:`.acc_run`: the acceleration-level laws' step (closed form, or the QP
  by DAQP with its certificate) and RK4 step as generated functions, and the whole second-order
  run in one C loop (``simulate_acceleration(..., compiled=True)``);
* :mod:`.batch`: many (nu, eta) runs of a closed-form formulation as one batch (sweeps).

Part of the library core: may import the core (errors, formulation, kinematics, robot, result,
resolution, trajectories, laws, qp, simulator, acceleration); never the applications (paper, experiments,
sweep, bench).
"""

from __future__ import annotations

from .cache import KernelNotice, cache_dir
from .law import CompiledClosedForm
from .qp_control import CompiledQPStep

__all__ = ["CompiledClosedForm", "CompiledQPStep", "KernelNotice", "cache_dir"]
