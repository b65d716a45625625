"""The predictive WDCMM (``law = "mpc"``): a receding-horizon QP over the exact discrete model.

* :mod:`wdcmm_qp.mpc_spec` (below :mod:`wdcmm_qp.formulation`): the ``[mpc]`` table, validated (pydantic).
* :mod:`.data`: the horizon kernel (CasADi, compiled and cached): the linearisation at every node.
* :mod:`.qp`: the structured QP's fixed sparsity and its assembly.
* :mod:`.solver`: PIQP / OSQP with their workspaces kept, and the project's certificate.
* :mod:`.law`: the real-time-iteration law with its fallbacks.
* :mod:`.simulation`: the sampled run (each command held over its step).
* :mod:`.controller`: :class:`PredictiveController`, the per-step API.

The QP and its relation to paper eq. (4): formulations/mpc_derivation.md; design and measurements:
docs/mpc.md.

Part of the library core: imports the core (kinematics, kernels, the QP layer's limits, the
exact discrete model of :mod:`wdcmm_qp.discrete`) and PIQP / OSQP, never the applications.
"""

from ..mpc_spec import MpcSpec, parse_mpc

__all__ = ["MpcSpec", "parse_mpc"]
