"""The solver settings the benchmark compares, and the accuracy it judges them by.

Two settings per solver:

* ``default``: nothing passed; the solver's own defaults (through the project's backend).
* ``high_accuracy``: every tolerance the solver exposes set to 1e-9 (absolute and relative), with
  the option names of each solver's API as qpsolvers passes them through. The names are those of
  qpbenchmark 2.7.1's ``SolverSettings.set_eps_abs`` / ``set_eps_rel`` (the mapping the
  qpsolvers/qpbenchmark maintainers keep per solver), with eps_rel = 1e-9 instead of 0 where a
  relative tolerance exists; cvxopt and ECOS also get ``abstol`` / ``reltol`` (their duality-gap
  tolerances, cvxopt.solvers.options and ECOS's settings). Exact solvers (quadprog) take none.
  A backend that rejects a setting is recorded as a failed record with the error, not skipped.

Cold start: a fresh workspace for every problem (the backend is reset before each solve). Warm
start: one backend for the whole sequence, its workspace updated in place and started from the
previous solution; only for backends that declare ``supports_warm_start``.

Two forms of the same QP (``FORMS``), both with eq. (4) as unconstrained minimizer and the same
metric M (:mod:`wdcmm_qp.qp.eq4`): ``textbook``, in x = qdot with ``f = -M x4`` (a solver meets
eq. (4) only to about cond(M) eps: it stresses solvers), and ``deviation``, in d = x - x4 with
f = 0 (what the QP law solves; exact at d = 0 with no active bound).

Success (per problem): the solver reports success, and the error against the reference
``err = ||x - x*||_inf / max(1 rad/s, ||x*||_inf)`` and the bound violation [rad/s] are both
``<= TOL_ACCURATE`` ("accurate") or ``<= TOL_EXACT`` ("eq.(4)-exact"). "Certified": the law would
integrate the answer (:mod:`.acceptance`: projected into the box, then the step certificate).
"""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError

TOL_ACCURATE = 1e-6
TOL_EXACT = 1e-9
HIGH_EPS = 1e-9

_E = HIGH_EPS
#: high-accuracy settings per solver (bare solver name; direct and qpsolvers backends alike).
HIGH_ACCURACY: dict[str, dict[str, Any]] = {
    "clarabel": {"tol_feas": _E, "tol_gap_abs": _E, "tol_gap_rel": _E},
    "cvxopt": {"feastol": _E, "abstol": _E, "reltol": _E},
    "daqp": {"primal_tol": _E, "dual_tol": _E},
    "ecos": {"feastol": _E, "abstol": _E, "reltol": _E},
    "highs": {"primal_feasibility_tolerance": _E, "dual_feasibility_tolerance": _E},
    "osqp": {"eps_abs": _E, "eps_rel": _E},
    "piqp": {"eps_abs": _E, "eps_rel": _E, "eps_duality_gap_abs": _E, "eps_duality_gap_rel": _E},
    "proxqp": {"eps_abs": _E, "eps_rel": _E, "check_duality_gap": True, "eps_duality_gap_abs": _E,
               "eps_duality_gap_rel": _E},
    "qpalm": {"eps_abs": _E, "eps_rel": _E},
    "quadprog": {},
    "scs": {"eps_abs": _E, "eps_rel": _E},
}

#: setting name -> description (report)
SETTINGS: dict[str, str] = {
    "default": "the solver's defaults",
    "high_accuracy": f"every tolerance = {HIGH_EPS:g} (abs and rel; names per solver in settings.HIGH_ACCURACY)",
}

#: form name -> description (report); the first is the default of a record without one.
FORMS: dict[str, str] = {
    "textbook": "min 1/2 x^T M x - (M x4)^T x over the box (build_wdcmm_qp): stresses solvers",
    "deviation": "min 1/2 d^T M d over the shifted box, x = x4 + d (build_wdcmm_step): what the QP law solves",
}

#: closed-form baselines (unconstrained sets only), see baselines.py; their records' form
BASELINES = ("closed_form_pinv", "closed_form_lstsq", "closed_form_cholesky")
BASELINE_FORM = "closed_form"


def solver_settings(solver: str, setting: str) -> dict[str, Any]:
    """The settings dict passed to ``make_backend`` for ``solver`` at ``setting``.

    Raises:
        ConfigError: unknown setting name, or no high-accuracy mapping for the solver.
    """
    if setting not in SETTINGS:
        raise ConfigError(f"unknown setting {setting!r}; valid: {sorted(SETTINGS)}", name="setting", value=setting)
    if setting == "default" or solver in BASELINES:
        return {}
    bare = solver.removeprefix("qpsolvers:")
    if bare not in HIGH_ACCURACY:
        raise ConfigError(f"no high-accuracy settings declared for solver {solver!r}", name="setting",
                          value=solver)
    return dict(HIGH_ACCURACY[bare])


#: What a row does not measure, stated in the report next to the verdict.
ROUTING_NOTES: dict[str, str] = {
    "clarabel": "on the unconstrained sets qpsolvers never calls Clarabel: a QP without constraints goes to its "
                "own solve_unconstrained (SciPy LSQR), whose unboundedness check rejects ~half of the Scheme-2 "
                "problems (cond(H) ~ 1e5); those rows measure that fallback, not Clarabel",
    "scs": "same as Clarabel: unconstrained QPs go to qpsolvers' LSQR fallback, not to SCS",
    "highs": "through qpsolvers; default and high_accuracy give identical iterates here (HiGHS' QP solver keeps "
             "primal feasibility and ignores the primal tolerance, per qpbenchmark's note)",
}


def sim_solver() -> str:
    """The solver the constrained trajectories are simulated with: DAQP (direct backend if present)."""
    from ..qp.backends import make_backend

    for name in ("daqp", "qpsolvers:daqp", "quadprog"):
        try:
            make_backend(name, 2)
            return name
        except ConfigError:
            continue
    raise ConfigError("no exact QP solver (daqp, quadprog) is installed to simulate the constrained sets",
                      name="solver", value=None)
