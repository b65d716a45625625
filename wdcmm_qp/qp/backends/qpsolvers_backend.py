"""Any solver of the ``qpsolvers`` package, through ``qpsolvers.solve_problem`` (no workspace kept).

Registered as ``qpsolvers:<name>`` for every solver qpsolvers reports installed, and under the
bare name for those without a direct backend here. Settings are passed to the solver as keyword
arguments; they are checked once, on a tiny probe problem, when the backend is created.

The C rows go in as qpsolvers' ``G x <= h`` (each side of an inequality row below 1e20 in
magnitude; beyond that a side is absent, like a box bound) and ``A x = b`` (the equality rows),
see :meth:`QPProblem.qpsolvers_rows`; every qpsolvers solver
takes them. A singular H is passed on only to the solvers in :data:`SEMIDEFINITE` (checked on
this machine by tests/test_constraints.py); the others refuse it before solving.

One call is bounded (:data:`PROJECT_CAPS`, :mod:`wdcmm_qp.budget`): ProxQP's outer iterations
and the OSQP and Clarabel time limit are set by the project unless the settings give them (ProxQP's
one-shot ``solve`` takes no inner cap, so its outer cap is the direct backend's total, 1e5, over
ProxQP's 1,500 inner iterations: 66); the other installed solvers stop on their own iteration caps
(PIQP 250, DAQP) or are finite active-set methods (quadprog).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ...budget import PROXQP_MAX_ITER, PROXQP_MAX_ITER_IN, SOLVER_TIME_LIMIT_S
from ...errors import ConfigError
from ..problem import QPProblem
from ._common import InfeasibleBounds, box_bounds, row_bounds
from .base import BIG, Backend, QPSolution, sanitize_bounds, timed

#: Solvers that are active-set or direct (exact to rounding) rather than tolerance-based.
EXACT = {"quadprog", "daqp", "qpoases", "cvxopt_exact"}
#: Solvers that accept a positive semidefinite H (proximal, ADMM or interior-point methods, and
#: DAQP's automatic proximal regularisation). quadprog (Goldfarb-Idnani needs a Cholesky factor
#: of H) is not one; solvers not listed are treated as not accepting it.
SEMIDEFINITE = {"clarabel", "daqp", "osqp", "piqp", "proxqp"}
#: Settings the project gives a solver unless overridden: caps on the work of one call.
PROJECT_CAPS: dict[str, dict[str, Any]] = {
    "proxqp": {"max_iter": PROXQP_MAX_ITER * PROXQP_MAX_ITER_IN // 1500},
    "osqp": {"time_limit": SOLVER_TIME_LIMIT_S},
    "clarabel": {"time_limit": SOLVER_TIME_LIMIT_S},
}


class QpsolversBackend(Backend):
    supports_warm_start = False
    supports_constraints = True

    def __init__(self, n: int, *, solver: str, settings: dict[str, Any] | None = None,
                 warm_start: bool = False) -> None:
        self.solver = solver
        self.name = f"qpsolvers:{solver}"
        self.exact = solver in EXACT
        self.supports_semidefinite = solver in SEMIDEFINITE
        self.project_caps = dict(PROJECT_CAPS.get(solver, {}))
        self.default_settings = dict(self.project_caps)
        super().__init__(n, settings=settings, warm_start=warm_start)
        self._probe()

    def _probe(self) -> None:
        import qpsolvers

        P = np.eye(2)
        prob = qpsolvers.Problem(P, np.array([1.0, -1.0]), lb=np.array([-0.5, -0.5]), ub=np.array([0.5, 0.5]))
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            # the dense -> CSC conversion notice of sparse solvers (clarabel, highs, qpalm, scs) is
            # not a rejected setting
            warnings.filterwarnings("ignore", category=qpsolvers.warnings.SparseConversionWarning)
            # nor is osqp 1.x's notice that the default of solve(raise_error=) will change
            # (qpsolvers:osqp was refused whatever the settings)
            warnings.filterwarnings("ignore", category=PendingDeprecationWarning)
            try:
                qpsolvers.solve_problem(prob, solver=self.solver, **self.settings)
            except Exception as exc:
                raise ConfigError(f"solver {self.solver!r} rejected settings {self.settings}: {exc}",
                                  name="settings", value=self.settings) from exc

    def _solve(self, problem: QPProblem) -> QPSolution:
        import qpsolvers

        try:  # refuse what the direct backends refuse (an lb or lc at +inf would read as absent)
            box_bounds(problem.lb, problem.ub, problem.n, BIG)
            row_bounds(problem.lc, problem.uc, problem.m, BIG)
        except InfeasibleBounds as exc:
            return QPSolution(None, False, str(exc))
        lb, ub = sanitize_bounds(problem.lb, problem.ub)
        G, h, A, b = problem.qpsolvers_rows(big=BIG)
        prob, setup = timed(qpsolvers.Problem, problem.H, problem.f, G, h, A, b, lb=lb, ub=ub)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol, t = timed(qpsolvers.solve_problem, prob, solver=self.solver, **self.settings)
        extras = sol.extras or {}
        it = None
        for key in ("iter", "iterations", "niter"):
            if key in extras:
                try:
                    it = int(extras[key])
                except (TypeError, ValueError):
                    pass
        info = extras.get("info")
        if it is None and info is not None:
            for key in ("iter", "iterations"):
                if hasattr(info, key):
                    it = int(getattr(info, key))
        if not sol.found:
            return QPSolution(None, False, "not found", it, setup, t)
        dual_box, dual_rows = self._duals(problem, sol, lb is not None or ub is not None)
        return QPSolution(sol.x, True, "solved", it, setup, t, dual_box=dual_box, dual_rows=dual_rows)

    @staticmethod
    def _duals(problem: QPProblem, sol: Any, boxed: bool) -> tuple[np.ndarray | None, np.ndarray | None]:
        """qpsolvers' (z_box, z, y) in this project's convention, where the solver gave them."""
        n, m = problem.n, problem.m
        dual_box = None
        if sol.z_box is not None and len(sol.z_box) == n:
            dual_box = np.asarray(sol.z_box, dtype=np.float64)
        elif not boxed:
            dual_box = np.zeros(n)
        if not m:
            return dual_box, np.zeros(0)
        lc, uc = problem.row_bounds()
        eq = lc == uc
        up, lo = ~eq & (np.abs(uc) < BIG), ~eq & (np.abs(lc) < BIG)
        n_g, n_eq = int(up.sum() + lo.sum()), int(eq.sum())
        z = np.zeros(0) if sol.z is None else np.asarray(sol.z, dtype=np.float64)
        y = np.zeros(0) if sol.y is None else np.asarray(sol.y, dtype=np.float64)
        if z.shape != (n_g,) or y.shape != (n_eq,):
            return dual_box, None
        rows = np.zeros(m)
        rows[eq] = y
        k = int(up.sum())
        rows[up] += z[:k]
        rows[lo] -= z[k:]
        return dual_box, rows
