"""The planner's defaults, in one place: imported by :mod:`.plan`, :mod:`.nlp`, the ``plan`` command's parser
and the experiment's plan rows (this module imports nothing, so the command line can build its parser
without loading CasADi)."""

from __future__ import annotations

from typing import Any

#: Default control interval H [s] and manipulability floor (fraction of w_arm(0)) [-].
CONTROL_DT = 0.05
FLOOR = 0.5
#: rho [m^2] of the capacity-weighted regulariser lambda_p^2 rho mean((qdot / limit)^2) (:mod:`.nlp`) where the
#: planner's default ``regularisation = "auto"`` applies it: where eq. (4)'s damping eta Lambda vanishes.
REGULARISATION = 1e-6
#: What :func:`.plan.plan` runs as compiled C (:mod:`.compiled`): the interval functions (default), the whole
#: NLP, or nothing (CasADi's graph).
COMPILE_MODES = ("intervals", "nlp", "none")
#: Where ipopt starts (:func:`.plan.plan`'s ``warm_start``).
WARM_STARTS = ("closed_form", "law", "rest")
#: ipopt's options for a plan (:func:`.nlp.build_problem`; ``ipopt_options`` override them). The barrier
#: parameter is chosen every iteration from the iterate's complementarity (``mu_strategy = "adaptive"``), not
#: decreased monotonically from 0.1: the objective is of order 1e-5 (m^2/s^2 at errors of 1e-5 m), and a barrier
#: of 0.1 first pulls the warm start off the path (docs/planning.md, "Solver settings"). Tolerances: ``tol``
#: 1e-8, the constraint violation 1e-9 [m, rad] also at an acceptable point; bounds neither relaxed nor left.
IPOPT_OPTIONS: dict[str, Any] = {"print_level": 0, "sb": "yes", "tol": 1e-8, "constr_viol_tol": 1e-9,
                                 "acceptable_constr_viol_tol": 1e-9, "max_iter": 1000, "bound_relax_factor": 0.0,
                                 "honor_original_bounds": "yes", "mu_strategy": "adaptive"}
