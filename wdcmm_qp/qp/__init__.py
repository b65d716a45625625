"""Paper eq. (4) as an exact QP, its limits, interchangeable solvers, and the law that certifies
each step.

* :mod:`.eq4`: the step's QP in deviation form (``build_wdcmm_step``) and the textbook form in x
  (``build_wdcmm_qp``), exact for every eta >= 0 and every J; derivation in
  ``formulations/qp_derivation.md``.
* :mod:`.problem`: :class:`QPProblem`, the inspectable problem every backend takes.
* :mod:`.limits`: velocity, joint-position and acceleration limits as box constraints.
* :mod:`.step_certificate`: the project's own check of a solution (bounds, KKT, distance to eq. (4)).
* :mod:`.eq4_certificate`: the check of a step against eq. (4) itself (forward error, sensitivity to
  rounding of J; outcomes certified, ill-conditioned, regularised, wrong).
* :mod:`.backends`: one module per solver backend behind one signature.
* :mod:`.law`: the QP law used by the simulator (build, solve, certify, fallback).

May import the core (errors, formulation, kinematics, resolution); never the applications.
"""

from typing import Any

from ..errors import ConfigError
from ..formulation import Formulation
from ..infra.suggest import did_you_mean
from .eq4 import WdcmmQP, build_wdcmm_qp, build_wdcmm_step, metric, wdcmm_qp_matrices
from .problem import QPProblem

#: ``[qp] objective`` values and what they solve.
OBJECTIVES = {
    "weighted": "eq. (4)'s weighted least squares over the limits (H-metric projection of eq. (4))",
    "tracking_first": "best tracking the limits allow, then eq. (4)'s objective (lexicographic)",
    "time_scaled": "fastest progress along the path that keeps it tracked, then eq. (4)'s objective",
}


def qp_objective(formulation: Formulation) -> str:
    """The formulation's ``[qp] objective`` (default ``"weighted"``).

    Raises:
        ConfigError: ``[qp]`` not a table, an unknown key, an unknown objective, or a
            ``tracking_tolerance`` with another objective than ``"tracking_first"``.
    """
    table = formulation.tables.get("qp", {})
    if not isinstance(table, dict) or set(table) - {"objective", "tracking_tolerance"}:
        raise ConfigError(f"[qp] takes only objective = one of {sorted(OBJECTIVES)} and tracking_tolerance, got "
                          f"{table!r}", name="qp", value=table)
    objective = table.get("objective", "weighted")
    if objective not in OBJECTIVES:
        raise ConfigError(f"unknown [qp] objective {objective!r}{did_you_mean(objective, OBJECTIVES)}; known: "
                          f"{sorted(OBJECTIVES)}", name="qp.objective",
                          value=objective)
    if "tracking_tolerance" in table and objective != "tracking_first":
        raise ConfigError(f"[qp] tracking_tolerance applies to objective = \"tracking_first\" only, not {objective!r}",
                          name="qp.tracking_tolerance", value=table["tracking_tolerance"])
    return str(objective)


def make_qp_law(formulation: Formulation, n_q: int, *, robot: Any = None, **kw: Any) -> Any:
    """The QP law of the formulation's objective (options: ``solver=``, ``settings=``,
    ``warm_start=``, ``fallback=``; see :class:`.law.QPLaw`)."""
    from .law import QPLaw
    from .priority_law import TimeScaledLaw, TrackingFirstLaw

    cls = {"weighted": QPLaw, "tracking_first": TrackingFirstLaw, "time_scaled": TimeScaledLaw}
    return cls[qp_objective(formulation)](formulation, n_q, robot=robot, **kw)


__all__ = ["OBJECTIVES", "QPProblem", "WdcmmQP", "build_wdcmm_qp", "build_wdcmm_step", "make_qp_law", "metric",
           "qp_objective", "wdcmm_qp_matrices"]
