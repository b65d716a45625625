"""The acceleration experiment (``wdcmm-qp acc-experiment``): velocity-level vs acceleration-level
Scheme 2, closed form and QP with acceleration and velocity limits, on the paper's circle and V.

* :mod:`.runs`: the runs and their measurement from the recorded arrays; :mod:`.report`: the table;
  :mod:`.figures`; :mod:`.experiment`: :func:`run_acceleration_experiment`.

May import the library core (including :mod:`wdcmm_qp.acceleration`) and :mod:`wdcmm_qp.infra`;
nothing in the core imports this package.
"""

from .experiment import AccelerationExperiment, run_acceleration_experiment

__all__ = ["AccelerationExperiment", "run_acceleration_experiment"]
