"""OSQP (ADMM, tolerance-based) through a persistent ``osqp.OSQP`` workspace (osqp 1.x API).

The box ``lb <= x <= ub`` is the constraint ``l <= A x <= u`` with A the sparse n x n identity;
absent bounds are OSQP's own infinity ``OSQP_INFTY = 1e30`` (what OSQP clips +-inf to). A problem
without any bound is set up with no constraint rows at all (A = None).

P is passed as its FULL upper triangle in CSC form, built here with every entry kept even when it
is zero, so the sparsity pattern never changes and ``update(Px=...)`` can overwrite the values of
any later P of the same size (``scipy.sparse.triu(P)`` would drop structural zeros and break
later updates).

Workspace: the first solve calls ``setup``; later solves with the same n and the same bound
presence call ``update`` (``Px`` only when P changed, which refactors the KKT matrix; ``q``, ``l``,
``u`` always) and re-solve in place. Anything else, a failed solve, or :meth:`reset` sets up again.

Warm start (``warm_start=True``): OSQP's own ``warm_starting`` setting (on by default in OSQP):
each solve starts from the primal AND dual iterates the previous solve left in the workspace,
which is more than ``OSQP.warm_start(x=...)`` (primal only) could give. A cold backend sets
``warm_starting=False``, so each solve starts from x = y = 0: the same iterates as a fresh setup,
except that the step size rho adapted by the previous solves is kept. ``warm_starting`` is
therefore not a user setting. A new setup always starts cold.

Success is status ``solved`` only; ``solved inaccurate``, ``maximum iterations reached`` and the
infeasibility statuses are failures.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from ...errors import ConfigError
from ..problem import QPProblem
from ._common import Kind, box_bounds, check_setting_types
from .base import Backend, QPSolution

#: OSQP's infinity (``osqp.constant("OSQP_INFTY")``): bounds beyond it are treated as absent.
OSQP_INFTY = 1e30

_KINDS: dict[str, Kind] = {
    "verbose": "bool", "eps_abs": "float", "eps_rel": "float", "eps_prim_inf": "float",
    "eps_dual_inf": "float", "max_iter": "int", "time_limit": "float", "polishing": "bool",
    "polish_refine_iter": "int", "delta": "float", "rho": "float", "rho_is_vec": "bool", "sigma": "float",
    "alpha": "float", "scaling": "int", "adaptive_rho": "int", "adaptive_rho_interval": "int",
    "adaptive_rho_fraction": "float", "adaptive_rho_tolerance": "float", "check_termination": "int",
    "check_dualgap": "bool", "scaled_termination": "bool", "solver_type": ("direct", "indirect"),
    "cg_max_iter": "int", "cg_tol_reduction": "int", "cg_tol_fraction": "float",
    "cg_preconditioner": (None, "diagonal"),
}


def triu_pattern(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The full upper triangle of an n x n matrix in CSC order: (row index of every entry, CSC
    column pointer, flat C-order index of every entry, so ``P.take(flat)`` gives the CSC data)."""
    rows = np.concatenate([np.arange(j + 1) for j in range(n)]).astype(np.int64)
    cols = np.concatenate([np.full(j + 1, j) for j in range(n)]).astype(np.int64)
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))]).astype(np.int64)
    return rows, indptr, rows * n + cols


class OsqpBackend(Backend):
    """OSQP with a kept workspace (see the module docstring).

    ``default_settings`` are OSQP 1.1's own defaults (``osqp_set_default_settings``), unchanged
    except ``verbose``: ``eps_abs=1e-3``, ``eps_rel=1e-3``, ``eps_prim_inf=eps_dual_inf=1e-4``,
    ``max_iter=4000``, ``time_limit=1e10`` s, ``polishing=False``, ``polish_refine_iter=3``,
    ``delta=1e-6``, ``rho=0.1``, ``rho_is_vec=True``, ``sigma=1e-6``, ``alpha=1.6``, ``scaling=10``,
    ``adaptive_rho=1`` (iteration-based), ``adaptive_rho_interval=50``, ``adaptive_rho_tolerance=5``,
    ``check_termination=25``, ``check_dualgap=True``, ``scaled_termination=False``.
    ``verbose=False`` (OSQP's default is True: a banner and a log at every setup and solve, no
    effect on the result).

    These defaults are LOOSE: on an ill-conditioned box QP (cond(P) ~ 1e6) OSQP reports "solved"
    with an x that is O(1) away from the solution. Set ``eps_abs``/``eps_rel`` (and ``max_iter``)
    explicitly for accuracy; the error then still scales like eps / lambda_min(P) on the free
    variables.
    """

    name = "osqp"
    exact = False
    supports_warm_start = True
    default_settings: dict[str, Any] = {
        "verbose": False, "eps_abs": 1e-3, "eps_rel": 1e-3, "eps_prim_inf": 1e-4, "eps_dual_inf": 1e-4,
        "max_iter": 4000, "time_limit": 1e10, "polishing": False, "polish_refine_iter": 3, "delta": 1e-6,
        "rho": 0.1, "rho_is_vec": True, "sigma": 1e-6, "alpha": 1.6, "scaling": 10, "adaptive_rho": 1,
        "adaptive_rho_interval": 50, "adaptive_rho_tolerance": 5.0, "check_termination": 25,
        "check_dualgap": True, "scaled_termination": False,
    }
    allowed_settings = frozenset(_KINDS)

    def __init__(self, n: int, *, settings: dict[str, Any] | None = None, warm_start: bool = False) -> None:
        super().__init__(n, settings=settings, warm_start=warm_start)
        check_setting_types(self.name, self.settings, _KINDS)
        try:  # OSQP's own validation (types and ranges), on a 1-variable problem; nothing is solved
            osqp.OSQP().setup(sp.csc_matrix(np.ones((1, 1))), np.zeros(1), sp.identity(1, format="csc"),
                              -np.ones(1), np.ones(1), **self._setup_settings())
        except Exception as exc:
            why = repr(exc)
            if isinstance(exc, osqp.OSQPException) and exc.args:
                try:
                    why = f"OSQP error {osqp.SolverError(exc.args[0]).name} (OSQP printed the reason)"
                except ValueError:
                    pass
            raise ConfigError(f"solver 'osqp' rejected settings {self.settings}: {why}", name="settings",
                              value=self.settings) from exc
        self._pattern = triu_pattern(n)
        self.reset()

    def _setup_settings(self) -> dict[str, Any]:
        return {**self.settings, "warm_starting": bool(self.warm_start)}

    def reset(self) -> None:
        self._solver: Any = None
        self._key: tuple[int, bool] | None = None
        self._Px: np.ndarray | None = None

    def _solve(self, problem: QPProblem) -> QPSolution:
        t0 = time.perf_counter()
        n = problem.n
        box = box_bounds(problem.lb, problem.ub, n, OSQP_INFTY)
        bounded = box is not None
        if self._pattern[1].shape[0] != n + 1:
            self._pattern = triu_pattern(n)
        rows, indptr, flat = self._pattern
        Px = np.asarray(problem.P, dtype=np.float64).take(flat)  # a new array: OSQP may keep it
        q = np.array(problem.q, dtype=np.float64)
        if box is not None:
            lo, up = box
        key = (n, bounded)
        if self._solver is None or key != self._key:
            self.reset()
            P = sp.csc_matrix((Px, rows.copy(), indptr.copy()), shape=(n, n))
            solver = osqp.OSQP()
            if bounded:
                solver.setup(P, q, sp.identity(n, format="csc"), lo, up, **self._setup_settings())
            else:
                solver.setup(P, q, None, None, None, **self._setup_settings())
            self._solver, self._key, self._Px = solver, key, Px
        else:
            kw: dict[str, Any] = {"q": q}
            if bounded:
                kw["l"], kw["u"] = lo, up
            if not np.array_equal(Px, self._Px):
                kw["Px"] = Px
                self._Px = Px
            self._solver.update(**kw)
        t1 = time.perf_counter()
        res = self._solver.solve(raise_error=False)
        t2 = time.perf_counter()
        info = res.info
        ok = info.status_val == osqp.SolverStatus.OSQP_SOLVED
        x = np.array(res.x, dtype=np.float64) if ok else None
        if not ok:
            self.reset()  # do not warm-start from a failed iterate
        return QPSolution(x, ok, str(info.status), int(info.iter), t1 - t0, t2 - t1)
