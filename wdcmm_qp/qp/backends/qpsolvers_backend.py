"""Any solver of the ``qpsolvers`` package, through ``qpsolvers.solve_problem`` (no workspace kept).

Registered as ``qpsolvers:<name>`` for every solver qpsolvers reports installed, and under the
bare name for those without a direct backend here. Settings are passed to the solver as keyword
arguments; they are checked once, on a tiny probe problem, when the backend is created.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ...errors import ConfigError
from ..problem import QPProblem
from .base import Backend, QPSolution, sanitize_bounds, timed

#: Solvers that are active-set or direct (exact to rounding) rather than tolerance-based.
EXACT = {"quadprog", "daqp", "qpoases", "cvxopt_exact"}


class QpsolversBackend(Backend):
    supports_warm_start = False

    def __init__(self, n: int, *, solver: str, settings: dict[str, Any] | None = None,
                 warm_start: bool = False) -> None:
        self.solver = solver
        self.name = f"qpsolvers:{solver}"
        self.exact = solver in EXACT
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

        lb, ub = sanitize_bounds(problem.lb, problem.ub)
        prob, setup = timed(qpsolvers.Problem, problem.P, problem.q, lb=lb, ub=ub)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol, t = timed(qpsolvers.solve_problem, prob, solver=self.solver, **self.settings)
        x = sol.x if sol.found else None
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
        status = "solved" if sol.found else "not found"
        return QPSolution(x, bool(sol.found), status, it, setup, t)
