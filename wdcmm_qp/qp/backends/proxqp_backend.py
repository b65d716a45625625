"""ProxQP (proximal augmented Lagrangian, tolerance-based) through a persistent dense ``proxqp`` QP.

The box ``lb <= x <= ub`` uses ProxQP's native box constraints
(``proxsuite.proxqp.dense.QP(n, 0, 0, box_constraints=True)``, ``l_box``/``u_box``), with no
equality and no general inequality rows. Absent bounds (+-inf) are replaced by +-1e20
(:data:`~.base.BIG`, the sanitising of :func:`~.base.sanitize_bounds`) before ProxQP sees them; a
problem without any bound is set up without box constraints.

Workspace: the first solve builds the QP object, applies every setting and calls ``init``; later
solves with the same n and the same bound presence call ``update`` (H only when P changed, g and
the box always) and re-solve in place. Anything else, a failed solve, or :meth:`reset` builds a
new object.

Warm start (``warm_start=True``): ``settings.initial_guess = WARM_START_WITH_PREVIOUS_RESULT``, so
each solve starts from the previous primal and dual solution (the first solve of a workspace from
zero). A cold backend keeps ProxQP's default ``EQUALITY_CONSTRAINED_INITIAL_GUESS``, computed
afresh at every solve; it differs from a fresh setup only in keeping the Ruiz preconditioner of
the first ``init`` (``update_preconditioner=False``), so it agrees with fresh solves to the
tolerance, not bit for bit. ``initial_guess`` is therefore not a user setting. All settings,
including ``initial_guess``, are set BEFORE ``init()``: proxsuite 0.8.0 crashes the process when
the warm-start mode is changed after ``init()`` and before the first ``solve()`` of a problem
with box constraints. A re-setup starts cold.

Success is ``PROXQP_SOLVED`` only (not ``PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE``, max-iter or
infeasibility statuses).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from proxsuite import proxqp

from ...errors import ConfigError
from ..problem import QPProblem
from ._common import INFEASIBLE_BOUNDS, Kind, box_bounds, check_setting_types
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


class ProxqpBackend(Backend):
    """ProxQP dense with a kept workspace (see the module docstring).

    ``default_settings`` are proxsuite 0.8.0's own defaults, unchanged: ``eps_abs=1e-5``,
    ``eps_rel=0`` (stop when the primal and dual residuals, inf-norm, are <= eps_abs), ``max_iter=10000``,
    ``max_iter_in=1500``, ``verbose=False``, ``compute_timings=False``, ``check_duality_gap=False``,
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
    default_settings: dict[str, Any] = {
        "eps_abs": 1e-5, "eps_rel": 0.0, "max_iter": 10000, "max_iter_in": 1500, "verbose": False,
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
        self._key: tuple[int, bool] | None = None
        self._P: Any = None  # the P of the workspace

    def _solve(self, problem: QPProblem) -> QPSolution:
        t0 = time.perf_counter()
        n = problem.n
        box = box_bounds(problem.lb, problem.ub, n, BIG)
        bounded = box is not None
        P = np.array(problem.P, dtype=np.float64, order="F")
        q = np.array(problem.q, dtype=np.float64)
        if box is not None:
            bl, bu = box
            if not (bl <= bu).all():  # also NaN (see INFEASIBLE_BOUNDS)
                return QPSolution(None, False, INFEASIBLE_BOUNDS, None, time.perf_counter() - t0, 0.0)
        key = (n, bounded)
        if self._qp is None or key != self._key:
            self.reset()
            qp = proxqp.dense.QP(n, 0, 0, bounded)
            self._apply_settings(qp)  # all settings before init() (see the module docstring)
            cp = bool(self.settings.get("compute_preconditioner", True))
            if bounded:
                qp.init(P, q, None, None, None, None, None, bl, bu, compute_preconditioner=cp)
            else:
                qp.init(P, q, None, None, None, None, None, compute_preconditioner=cp)
            self._qp, self._key, self._P = qp, key, P
            self.setups += 1
        else:
            kw: dict[str, Any] = {"g": q,
                                  "update_preconditioner": bool(self.settings.get("update_preconditioner", False))}
            if bounded:
                kw["l_box"], kw["u_box"] = bl, bu
            if not np.array_equal(P, self._P):
                kw["H"] = P
                self._P = P
            self._qp.update(**kw)
        t1 = time.perf_counter()
        self._qp.solve()
        t2 = time.perf_counter()
        res = self._qp.results
        status = res.info.status
        ok = status == _SOLVED
        x = np.array(res.x, dtype=np.float64) if ok else None
        iters = int(res.info.iter)
        if not ok:
            self.reset()  # do not warm-start from a failed iterate
        return QPSolution(x, ok, status.name, iters, t1 - t0, t2 - t1)
