"""Planning over the whole task: the exact discrete model (:mod:`.model`), the NLP (:mod:`.nlp`),
the planner that solves it and re-simulates the plan as an ordinary run (:mod:`.plan`), its
defaults (:mod:`.defaults`).

Part of the core, above the simulator: imports the core (the exact discrete model of
:mod:`wdcmm_qp.discrete`, the simulator, the run configuration) and ipopt through CasADi, never
the applications. The names below are imported on first use, so that :mod:`.defaults` (the command
line's parser reads it) loads without CasADi."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..infra.lazy import lazy_exports
from .defaults import CONTROL_DT, FLOOR, IPOPT_OPTIONS, REGULARISATION, WARM_STARTS

if TYPE_CHECKING:
    from .model import DiscreteModel, discrete_model, sinc
    from .nlp import PlanProblem, PlanSolution, build_problem, solve_problem
    from .plan import plan
    from .replay import ControlReplay

_LAZY: dict[str, tuple[str, ...]] = {
    ".model": ("DiscreteModel", "discrete_model", "sinc"),
    ".nlp": ("PlanProblem", "PlanSolution", "build_problem", "solve_problem"),
    ".plan": ("plan",),
    ".replay": ("ControlReplay",),
}
__getattr__, __dir__ = lazy_exports(globals(), __name__, _LAZY)


__all__ = ["CONTROL_DT", "FLOOR", "IPOPT_OPTIONS", "REGULARISATION", "WARM_STARTS", "ControlReplay", "DiscreteModel",
           "PlanProblem", "PlanSolution", "build_problem", "discrete_model", "plan", "sinc", "solve_problem"]
