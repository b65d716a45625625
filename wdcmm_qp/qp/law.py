"""The QP law: a controller that owns the solver workspace and turns each control step into a
certified joint/wheel velocity (paper eq. (4) as a QP, with optional limits).

Per control step: the limits' box at (q, dt, qdot_{k-1}); the step's QP (:mod:`.eq4`, in deviation
form, or the tracking-first / time-scaled stages of :mod:`.priority`); the solve; then the
project's own checks, never the solver's word:

1. x is projected into the box (so no integrated velocity exceeds a bound by rounding or by a
   solver's tolerance), and
2. the certificate (:mod:`.step_certificate`) is computed at that x: bound violation, relative KKT
   stationarity and, when no bound is active, the distance to eq. (4). A step that fails it is a
   solver failure.

A failed step is never integrated: by ``[fallback] policy``

* ``"raise"`` (default): :class:`~wdcmm_qp.errors.SolverError` carrying the problem;
* ``"clip"``: eq. (4) projected into the box;
* ``"zero"``: zero velocity projected into the box (stop where the box allows).

An empty box (a joint-position bound in conflict with the acceleration bound) is an ``infeasible``
event: with ``raise`` it raises; with ``clip`` / ``zero`` the step is solved in
:meth:`~.limits.LimitSet.relaxed_box`, which keeps the velocity limits. Every event is counted in
:attr:`QPLaw.events` (the run's metrics) and every step's certificate is recorded (the run's npz).

Formulation tables used::

    [solver]
    name = "daqp"          # required here or as solver= (CLI --solver)
    warm_start = false
    [solver.settings]      # backend settings (e.g. eps_abs = 1e-10)
    [fallback]
    policy = "raise"
    [certificate]
    stationarity = 1e-8    # relative KKT stationarity a step must meet [-]
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from ..errors import ConfigError, SolverError
from ..formulation import Formulation
from ..infra.suggest import did_you_mean
from ..kinematics import KinematicState
from .backends import make_backend
from .damper import parse_damper
from .eq4 import WdcmmQP, build_wdcmm_step
from .eq4_certificate import Eq4Certificate, check_eq4
from .limits import BoxLaw
from .problem import QPProblem
from .step_certificate import PRIMAL_TOL, StepCertificate, certify

POLICIES = ("raise", "clip", "zero")
_CERT_KEYS = {"stationarity"}


def _positive(table: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"[{table}] {key} must be a finite number > 0, got {value!r}", name=f"{table}.{key}",
                          value=value)
    return float(value)


class QPLaw(BoxLaw):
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
            settings the backend rejects, bad limits, unknown fallback policy or certificate key.
    """

    def __init__(self, formulation: Formulation, n_q: int, *, robot: Any = None, solver: str | None = None,
                 settings: dict[str, Any] | None = None, warm_start: bool | None = None,
                 fallback: str | None = None) -> None:
        super().__init__(formulation, n_q, robot)
        st = formulation.tables.get("solver", {})
        if not isinstance(st, dict):
            raise ConfigError(f"[solver] must be a table, got {st!r}", name="solver", value=st)
        unknown = set(st) - {"name", "warm_start", "settings"}
        if unknown:
            raise ConfigError(f"unknown [solver] keys {sorted(unknown)}", name="solver", value=sorted(unknown))
        name = solver if solver is not None else st.get("name")
        if not name:
            from .backends import available_solvers

            raise ConfigError(f"formulation {formulation.name!r} names no solver: give solver= (CLI "
                              f"--solver); installed: {available_solvers()}", name="solver", value=None)
        ws = st.get("warm_start", False) if warm_start is None else warm_start
        if not isinstance(ws, bool):
            raise ConfigError(f"[solver] warm_start must be true or false, got {ws!r}", name="warm_start", value=ws)
        self._settings = {**dict(st.get("settings", {})), **(settings or {})}
        if str(name) == "daqp":
            # DAQP leaves a bound violated by less than primal_tol (default 1e-6) inactive; the
            # certificate asks for 1e-9, so the law asks DAQP for it unless told otherwise
            self._settings.setdefault("primal_tol", PRIMAL_TOL)
        self._warm_start = ws
        self.solver_name = str(name)
        self.backend = self._new_backend(n_q)
        self.damper = parse_damper(formulation.tables.get("damper"))
        fb = formulation.tables.get("fallback", {})
        if not isinstance(fb, dict) or set(fb) - {"policy"}:
            raise ConfigError(f"[fallback] takes only policy = {list(POLICIES)}, got {fb!r}", name="fallback",
                              value=fb)
        self.policy = fallback if fallback is not None else fb.get("policy", "raise")
        if self.policy not in POLICIES:
            raise ConfigError(f"unknown fallback policy {self.policy!r}{did_you_mean(self.policy, POLICIES)}; known: "
                              f"{list(POLICIES)}",
                              name="fallback", value=self.policy)
        cert = formulation.tables.get("certificate", {})
        if not isinstance(cert, dict) or set(cert) - _CERT_KEYS:
            raise ConfigError(f"[certificate] takes only {sorted(_CERT_KEYS)}, got {cert!r}", name="certificate",
                              value=cert)
        self.stationarity_tol = _positive("certificate", "stationarity", cert.get("stationarity", 1e-8))
        self.events["relaxed_steps"] = 0
        self.meta = {"formulation": formulation.name, "nu": self.nu, "eta": self.eta, "solver": self.solver_name}

    def describe(self) -> dict[str, Any]:
        return {"backend": self.backend.describe(), "fallback": self.policy, "limits": self.limits.to_dict(),
                "certificate": {"stationarity": self.stationarity_tol},
                "damper": self.damper.to_dict() if self.damper is not None else None}

    def _limits_box(self, q: np.ndarray | None, qdot_prev: np.ndarray | None, build: Any
                    ) -> tuple[np.ndarray | None, np.ndarray | None, bool]:
        lb, ub, infeasible = self.box(q, qdot_prev)
        if not infeasible:
            return lb, ub, False
        self.events["infeasible_steps"] += 1
        if self.policy == "raise":
            i = int(np.argmax(lb - ub))  # type: ignore[operator]
            raise SolverError(f"limits in conflict: lb[{i}] = {lb[i]:.6g} > ub[{i}] = {ub[i]:.6g} "  # type: ignore[index]
                              "(infeasible box)", problem=build(lb, ub), solver=self.solver_name,
                              status="infeasible")
        self.events["relaxed_steps"] += 1
        lb, ub = self.limits.relaxed_box(q, qdot_prev, self.dt)  # type: ignore[arg-type]
        return lb, ub, True

    def _fail(self, status: str, problem: Any) -> None:
        self.events["solver_failures"] += 1
        if self.policy == "raise":
            raise SolverError(f"solver {self.solver_name!r} failed: {status}", problem=problem,
                              solver=self.solver_name, status=status)
        self.events["fallbacks"] += 1

    def _fallback_x(self, x4: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None) -> np.ndarray:
        x = x4.copy() if self.policy == "clip" else np.zeros(self.n_q)
        if lb is not None:
            x = np.minimum(np.maximum(x, lb), ub)  # type: ignore[arg-type]
        return x

    def _new_backend(self, n: int) -> Any:
        """A fresh backend workspace of the formulation's solver, for problems of size n."""
        return make_backend(self.solver_name, n, settings=self._settings, warm_start=self._warm_start)

    def _solve(self, backend: Any, problem: QPProblem, x4: np.ndarray, *, eq4: bool = True,
               box: tuple[np.ndarray | None, np.ndarray | None] | None = None,
               stationarity_tol: float | None = None) -> tuple[np.ndarray | None, StepCertificate | None, str, Any]:
        """Solve ``problem`` (in a deviation d from x4) and certify it. With ``box`` (the limits on x)
        the result is ``x = x4 + d`` projected into the box, certified there; without, the solution
        projected into the problem's own bounds. ``(result, certificate, status, solution)``, result
        None when the step failed."""
        sol = backend.solve(problem)
        status = sol.status
        if not (sol.success and sol.x is not None):
            return None, None, status, sol
        z = np.asarray(sol.x, dtype=float)
        raw_viol = problem.bound_violation(z)
        if box is not None:
            z = x4 + z
            if box[0] is not None:
                z = np.minimum(np.maximum(z, box[0]), box[1])  # type: ignore[arg-type]
        elif problem.lb is not None and problem.ub is not None:
            z = np.minimum(np.maximum(z, problem.lb), problem.ub)
        tol = self.stationarity_tol if stationarity_tol is None else stationarity_tol
        cert = certify(problem, z - x4 if box is not None else z, x4=x4, stationarity_tol=tol, eq4=eq4,
                       row_tol=max(PRIMAL_TOL, backend.tolerance))
        if not cert.ok:
            outside = f"; the solver's answer had a bound violation of {raw_viol:.3g}" if raw_viol > 0 else ""
            status = f"{status} (certificate failed: {cert.reason}{outside})"
            return None, cert, status, sol
        return z, cert, status, sol

    def _info(self, sol: Any, status: str, cert: StepCertificate, ok: bool, build_time: float,
              relaxed: bool) -> dict[str, Any]:
        return {
            "solver_status": status, "solver_success": float(sol.success) if sol is not None else 1.0,
            "solver_iterations": float(sol.iterations) if sol is not None and sol.iterations is not None else np.nan,
            "build_time": build_time, "setup_time": sol.setup_time if sol is not None else 0.0,
            "solve_time": sol.solve_time if sol is not None else 0.0, "bound_violation": cert.primal,
            "cert_stationarity": cert.stationarity, "cert_eq4_distance": cert.eq4_distance, "cert_ok": float(ok),
            "cert_row_violation": cert.row_violation,
            "fallback_used": float(not ok), "box_relaxed": float(relaxed),
        }

    def _damper_row(self, ks: KinematicState) -> tuple[np.ndarray, float] | None:
        return self.damper.row(ks) if self.damper is not None else None

    def __call__(self, ks: KinematicState, r_prime: np.ndarray, *, q: np.ndarray | None = None,
                 qdot_prev: np.ndarray | None = None) -> np.ndarray:
        t0 = time.perf_counter()
        self.check_inputs(ks, r_prime=r_prime, q=q, qdot_prev=qdot_prev)
        row = self._damper_row(ks)

        def build(lb: np.ndarray | None, ub: np.ndarray | None) -> WdcmmQP:
            step = build_wdcmm_step(ks.J, ks.xi, r_prime, nu=self.nu, eta=self.eta, Lambda=self.Lambda,
                                    lb=lb, ub=ub, meta=self.meta)
            if row is not None:
                step.problem.C = row[0][None, :]
                step.problem.lc = np.array([row[1] - row[0] @ step.x4])
                step.problem.uc = np.array([np.inf])
            return step

        return self._solve_step(build, q, qdot_prev, t0, eq4=(ks.J, ks.xi, r_prime))

    def eq4_certificate(self, eq4: tuple[np.ndarray, np.ndarray, np.ndarray], x: np.ndarray, lb: np.ndarray | None,
                        ub: np.ndarray | None, M: np.ndarray) -> Eq4Certificate:
        """:func:`~.eq4_certificate.check_eq4` of the step x for ``eq4 = (J, xi, r')``."""
        J, xi, rp = eq4
        return check_eq4(J, xi, rp, x, nu=self.nu, eta=self.eta, Lambda=self.Lambda, lb=lb, ub=ub, M=M)

    def _solve_step(self, build: Any, q: np.ndarray | None, qdot_prev: np.ndarray | None, t0: float, *,
                    eq4: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """The weighted step from ``build(lb, ub) -> WdcmmQP``: box, solve, certify, fallback, record.
        With ``eq4 = (J, xi, r')`` a solved step is also checked against eq. (4) itself
        (:mod:`.eq4_certificate`, when no damper row is active): a wrong answer is a failed step, an
        ill-conditioned or regularised one is taken but not certified."""
        lb, ub, relaxed = self._limits_box(q, qdot_prev, lambda a, b: build(a, b).problem)
        step = build(lb, ub)
        build_time = time.perf_counter() - t0
        x, cert, status, sol = self._solve(self.backend, step.problem, step.x4, box=(lb, ub))
        e4 = None
        if x is not None and eq4 is not None and not _row_active(step.problem, x - step.x4):
            e4 = self.eq4_certificate(eq4, x, lb, ub, step.M)
            if e4.outcome == "wrong":
                status = f"{status} (certificate failed: {e4.reason})"
                x = None
        ok = x is not None
        if x is None:
            self._fail(status, step.problem)
            x = self._fallback_x(step.x4, lb, ub)
        if not ok or cert is None:
            cert = certify(step.problem, x - step.x4, x4=step.x4, stationarity_tol=math.inf)
        self.last_info = self._info(sol, status, cert, ok, build_time, relaxed)
        self.last_info.update(eq4_info(e4 if ok else None))
        return x


def _row_active(problem: QPProblem, d: np.ndarray) -> bool:
    """Whether a constraint row (the damper's) is active at d (then the step is not eq. (4)'s box optimum)."""
    C = getattr(problem, "C", None)
    if C is None:
        return False
    v = C @ d
    return bool(np.any(v <= problem.lc + 1e-9 * (1.0 + np.abs(v))))


def eq4_info(e4: Eq4Certificate | None) -> dict[str, float]:
    """The per-step facts of an eq. (4) certificate (NaN where none was computed); ``cert_ok`` 0
    where it does not certify the step."""
    if e4 is None:
        return {"cert_sensitivity": math.nan, "cert_eq4_error": math.nan, "cert_ill_conditioned": 0.0,
                "cert_regularised": 0.0, "cert_regularised_distance": math.nan}
    out = e4.info()
    if not e4.certified:
        out["cert_ok"] = 0.0
    return out
