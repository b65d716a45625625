"""Planning over the whole task: the exact discrete model (:mod:`.model`), the NLP (:mod:`.nlp`),
the planner that solves it and re-simulates the plan as an ordinary run (:mod:`.plan`).

Part of the core, above the simulator: imports the core (the exact discrete model of
:mod:`wdcmm_qp.discrete`, the simulator, the run configuration) and ipopt through CasADi, never
the applications."""

from .model import DiscreteModel, discrete_model, sinc
from .nlp import PlanProblem, PlanSolution, build_problem, solve_problem
from .plan import CONTROL_DT, FLOOR, WARM_STARTS, plan
from .replay import ControlReplay

__all__ = ["CONTROL_DT", "FLOOR", "WARM_STARTS", "ControlReplay", "DiscreteModel", "PlanProblem", "PlanSolution",
           "build_problem", "discrete_model", "plan", "sinc", "solve_problem"]
