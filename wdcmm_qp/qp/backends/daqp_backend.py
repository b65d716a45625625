"""DAQP (dual active-set, exact to rounding) through a persistent ``daqp.Model`` workspace.

The box ``lb <= x <= ub`` is given to DAQP as *simple bounds* and the rows ``lc <= C x <= uc`` as
its general constraints: ``A = C`` and ``bupper``/``blower`` of length n + m (DAQP reads the
first ``len(bupper) - rows(A)`` entries as bounds on x). Rows with ``lc == uc`` are declared
equalities (``sense = 5``: active and immutable). An absent bound is DAQP's own infinity
``DAQP_INF = 1e30`` (DAQP never activates a bound at +-1e30); without any finite box bound no
simple bounds are declared.

Singular H (``supports_semidefinite``): at DAQP 0.11's default ``eps_prox = -1e-6`` (negative:
automatic) DAQP detects a numerically singular H in its Cholesky factorisation and then solves
by proximal-point iterations (each an exact active-set solve of the problem regularised by
``eps/2 ||x - x_k||^2``) until x is a fixed point; with ``eps_prox = 0`` it refuses such an H
(exitflag -5). On singular problems the result is therefore exact only to the proximal
stopping tolerance, not to rounding: at the defaults (``eta_prox = -1``, automatic) measured up to
8.3e-8 relative (median ~1e-10), with ``eta_prox = 1e-10`` up to 4e-11 at similar cost
(tests/test_constraints.py; ``eta_prox = 1e-16`` no longer converges).

Workspace: the first solve calls ``Model.setup``; later solves with the same structure (n, box
presence, number of rows and which rows are equalities) call ``Model.update`` (H, f, A and the
bounds) and re-solve in the same memory. Anything else, a failed solve, or :meth:`reset` sets
up a new model.

Lean entry (:meth:`DaqpBackend.solve_box`): ``min 1/2 x^T H x`` over a box only, for a caller
that guarantees a finite symmetric positive definite H and NaN-free bounds (the compiled QP law);
the same workspace, settings, key and exit handling as :meth:`solve`, without the problem object,
its checks and the copies.

Warm start (``warm_start=True``): DAQP's ``Model.update`` keeps the working set of the previous
solve unless a ``sense`` array is passed, so a warm solve starts from the previous active set
(typically 1 iteration on slowly varying problems, against one per active bound from scratch).
A cold backend passes the initial ``sense`` (every inequality inactive, the equalities) at every
update, which is exactly a fresh solve. A new setup always starts cold.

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
from ._common import InfeasibleBounds, Kind, check_setting_types, problem_bounds, stacked_bounds
from .base import Backend, QPSolution

#: DAQP's infinity: bounds at or beyond it are never activated.
DAQP_INF = 1e30

EXITFLAGS = {2: "soft_optimal", 1: "optimal", -1: "infeasible", -2: "cycling", -3: "unbounded",
             -4: "iteration_limit", -5: "nonconvex", -6: "overdetermined_initial",
             -7: "time_limit", -8: "unsupported"}

#: Equality row: active (1) and immutable (4).
SENSE_EQUALITY = 5

#: Accepted settings and their kinds. Left out, because they concern features these QPs do not
#: use: ``rho_soft``/``w_soft`` (soft constraints), ``presolve`` (mixed-integer).
_KINDS: dict[str, Kind] = {
    "eq_reduction": (-1, 0, 1),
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
    ``refactor_tol=1e-9``, ``time_limit=0`` (none), ``eq_reduction=0`` (automatic elimination
    of equality rows).
    """

    name = "daqp"
    exact = True
    supports_warm_start = True
    supports_constraints = True
    supports_semidefinite = True
    default_settings: dict[str, Any] = {
        "primal_tol": 1e-6, "dual_tol": 1e-12, "zero_tol": 1e-11, "pivot_tol": 1e-8,
        "progress_tol": 1e-14, "cycle_tol": 10, "iter_limit": 10000, "fval_bound": 1e30,
        "eps_prox": -1e-6, "eta_prox": -1.0, "rel_subopt": 0.0, "abs_subopt": 0.0,
        "sing_tol": 3.7e-11, "refactor_tol": 1e-9, "time_limit": 0.0, "eq_reduction": 0,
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
        self._zeros = np.zeros(0)
        self.setups = 0  # workspaces set up so far (the first solve, then each re-setup)
        self.reset()

    def reset(self) -> None:
        self._model: Any = None
        self._kept: tuple[np.ndarray, ...] = ()  # the arrays DAQP points into
        self._key: tuple[Any, ...] | None = None
        self._sense0: Any = None  # every inequality inactive, the equalities (a cold start)

    def _f0(self, n: int) -> np.ndarray:
        """A kept zero cost vector of length n."""
        if self._zeros.shape[0] != n:
            self._zeros = np.zeros(n)
        return self._zeros

    def solve_box(self, H: np.ndarray, lo: np.ndarray, hi: np.ndarray, *, finite: bool = False) -> QPSolution:
        """Solve ``min 1/2 x^T H x`` over ``lo <= x <= hi`` (see the module docstring; H, lo and hi
        are kept by DAQP until the next solve, so they must not be modified in between).
        ``finite=True``: the caller knows every bound is finite (not replaced by ``DAQP_INF``)."""
        t0 = time.perf_counter()
        n = H.shape[0]
        if finite:
            bl, bu = lo, hi
        else:
            bl = np.minimum(np.maximum(lo, -DAQP_INF), DAQP_INF)
            bu = np.minimum(np.maximum(hi, -DAQP_INF), DAQP_INF)
        key = (n, True, 0, None)  # the key of solve() for a box without rows: one workspace for both
        if self._model is None or key != self._key:
            self.reset()
            sense0 = np.zeros(n, dtype=np.intc)
            model = daqp.Model()
            model.settings = self.settings
            flag, _ = model.setup(H, self._f0(n), np.zeros((0, n)), bu, bl, sense0.copy())
            if flag < 0:
                return QPSolution(None, False, f"setup failed: {_status(flag)}", None,
                                  time.perf_counter() - t0, 0.0)
            self._model, self._key, self._sense0 = model, key, sense0
            self._kept = (H, bu, bl)
            self.setups += 1
        else:
            # f too: after a setup by solve() DAQP would still point into that call's f
            f = self._f0(n)
            if self.warm_start:
                flag = self._model.update(H=H, f=f, bupper=bu, blower=bl)
            else:
                flag = self._model.update(H=H, f=f, bupper=bu, blower=bl, sense=self._sense0.copy())
            if flag < 0:
                self.reset()
                return QPSolution(None, False, f"update failed: {_status(flag)}", None,
                                  time.perf_counter() - t0, 0.0)
            self._kept = (H, bu, bl)
        t1 = time.perf_counter()
        x, _fval, exitflag, info = self._model.solve()
        t2 = time.perf_counter()
        if int(exitflag) != 1 or not np.isfinite(x).all():
            self.reset()
            status = _status(exitflag) if int(exitflag) != 1 else f"{_status(exitflag)} (non-finite x)"
            return QPSolution(None, False, status, int(info["iterations"]), t1 - t0, t2 - t1)
        return QPSolution(x, True, "optimal", int(info["iterations"]), t1 - t0, t2 - t1,
                          dual_box=info["lam"])

    def _solve(self, problem: QPProblem) -> QPSolution:
        t0 = time.perf_counter()
        n, C = problem.n, problem.C
        m = 0 if C is None else C.shape[0]
        try:
            box, rows = problem_bounds(problem, DAQP_INF)
        except InfeasibleBounds as exc:
            return QPSolution(None, False, str(exc), None, time.perf_counter() - t0, 0.0)
        # own copies: DAQP keeps pointers into the arrays it is given
        H = np.array(problem.H, dtype=np.float64, order="C")
        f = np.array(problem.f, dtype=np.float64)
        A = np.array(C, dtype=np.float64, order="C") if m else np.zeros((0, n))
        bl, bu = stacked_bounds(box, rows) or (np.zeros(0), np.zeros(0))
        key = (n, box is not None, m, None if rows is None else rows[2].tobytes())
        if self._model is None or key != self._key:
            self.reset()
            ms = n if box is not None else 0
            sense0 = np.zeros(ms + m, dtype=np.intc)
            if rows is not None:
                sense0[ms:][rows[2]] = SENSE_EQUALITY
            model = daqp.Model()
            model.settings = self.settings
            flag, _ = model.setup(H, f, A, bu, bl, sense0.copy())
            if flag < 0:
                return QPSolution(None, False, f"setup failed: {_status(flag)}", None,
                                  time.perf_counter() - t0, 0.0)
            self._model, self._key, self._sense0 = model, key, sense0
            self.setups += 1
        else:
            kw: dict[str, Any] = {"f": f}
            if bu.size:
                kw["bupper"], kw["blower"] = bu, bl
                if not self.warm_start:
                    kw["sense"] = self._sense0.copy()
            if m:
                kw["A"] = A
            kw["H"] = H  # refactoring H (~1 us at n = 8) is cheaper than comparing it with the last H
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
            return QPSolution(None, False, _status(exitflag), int(info["iterations"]), t1 - t0, t2 - t1)
        lam = np.asarray(info["lam"], dtype=np.float64)
        ms = n if box is not None else 0
        dual_box = lam[:n].copy() if ms else np.zeros(n)
        return QPSolution(np.asarray(x, dtype=np.float64), True, _status(exitflag), int(info["iterations"]),
                          t1 - t0, t2 - t1, dual_box=dual_box, dual_rows=lam[ms:].copy())
