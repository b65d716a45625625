"""OSQP (ADMM, tolerance-based) through a persistent ``osqp.OSQP`` workspace (osqp 1.x API).

The box ``lb <= x <= ub`` and the rows ``lc <= C x <= uc`` are the constraint ``l <= A x <= u``
with ``A = [I; C]`` (sparse: the n x n identity, then C with every entry structural); rows with
``l == u`` are OSQP's equalities. Absent bounds are OSQP's own infinity ``OSQP_INFTY = 1e30``
(what OSQP clips +-inf to). Without any finite box bound the identity block is left out, and a
problem without bounds and rows is set up with no constraint rows at all (A = None). ADMM
accepts a positive semidefinite P (``supports_semidefinite``).

P is passed as its FULL upper triangle in CSC form, built here with every entry kept even when it
is zero, so the sparsity pattern never changes and ``update(Px=...)`` can overwrite the values of
any later P of the same size (``scipy.sparse.triu(P)`` would drop structural zeros and break
later updates).

Workspace: the first solve calls ``OSQP.setup``; later solves with the same structure (n, box
presence, number of rows and which rows are equalities) update the data in place (``Px``/``Ax``
only when P resp. C changed, which refactors the KKT matrix; ``q``, ``l``, ``u`` always) and
re-solve. Anything else, a failed solve or update, or
:meth:`reset` sets up again. Updates and solves call the extension-level solver ``OSQP._solver``
(``update_data_vec``, ``update_data_mat``, ``solve``, ``info``, ``solution``) rather than
``OSQP.update``/``OSQP.solve``: in osqp 1.1.3 ``OSQP.update`` discards the error code of the
update, so data OSQP rejects (l > u, a P that makes the KKT matrix not quasi-definite) leave the
PREVIOUS problem in place and the next solve returns its solution as "solved"; the wrapper also
costs ~25 us per update and ~25 us per solve at n = 8 (the solve wrapper builds a namespace of the
whole info struct).

Warm start (``warm_start=True``): OSQP's own ``warm_starting`` setting (on by default in OSQP):
each solve starts from the primal AND dual iterates the previous solve left in the workspace,
which is more than ``OSQP.warm_start(x=...)`` (primal only) could give. A cold backend sets
``warm_starting=False``, so each solve starts from x = y = 0; it differs from a fresh setup only
in keeping the step size rho adapted by the previous solves and the Ruiz scaling computed at the
first setup (OSQP keeps the scaling when P is updated), so it agrees with fresh solves to the
tolerance, not bit for bit. ``warm_starting`` is therefore not a user setting. A new setup always
starts cold.

Success is status ``solved`` only; ``solved inaccurate``, ``maximum iterations reached`` and the
infeasibility statuses are failures.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from ...budget import SOLVER_TIME_LIMIT_S
from ...errors import ConfigError
from ..problem import QPProblem
from ._common import InfeasibleBounds, Kind, check_setting_types, problem_bounds, stacked_bounds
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


_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)


def _error_name(code: Any) -> str:
    try:
        return osqp.SolverError(int(code)).name
    except (TypeError, ValueError):
        return f"OSQP error {code!r}"


def triu_pattern(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The full upper triangle of an n x n matrix in CSC order: (row index of every entry, CSC
    column pointer, flat C-order index of every entry, so ``P.take(flat)`` gives the CSC data)."""
    rows = np.concatenate([np.arange(j + 1) for j in range(n)]).astype(np.int64)
    cols = np.concatenate([np.full(j + 1, j) for j in range(n)]).astype(np.int64)
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))]).astype(np.int64)
    return rows, indptr, rows * n + cols


def stacked_pattern(n: int, m: int, bounded: bool) -> tuple[np.ndarray, np.ndarray]:
    """CSC (row index of every entry, column pointer) of ``[I; C]`` (of C alone when not bounded)
    with all m x n entries of C structural; the matching data is :func:`stacked_data`."""
    first = n if bounded else 0  # row of C's first row in A
    rows = np.concatenate([np.r_[[j] if bounded else [], first + np.arange(m)] for j in range(n)])
    return rows.astype(np.int64), np.arange(n + 1, dtype=np.int64) * (m + int(bounded))


def stacked_data(C: np.ndarray | None, n: int, bounded: bool) -> np.ndarray:
    """The CSC data of :func:`stacked_pattern` for this C (a new array)."""
    if C is None:
        return np.ones(n)
    if bounded:
        return np.concatenate([np.ones((n, 1)), C.T], axis=1).ravel()
    return C.T.ravel()


class OsqpBackend(Backend):
    """OSQP with a kept workspace (see the module docstring).

    ``default_settings`` are OSQP 1.1's own defaults (``osqp_set_default_settings``), unchanged
    except ``verbose`` and the project's cap on one call (``project_caps``, :mod:`wdcmm_qp.budget`):
    ``time_limit=1`` s (OSQP's own is 1e10 s; the status is then ``run time limit reached``, a failed
    solve), and ``eps_abs=1e-3``, ``eps_rel=1e-3``, ``eps_prim_inf=eps_dual_inf=1e-4``,
    ``max_iter=4000``, ``polishing=False``, ``polish_refine_iter=3``,
    ``delta=1e-6``, ``rho=0.1``, ``rho_is_vec=True``, ``sigma=1e-6``, ``alpha=1.6``, ``scaling=10``,
    ``adaptive_rho=1`` (iteration-based), ``adaptive_rho_interval=50``, ``adaptive_rho_tolerance=5``,
    ``check_termination=25``, ``check_dualgap=True``, ``scaled_termination=False``.
    ``verbose=False`` (OSQP's default is True: a banner and a log at every setup and solve, no
    effect on the result).

    These defaults are LOOSE. Measured on n = 8 box QPs (tests/test_backends.py): "solved" with
    x up to 1.4e-2 off at cond(P) ~ 1e2..1e3, and 0.9 off (median; never below 7e-5) at
    cond(P) ~ 1e6. Set ``eps_abs``/``eps_rel`` (and ``max_iter``) explicitly for accuracy; the
    error then still scales like eps * cond(P) (eps = 1e-12: <= 5e-12 resp. 1.5e-6, up to 10^4
    iterations). ``polishing=True`` gives machine precision when the conditioning is good, but at
    cond ~ 1e6 it made results WORSE (up to 6e-3 at eps 1e-12): it solves a reduced KKT system
    regularised by ``delta=1e-6`` with only ``polish_refine_iter=3`` refinement steps. With
    polishing on, OSQP 1.1.3 prints "Polishing not needed ..." even with ``verbose=False``.
    """

    name = "osqp"
    exact = False
    supports_warm_start = True
    supports_constraints = True
    supports_semidefinite = True
    project_caps: dict[str, Any] = {"time_limit": SOLVER_TIME_LIMIT_S}
    default_settings: dict[str, Any] = {
        "verbose": False, "eps_abs": 1e-3, "eps_rel": 1e-3, "eps_prim_inf": 1e-4, "eps_dual_inf": 1e-4,
        "max_iter": 4000, **project_caps, "polishing": False, "polish_refine_iter": 3, "delta": 1e-6,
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
                why = f"{_error_name(exc.args[0])} (OSQP printed the reason)"
            raise ConfigError(f"solver 'osqp' rejected settings {self.settings}: {why}", name="settings",
                              value=self.settings) from exc
        self._pattern = triu_pattern(n)
        self.setups = 0  # workspaces set up so far (the first solve, then each re-setup)
        self.reset()

    def _setup_settings(self) -> dict[str, Any]:
        return {**self.settings, "warm_starting": bool(self.warm_start)}

    def reset(self) -> None:
        self._osqp: Any = None  # the osqp.OSQP object (kept alive: it owns the workspace)
        self._ext: Any = None  # its extension-level solver (osqp.OSQP._solver)
        self._key: tuple[Any, ...] | None = None
        self._Px: Any = None  # the CSC data of the P of the workspace
        self._Ax: Any = None  # the CSC data of its A

    def _setup(self, key: tuple[Any, ...], Px: np.ndarray, q: np.ndarray, Ax: np.ndarray | None,
               lo: np.ndarray | None, up: np.ndarray | None) -> str | None:
        """New workspace; returns a failure status or None."""
        n, bounded, m = key[0], key[1], key[2]
        rows, indptr, _ = self._pattern
        P = sp.csc_matrix((Px, rows.copy(), indptr.copy()), shape=(n, n))  # zeros stay structural
        A = None
        if Ax is not None:
            a_rows, a_ptr = stacked_pattern(n, m, bounded)
            A = sp.csc_matrix((Ax, a_rows, a_ptr), shape=((n if bounded else 0) + m, n))
        solver = osqp.OSQP()
        try:
            solver.setup(P, q, A, lo, up, **self._setup_settings())
        except osqp.OSQPException as exc:
            return f"setup failed: {_error_name(exc.args[0] if exc.args else None)}"
        ext = getattr(solver, "_solver", None)
        if not all(hasattr(ext, a) for a in ("update_data_vec", "update_data_mat", "solve", "info", "solution")):
            raise RuntimeError("osqp.OSQP._solver does not have the osqp 1.x extension API this backend uses")
        self._osqp, self._ext, self._key, self._Px, self._Ax = solver, ext, key, Px, Ax
        self.setups += 1
        return None

    def _solve(self, problem: QPProblem) -> QPSolution:
        t0 = time.perf_counter()
        n, C = problem.n, problem.C
        m = 0 if C is None else C.shape[0]
        try:
            box, rows = problem_bounds(problem, OSQP_INFTY)
        except InfeasibleBounds as exc:
            return QPSolution(None, False, str(exc), None, time.perf_counter() - t0, 0.0)
        bounded = box is not None
        Ax = None
        lo, up = stacked_bounds(box, rows) or (None, None)
        if bounded or m:
            Ax = stacked_data(np.asarray(C, dtype=np.float64) if m else None, n, bounded)
        if self._pattern[1].shape[0] != n + 1:
            self._pattern = triu_pattern(n)
        Px = np.asarray(problem.H, dtype=np.float64).take(self._pattern[2])  # new array: OSQP may keep it
        q = np.array(problem.f, dtype=np.float64)
        key = (n, bounded, m, None if rows is None else rows[2].tobytes())
        if self._ext is None or key != self._key:
            self.reset()
            failed = self._setup(key, Px, q, Ax, lo, up)
            if failed is not None:
                return QPSolution(None, False, failed, None, time.perf_counter() - t0, 0.0)
        else:
            # the extension-level calls return OSQP's error code, which osqp.OSQP.update drops (a
            # rejected update would silently leave the previous data in place); they also skip
            # ~25 us of Python in the wrapper
            err = self._ext.update_data_vec(q=q, l=lo, u=up)
            new_P = not np.array_equal(Px, self._Px)
            new_A = m > 0 and not np.array_equal(Ax, self._Ax)  # type: ignore[arg-type]
            if err == 0 and (new_P or new_A):
                err = self._ext.update_data_mat(P_x=Px if new_P else None, P_i=None,
                                                A_x=Ax if new_A else None, A_i=None)
                self._Px, self._Ax = Px, Ax
            if err != 0:
                self.reset()
                return QPSolution(None, False, f"update failed: {_error_name(err)}", None,
                                  time.perf_counter() - t0, 0.0)
        t1 = time.perf_counter()
        self._ext.solve()
        t2 = time.perf_counter()
        info = self._ext.info
        status, iters = str(info.status), int(info.iter)
        if info.status_val != _SOLVED:
            self.reset()  # do not warm-start from a failed iterate
            return QPSolution(None, False, status, iters, t1 - t0, t2 - t1)
        sol = self._ext.solution
        y = np.array(sol.y, dtype=np.float64) if (bounded or m) else np.zeros(0)
        nb = n if bounded else 0
        return QPSolution(np.array(sol.x, dtype=np.float64), True, status, iters, t1 - t0, t2 - t1,
                          dual_box=y[:n].copy() if bounded else np.zeros(n), dual_rows=y[nb:].copy())
