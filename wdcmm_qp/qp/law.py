"""The QP law: paper eq. (4) solved as a QP (problem.py), with optional limits (limits.py).

Per control step: build the QP (H, f of eq. (4), the limits' box), solve it with the named backend,
check the answer, and either return it or apply the formulation's fallback. A solve that fails,
returns a non-finite x, or an x that violates its bounds by more than the solver's stated
tolerance is never returned as if it were good: by ``[fallback] policy``

* ``"raise"`` (default): :class:`~wdcmm_qp.errors.SolverError` carrying the problem;
* ``"clip"``: the unconstrained eq. (4) solution clipped into the box;
* ``"zero"``: zero velocity clipped into the box (stop where the box allows).

An empty box (limits in conflict) is an ``infeasible`` event: with ``raise`` it raises; otherwise
the acceleration bound (the only soft limit) is dropped for that step. Every event is counted in
:attr:`QPLaw.events`, which the simulator stores in the run's metrics.

Formulation tables used::

    [solver]
    name = "daqp"          # required here or as solver= (CLI --solver)
    warm_start = false
    [solver.settings]      # backend settings (e.g. eps_abs = 1e-10)
    [fallback]
    policy = "raise"
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..errors import ConfigError, SolverError
from ..formulation import Formulation
from ..kinematics import KinematicState
from ..laws import wdcmm_velocity
from .backends import make_backend
from .limits import LimitSet, parse_limits
from .problem import bound_violation, build_wdcmm_qp

POLICIES = ("raise", "clip", "zero")


class _BoxLaw:
    """What QP and clipped laws share: parameters, limits, the step size, event counters."""

    stateful: bool

    def __init__(self, formulation: Formulation, n_q: int, robot: Any = None) -> None:
        self.formulation = formulation
        self.nu, self.eta = formulation.nu, formulation.eta
        self.Lambda = formulation.Lambda_diag(n_q)
        self.n_q = n_q
        self.limits: LimitSet = parse_limits(formulation.tables.get("limits"), n_q - 2, robot=robot)
        self.stateful = self.limits.stateful
        self.dt: float | None = None
        self.events: dict[str, int] = {"fallbacks": 0, "solver_failures": 0, "infeasible_steps": 0}
        self.last_info: dict[str, Any] = {}

    def bind(self, *, dt: float) -> None:
        """Called by the simulator with its step [s] (used by the acceleration bound)."""
        self.dt = dt

    def _box(self, q: np.ndarray | None, qdot_prev: np.ndarray | None
             ) -> tuple[np.ndarray | None, np.ndarray | None, bool]:
        """(lb, ub, infeasible); None, None when no limit is on."""
        if not self.limits.any:
            return None, None, False
        if q is None:
            raise ConfigError("this formulation has limits; the law needs the joint state q", name="q", value=None)
        lb, ub = self.limits.box(q, qdot_prev, self.dt)
        if np.any(lb > ub):
            return lb, ub, True
        return lb, ub, False


class QPLaw(_BoxLaw):
    """Paper eq. (4) as a QP with optional limits (see module docstring).

    Args:
        formulation: a formulation with ``law = "qp"``.
        n_q: 2 + n.
        robot: the robot (for ``"urdf"`` limits).
        solver: solver name (overrides ``[solver] name``); see
            :func:`wdcmm_qp.qp.backends.available_solvers`.
        settings: backend settings, merged over ``[solver.settings]``.
        warm_start: overrides ``[solver] warm_start``.
        fallback: overrides ``[fallback] policy``.

    Raises:
        ConfigError: no solver named, unknown solver (the message lists the installed ones),
            settings the backend rejects, bad limits, unknown fallback policy.
    """

    def __init__(self, formulation: Formulation, n_q: int, *, robot: Any = None, solver: str | None = None,
                 settings: dict[str, Any] | None = None, warm_start: bool | None = None,
                 fallback: str | None = None) -> None:
        super().__init__(formulation, n_q, robot)
        st = dict(formulation.tables.get("solver", {}))
        unknown = set(st) - {"name", "warm_start", "settings"}
        if unknown:
            raise ConfigError(f"unknown [solver] keys {sorted(unknown)}", name="solver", value=sorted(unknown))
        name = solver if solver is not None else st.get("name")
        if not name:
            from .backends import available_solvers

            raise ConfigError(f"formulation {formulation.name!r} names no solver: give solver= (CLI "
                              f"--solver); installed: {available_solvers()}", name="solver", value=None)
        ws = bool(st.get("warm_start", False)) if warm_start is None else bool(warm_start)
        merged = {**dict(st.get("settings", {})), **(settings or {})}
        self.backend = make_backend(str(name), n_q, settings=merged, warm_start=ws)
        fb = dict(formulation.tables.get("fallback", {}))
        self.policy = fallback if fallback is not None else fb.get("policy", "raise")
        if self.policy not in POLICIES:
            raise ConfigError(f"unknown fallback policy {self.policy!r}; known: {list(POLICIES)}",
                              name="fallback", value=self.policy)
        self.solver_name = str(name)

    def describe(self) -> dict[str, Any]:
        return {"backend": self.backend.describe(), "fallback": self.policy, "limits": self.limits.to_dict()}

    def __call__(self, ks: KinematicState, r_prime: np.ndarray, *, q: np.ndarray | None = None,
                 qdot_prev: np.ndarray | None = None) -> np.ndarray:
        t0 = time.perf_counter()
        lb, ub, infeasible = self._box(q, qdot_prev)
        if infeasible:
            self.events["infeasible_steps"] += 1
            if self.policy == "raise":
                prob = build_wdcmm_qp(ks.J, ks.xi, r_prime, nu=self.nu, eta=self.eta, Lambda=self.Lambda,
                                      lb=lb, ub=ub)
                i = int(np.argmax(lb - ub))  # type: ignore[operator]
                raise SolverError(f"limits in conflict: lb[{i}] = {lb[i]:.6g} > ub[{i}] = {ub[i]:.6g} "  # type: ignore[index]
                                  "(infeasible box)", problem=prob, solver=self.solver_name, status="infeasible")
            lb, ub = self.limits.box(q, qdot_prev, self.dt, with_acceleration=False)  # type: ignore[arg-type]
        prob = build_wdcmm_qp(ks.J, ks.xi, r_prime, nu=self.nu, eta=self.eta, Lambda=self.Lambda, lb=lb, ub=ub)
        build = time.perf_counter() - t0
        sol = self.backend.solve(prob)
        ok = sol.success and sol.x is not None
        viol = prob.bound_violation(sol.x) if ok else float("nan")  # type: ignore[arg-type]
        status = sol.status
        if ok and viol > self.backend.tolerance:
            ok = False
            status = f"{status} (bound violation {viol:.3g} > tolerance {self.backend.tolerance:.3g})"
        used_fallback = 0.0
        if ok:
            x = np.asarray(sol.x, dtype=float)
        else:
            self.events["solver_failures"] += 1
            if self.policy == "raise":
                raise SolverError(f"solver {self.solver_name!r} failed: {status}", problem=prob,
                                  solver=self.solver_name, status=status)
            self.events["fallbacks"] += 1
            used_fallback = 1.0
            if self.policy == "clip":
                x = np.linalg.solve(prob.P, -prob.q)
            else:
                x = np.zeros(self.n_q)
            if lb is not None:
                x = np.clip(x, lb, ub)
            viol = prob.bound_violation(x)
        self.last_info = {
            "solver_status": status, "solver_success": float(sol.success), "solver_iterations":
            float(sol.iterations) if sol.iterations is not None else np.nan, "build_time": build,
            "setup_time": sol.setup_time, "solve_time": sol.solve_time, "bound_violation": viol,
            "fallback_used": used_fallback,
        }
        return x


class ClippedLaw(_BoxLaw):
    """The naive baseline: closed-form eq. (4), then clipped into the limits' box (law = "clipped")."""

    def __init__(self, formulation: Formulation, n_q: int, *, robot: Any = None) -> None:
        super().__init__(formulation, n_q, robot)

    def __call__(self, ks: KinematicState, r_prime: np.ndarray, *, q: np.ndarray | None = None,
                 qdot_prev: np.ndarray | None = None) -> np.ndarray:
        x = wdcmm_velocity(ks.J, ks.xi, r_prime, nu=self.nu, eta=self.eta, Lambda=self.Lambda)
        lb, ub, infeasible = self._box(q, qdot_prev)
        if infeasible:
            self.events["infeasible_steps"] += 1
            lb, ub = self.limits.box(q, qdot_prev, self.dt, with_acceleration=False)  # type: ignore[arg-type]
        if lb is not None:
            x = np.clip(x, lb, ub)
        self.last_info = {"bound_violation": bound_violation(x, lb, ub)}
        return x
