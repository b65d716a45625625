"""ProxQP (proximal augmented Lagrangian, tolerance-based) through a persistent dense ``proxqp`` QP.

The box ``lb <= x <= ub`` uses ProxQP's native box constraints
(``proxsuite.proxqp.dense.QP(n, n_eq, n_in, box_constraints=True)``, ``l_box``/``u_box``); the
rows ``lc <= C x <= uc`` with ``lc == uc`` are its equalities ``A x = b``, the others its
inequalities ``l <= C x <= u``. Absent bounds (+-inf) are replaced by +-1e20 (:data:`~.base.BIG`,
the sanitising of :func:`~.base.sanitize_bounds`) before ProxQP sees them; a problem without any
finite box bound is set up without box constraints. ProxQP is a proximal method and accepts a
positive semidefinite H (``supports_semidefinite``).

Workspace: the first solve builds the QP object, applies every setting and calls ``init``; later
solves with the same structure (n, box presence, which rows are equalities) call ``update`` (H,
A, C only when they changed; g and the bounds always) and re-solve in place. Anything else, a
failed solve, or :meth:`reset` builds a new object.

Warm start (``warm_start=True``): ``settings.initial_guess = WARM_START_WITH_PREVIOUS_RESULT``, so
each solve starts from the previous primal and dual solution (the first solve of a workspace from
zero). A cold backend keeps ProxQP's default ``EQUALITY_CONSTRAINED_INITIAL_GUESS``, computed
afresh at every solve; it differs from a fresh setup only in keeping the Ruiz preconditioner of
the first ``init`` (``update_preconditioner=False``), so it agrees with fresh solves to the
tolerance, not bit for bit. ``initial_guess`` is therefore not a user setting. All settings,
including ``initial_guess``, are set BEFORE ``init()``: proxsuite 0.8.0 crashes the process when
the warm-start mode is changed after ``init()`` and before the first ``solve()`` of a problem
with box constraints. A re-setup starts cold. Warm-started from the result of an unrelated
problem with constraint rows, ProxQP 0.8.0 can stop after 2-3 iterations with
``PROXQP_PRIMAL_INFEASIBLE`` on a feasible problem (2 of 40 random n = 9 problems, also at
eps 1e-12); a warm backend therefore retries such a solve once, cold, in a new workspace (a truly
infeasible problem costs two solves).

Success is ``PROXQP_SOLVED`` only (not ``PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE``, max-iter or
infeasibility statuses).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from proxsuite import proxqp

from ...budget import PROXQP_MAX_ITER, PROXQP_MAX_ITER_IN
from ...errors import ConfigError
from ..problem import QPProblem
from ._common import InfeasibleBounds, Kind, check_setting_types, problem_bounds
from .base import BIG, Backend, QPSolution

_KINDS: dict[str, Kind] = {
    "eps_abs": "float", "eps_rel": "float", "max_iter": "int", "max_iter_in": "int", "verbose": "bool",
    "compute_timings": "bool", "check_duality_gap": "bool", "eps_duality_gap_abs": "float",
    "eps_duality_gap_rel": "float", "eps_primal_inf": "float", "eps_dual_inf": "float",
    "default_rho": "float", "default_mu_eq": "float", "default_mu_in": "float", "mu_min_eq": "float",
    "mu_min_in": "float", "mu_max_eq_inv": "float", "mu_max_in_inv": "float", "mu_update_factor": "float",
    "alpha_bcl": "float", "beta_bcl": "float", "alpha_gpdal": "float", "cold_reset_mu_eq": "float",
    "cold_reset_mu_in": "float", "nb_iterative_refinement": "int",
    "refactor_dual_feasibility_threshold": "float", "refactor_rho_threshold": "float",
    "frequence_infeasibility_check": "int", "bcl_update": "bool", "compute_preconditioner": "bool",
    "update_preconditioner": "bool", "preconditioner_max_iter": "int", "preconditioner_accuracy": "float",
    "primal_infeasibility_solving": "bool", "default_H_eigenvalue_estimate": "real",
}

_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED
_PRIMAL_INFEASIBLE = proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE


class ProxqpBackend(Backend):
    """ProxQP dense with a kept workspace (see the module docstring).

    ``default_settings`` are proxsuite 0.8.0's own defaults except the project's caps on one call
    (``project_caps``, :mod:`wdcmm_qp.budget`): ``max_iter=1000`` outer and ``max_iter_in=100`` inner
    iterations per outer one (ProxQP's own, 10000 and 1500, let one call run 140 s; the status is then
    ``PROXQP_MAX_ITER_REACHED``, a failed solve), and ``eps_abs=1e-5``,
    ``eps_rel=0`` (stop when the primal and dual residuals, inf-norm, are <= eps_abs), ``verbose=False``,
    ``compute_timings=False``, ``check_duality_gap=False``,
    ``eps_primal_inf=eps_dual_inf=1e-4``, ``default_rho=1e-6``, ``default_mu_eq=1e-3``,
    ``default_mu_in=0.1``, ``nb_iterative_refinement=10``, ``compute_preconditioner=True``,
    ``update_preconditioner=False`` (the Ruiz scaling of the first ``init`` is kept by ``update``),
    ``preconditioner_max_iter=10``, ``preconditioner_accuracy=1e-3``. Other keys of
    ``proxqp.Settings`` listed in ``allowed_settings`` keep ProxQP's default unless given.

    Accuracy trap: without ``check_duality_gap`` ProxQP stops on the primal and dual residuals
    only, which multipliers on INACTIVE bounds can satisfy, so complementarity is not enforced:
    at the defaults it reported ``PROXQP_SOLVED`` with x up to 0.23 away from the solution on
    well-conditioned n = 8 box QPs (median 2.7e-6; tests/test_backends.py), and at
    ``eps_abs=1e-10`` still 1.7e-7 away. For accuracy set ``eps_abs`` AND
    ``check_duality_gap=True`` with ``eps_duality_gap_abs`` (all 1e-12: measured <= 5e-13 at
    cond(P) ~ 1e3 and <= 7.5e-8 at cond(P) ~ 1e6).
    """

    name = "proxqp"
    exact = False
    supports_warm_start = True
    supports_constraints = True
    supports_semidefinite = True
    project_caps: dict[str, Any] = {"max_iter": PROXQP_MAX_ITER, "max_iter_in": PROXQP_MAX_ITER_IN}
    default_settings: dict[str, Any] = {
        **project_caps, "eps_abs": 1e-5, "eps_rel": 0.0, "verbose": False,
        "compute_timings": False, "check_duality_gap": False, "eps_primal_inf": 1e-4, "eps_dual_inf": 1e-4,
        "default_rho": 1e-6, "default_mu_eq": 1e-3, "default_mu_in": 0.1, "nb_iterative_refinement": 10,
        "compute_preconditioner": True, "update_preconditioner": False, "preconditioner_max_iter": 10,
        "preconditioner_accuracy": 1e-3,
    }
    allowed_settings = frozenset(_KINDS)

    def __init__(self, n: int, *, settings: dict[str, Any] | None = None, warm_start: bool = False) -> None:
        super().__init__(n, settings=settings, warm_start=warm_start)
        check_setting_types(self.name, self.settings, _KINDS)
        try:  # proxsuite's own type checks, on a throw-away object (no init: nothing is solved)
            self._apply_settings(proxqp.dense.QP(1, 0, 0, True))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"solver 'proxqp' rejected settings {self.settings}: {exc}", name="settings",
                              value=self.settings) from exc
        self.setups = 0  # workspaces set up so far (the first solve, then each re-setup)
        self.reset()

    def _apply_settings(self, qp: Any) -> None:
        s = qp.settings
        for key, value in self.settings.items():
            setattr(s, key, value)
        if self.warm_start:
            s.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT

    def reset(self) -> None:
        self._qp: Any = None
        self._key: tuple[Any, ...] | None = None
        self._mats: tuple[Any, Any, Any] = (None, None, None)  # the H, A, C of the workspace

    def _solve(self, problem: QPProblem) -> QPSolution:
        t0 = time.perf_counter()
        setups_before = self.setups
        n, Cm = problem.n, problem.C
        m = 0 if Cm is None else Cm.shape[0]
        try:
            box, rows = problem_bounds(problem, BIG)
        except InfeasibleBounds as exc:
            return QPSolution(None, False, str(exc), None, time.perf_counter() - t0, 0.0)
        bounded = box is not None
        H = np.array(problem.H, dtype=np.float64, order="F")
        g = np.array(problem.f, dtype=np.float64)
        A = b = C = lo = up = None
        eq = None
        if rows is not None:
            rlo, rup, eq = rows
            if eq.any():
                A, b = np.array(Cm[eq], dtype=np.float64), rlo[eq]  # type: ignore[index]
            if not eq.all():
                C, lo, up = np.array(Cm[~eq], dtype=np.float64), rlo[~eq], rup[~eq]  # type: ignore[index]
        n_eq = 0 if A is None else A.shape[0]
        n_in = 0 if C is None else C.shape[0]
        key = (n, bounded, m, None if eq is None else eq.tobytes())
        if self._qp is None or key != self._key:
            self.reset()
            qp = proxqp.dense.QP(n, n_eq, n_in, bounded)
            self._apply_settings(qp)  # all settings before init() (see the module docstring)
            cp = bool(self.settings.get("compute_preconditioner", True))
            if bounded:
                qp.init(H, g, A, b, C, lo, up, box[0], box[1], compute_preconditioner=cp)  # type: ignore[index]
            else:
                qp.init(H, g, A, b, C, lo, up, compute_preconditioner=cp)
            self._qp, self._key, self._mats = qp, key, (H, A, C)
            self.setups += 1
        else:
            kw: dict[str, Any] = {"g": g,
                                  "update_preconditioner": bool(self.settings.get("update_preconditioner", False))}
            if bounded:
                kw["l_box"], kw["u_box"] = box  # type: ignore[misc]
            if n_eq:
                kw["b"] = b
            if n_in:
                kw["l"], kw["u"] = lo, up
            for name, new, old in zip(("H", "A", "C"), (H, A, C), self._mats, strict=True):
                if new is not None and not np.array_equal(new, old):
                    kw[name] = new
            self._mats = (H, A, C)
            self._qp.update(**kw)
        t1 = time.perf_counter()
        self._qp.solve()
        t2 = time.perf_counter()
        res = self._qp.results
        status = res.info.status
        iters = int(res.info.iter)
        if status != _SOLVED:
            fresh = self.setups > setups_before  # this solve set up its own (cold) workspace
            self.reset()  # do not warm-start from a failed iterate
            if self.warm_start and not fresh and status == _PRIMAL_INFEASIBLE:
                return self._solve(problem)  # the once-only cold retry (module docstring)
            return QPSolution(None, False, status.name, iters, t1 - t0, t2 - t1)
        z = np.array(res.z, dtype=np.float64)  # inequality rows, then the box
        dual_rows = np.zeros(m)
        if eq is not None:
            dual_rows[eq] = np.asarray(res.y, dtype=np.float64)
            dual_rows[~eq] = z[:n_in]
        dual_box = z[n_in:n_in + n].copy() if bounded else np.zeros(n)
        return QPSolution(np.array(res.x, dtype=np.float64), True, status.name, iters, t1 - t0, t2 - t1,
                          dual_box=dual_box, dual_rows=dual_rows)
