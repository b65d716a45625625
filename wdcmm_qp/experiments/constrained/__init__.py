"""The constrained experiment (``wdcmm-qp qp-experiment``): what each way of meeting velocity
limits costs, on the paper's circle and V, Scheme 1 and Scheme 2.

Variants: the closed form eq. (4) without limits, eq. (4) clipped into the limits, the weighted QP
(eq. (4)'s objective with the limits as a box), the tracking-first QP (best tracking inside the
limits first, then eq. (4)'s objective within a tracking tolerance; Scheme 2 with the
manipulability damper) and the time-scaled QP
(the progress along the path maximised first, the path tracked exactly).

* :mod:`.runs`: the runs and their measurement; :mod:`.metrics`: distance to the path, bound
  violation, manipulability ratio; :mod:`.report`: the table and the acceptance criteria;
  :mod:`.figures`; :mod:`.experiment`: :func:`run_constrained_experiment`;
  :mod:`.damper_sweep`: :func:`run_damper_sweep`, the damper's floor x gain trade-off;
  :mod:`.tolerance_sweep`: :func:`run_tolerance_sweep`, the tracking tolerance's effect.

An application: may import the library core and wdcmm_qp.infra; nothing imports it but the CLI.
"""

from .damper_sweep import DamperSweep, run_damper_sweep
from .experiment import ConstrainedExperiment, run_constrained_experiment
from .tolerance_sweep import ToleranceSweep, run_tolerance_sweep

__all__ = ["ConstrainedExperiment", "DamperSweep", "ToleranceSweep", "run_constrained_experiment", "run_damper_sweep",
           "run_tolerance_sweep"]
