"""The solver-comparison benchmark (``wdcmm-qp bench``): which QP solver to use for a controller.

One concept per module:

* :mod:`.problem_sets`: the QP sequences met along the paper's tasks, saved with a checksum;
* :mod:`.reference`: the exact reference solutions (eq. (4) closed form; exact box-QP active set);
* :mod:`.settings`: the solver settings compared (defaults, a stated high accuracy);
* :mod:`.baselines`: closed-form baselines (pinv, lstsq, Cholesky) behind the backend signature;
* :mod:`.worker`: what runs in the isolated subprocess: one record = solver x setting x QP form x set;
* :mod:`.acceptance`: the QP law's acceptance applied to each answer (projection, step certificate);
* :mod:`.runner`: the job list, subprocess isolation with a timeout, resumable results.json;
* :mod:`.environment`: machine, library and BLAS facts recorded with the results;
* :mod:`.kinematics_timing`: CasADi (graph / generated C) vs Pinocchio evaluation time;
* :mod:`.peers`: pink's and mink's ``solve_ik`` beside our compiled control step (the peer column;
  the problems in :mod:`.pink_peer` and :mod:`.mink_peer`);
* :mod:`.step_profile`: where a compiled control step and a whole run spend their time;
* :mod:`.pools`: records pooled per solver / setting / start / form for the report;
* :mod:`.report`: report.md and the PNG plots;
* :mod:`.report_certificate`: the report's section on certified steps and the two QP forms;
* :mod:`.qpbenchmark_export`: the same instances as a qpbenchmark test set (imports qpbenchmark).

May import the library core and :mod:`wdcmm_qp.infra`; nothing in the core imports this package.
The fault-injection backends that test the isolation live with the tests (``tests/fault_backends.py``).
"""

from __future__ import annotations

from .problem_set import ProblemSet, load_set
from .problem_sets import QUICK_SETS, SETS
from .runner import BenchConfig, run_benchmark
from .settings import SETTINGS

__all__ = ["BenchConfig", "QUICK_SETS", "SETS", "SETTINGS", "ProblemSet", "load_set", "run_benchmark"]
