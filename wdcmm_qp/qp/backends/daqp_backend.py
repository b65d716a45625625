"""DAQP (dual active-set, exact to rounding) through a persistent ``daqp.Model`` workspace.

The box ``lb <= x <= ub`` is given to DAQP as *simple bounds*: ``bupper``/``blower`` of length n
with a constraint matrix A of 0 rows (DAQP reads the first ``len(bupper) - rows(A)`` entries as
bounds on x). An absent bound is DAQP's own infinity ``DAQP_INF = 1e30`` (DAQP never activates a
bound at +-1e30); a problem without any bound is set up with no constraints at all.

Workspace: the first solve calls ``Model.setup``; later solves with the same n and the same bound
presence (some finite bound vs none) call ``Model.update`` (H, f and the bounds) and re-solve in
the same memory. Anything else, a failed solve, or :meth:`reset` sets up a new model.

Warm start (``warm_start=True``): DAQP's ``Model.update`` keeps the working set of the previous
solve unless a ``sense`` array is passed, so a warm solve starts from the previous active set
(typically 1 iteration on slowly varying problems, against one per active bound from scratch).
A cold backend passes ``sense = 0`` (all constraints inactive) at every update, which is exactly a
fresh solve. A new setup always starts cold.

Success is DAQP exitflag 1 (``DAQP_EXIT_OPTIMAL``) only. Exitflag 2 (``SOFT_OPTIMAL``: optimal
with some *soft* constraint violated) cannot happen here because no constraint is declared soft,
and would mean a violated bound, so it is a failure too. The negative flags are failures:
-1 infeasible, -2 cycling, -3 unbounded, -4 iteration limit, -5 nonconvex, -6 overdetermined
initial working set, -7 time limit, -8 unsupported.
"""

from __future__ import annotations

import time
from typing import Any

import daqp
import numpy as np

from ...errors import ConfigError
from ..problem import QPProblem
from ._common import INFEASIBLE_BOUNDS, Kind, box_bounds, check_setting_types
from .base import Backend, QPSolution

#: DAQP's infinity: bounds at or beyond it are never activated.
DAQP_INF = 1e30

EXITFLAGS = {2: "soft_optimal", 1: "optimal", -1: "infeasible", -2: "cycling", -3: "unbounded",
             -4: "iteration_limit", -5: "nonconvex", -6: "overdetermined_initial",
             -7: "time_limit", -8: "unsupported"}

#: Accepted settings and their kinds. Left out, because they concern features a box QP does not
#: use: ``rho_soft``/``w_soft`` (soft constraints), ``eq_reduction`` (equalities), ``presolve``
#: (mixed-integer).
_KINDS: dict[str, Kind] = {
    "primal_tol": "float", "dual_tol": "float", "zero_tol": "float", "pivot_tol": "float",
    "progress_tol": "float", "cycle_tol": "int", "iter_limit": "int", "fval_bound": "float",
    "eps_prox": "real", "eta_prox": "real", "rel_subopt": "float", "abs_subopt": "float",
    "sing_tol": "float", "refactor_tol": "float", "time_limit": "float",
}


def _status(flag: int) -> str:
    return EXITFLAGS.get(int(flag), f"exitflag {int(flag)}")


class DaqpBackend(Backend):
    """DAQP with a kept workspace (see the module docstring).

    ``default_settings`` are DAQP 0.11's own defaults (``daqp.Model().settings``), unchanged:
    ``primal_tol=1e-6`` (a bound violated by less than this is not activated, so it is also the
    bound-violation tolerance), ``dual_tol=1e-12``, ``zero_tol=1e-11``, ``pivot_tol=1e-8``,
    ``progress_tol=1e-14``, ``cycle_tol=10``, ``iter_limit=10000``, ``fval_bound=1e30``,
    ``eps_prox=-1e-6`` (negative: proximal regularisation only if H is found singular),
    ``eta_prox=-1.0``, ``rel_subopt=0``, ``abs_subopt=0``, ``sing_tol=3.7e-11``,
    ``refactor_tol=1e-9``, ``time_limit=0`` (none).
    """

    name = "daqp"
    exact = True
    supports_warm_start = True
    default_settings: dict[str, Any] = {
        "primal_tol": 1e-6, "dual_tol": 1e-12, "zero_tol": 1e-11, "pivot_tol": 1e-8,
        "progress_tol": 1e-14, "cycle_tol": 10, "iter_limit": 10000, "fval_bound": 1e30,
        "eps_prox": -1e-6, "eta_prox": -1.0, "rel_subopt": 0.0, "abs_subopt": 0.0,
        "sing_tol": 3.7e-11, "refactor_tol": 1e-9, "time_limit": 0.0,
    }
    allowed_settings = frozenset(_KINDS)

    def __init__(self, n: int, *, settings: dict[str, Any] | None = None, warm_start: bool = False) -> None:
        super().__init__(n, settings=settings, warm_start=warm_start)
        check_setting_types(self.name, self.settings, _KINDS)
        try:  # DAQP's own coercion, on a throw-away model
            daqp.Model().settings = self.settings
        except (TypeError, ValueError, OverflowError) as exc:
            raise ConfigError(f"solver 'daqp' rejected settings {self.settings}: {exc}", name="settings",
                              value=self.settings) from exc
        self.setups = 0  # workspaces set up so far (the first solve, then each re-setup)
        self.reset()

    def reset(self) -> None:
        self._model: Any = None
        self._key: tuple[int, bool] | None = None
        self._A0: Any = None
        self._sense0: Any = None  # all constraints inactive (a cold start)

    def _solve(self, problem: QPProblem) -> QPSolution:
        t0 = time.perf_counter()
        n = problem.n
        box = box_bounds(problem.lb, problem.ub, n, DAQP_INF)
        bounded = box is not None
        # own copies: DAQP keeps pointers into the arrays it is given
        P = np.array(problem.P, dtype=np.float64, order="C")
        q = np.array(problem.q, dtype=np.float64)
        if box is not None:
            bl, bu = box
            if not (bl <= bu).all():  # also NaN (see INFEASIBLE_BOUNDS)
                return QPSolution(None, False, INFEASIBLE_BOUNDS, None, time.perf_counter() - t0, 0.0)
        key = (n, bounded)
        if self._model is None or key != self._key:
            self.reset()
            m = n if bounded else 0
            self._A0 = np.zeros((0, n))
            self._sense0 = np.zeros(m, dtype=np.intc)
            model = daqp.Model()
            model.settings = self.settings
            if bounded:
                flag, _ = model.setup(P, q, self._A0, bu, bl, self._sense0.copy())
            else:
                flag, _ = model.setup(P, q, self._A0, np.zeros(0), np.zeros(0), self._sense0.copy())
            if flag < 0:
                return QPSolution(None, False, f"setup failed: {_status(flag)}", None,
                                  time.perf_counter() - t0, 0.0)
            self._model, self._key = model, key
            self.setups += 1
        else:
            kw: dict[str, Any] = {"f": q}
            if bounded:
                kw["bupper"], kw["blower"] = bu, bl
                if not self.warm_start:
                    kw["sense"] = self._sense0.copy()
            kw["H"] = P  # refactoring H (~1 us at n = 8) is cheaper than comparing it with the last P
            flag = self._model.update(**kw)
            if flag < 0:
                self.reset()
                return QPSolution(None, False, f"update failed: {_status(flag)}", None,
                                  time.perf_counter() - t0, 0.0)
        t1 = time.perf_counter()
        x, _fval, exitflag, info = self._model.solve()
        t2 = time.perf_counter()
        ok = int(exitflag) == 1
        if not ok:
            self.reset()  # do not warm-start from a failed working set
        return QPSolution(np.asarray(x, dtype=np.float64) if ok else None, ok, _status(exitflag),
                          int(info["iterations"]), t1 - t0, t2 - t1)
