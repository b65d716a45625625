"""Tracking-first and time-scaled QP laws: the stages of :mod:`.priority` solved in turn, each
certified (``[qp] objective = "tracking_first"`` or ``"time_scaled"``; derivation in
``formulations/qp_derivation.md``).

* :class:`TrackingFirstLaw`: stage 1 gives the best task velocity the limits (and the damper) allow,
  stage 2 the eq. (4) objective among the velocities that keep it, or with ``[qp]
  tracking_tolerance = kappa`` among those that track at most (1 + kappa) times worse
  (:func:`tracking_tolerance`). No bound active: eq. (4) itself.
  Where stage 2 fails (a degenerate working set: as many active constraints as unknowns) stage 1's
  certified point is integrated and a ``secondary_failures`` event counted.
* :class:`TimeScaledLaw`: the progress rate sigma = d tau / dt along the trajectory's geometric path
  (tau, the nominal time, is a state the simulator integrates) is a decision variable in [0, 1]:
  the largest sigma whose path tracking the limits allow, then the WDCMM stage at that sigma. The
  end-effector stays on the path and lags instead of leaving it. If not even sigma = 0 is feasible
  (the position feedback alone breaks a limit) the step falls back to tracking first at sigma = 0
  and counts a ``path_left_steps`` event.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..kinematics import KinematicState
from ..resolution import damped_term, null_space_term, wdcmm_velocity
from .eq4 import metric
from .law import QPLaw
from .priority import STAGE1_STATIONARITY, feasible, progress_stage, tracking_stage, wdcmm_stage
from .step_certificate import StepCertificate, certify


def tracking_tolerance(formulation: Any) -> float:
    """The formulation's ``[qp] tracking_tolerance`` kappa [-] (default 0: strict priority).

    Raises:
        ConfigError: not a finite number >= 0 (another objective than ``"tracking_first"`` is
            refused by :func:`~wdcmm_qp.qp.qp_objective`).
    """
    table = formulation.tables.get("qp", {})
    if "tracking_tolerance" not in table:
        return 0.0
    v = table["tracking_tolerance"]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
        raise ConfigError(f"[qp] tracking_tolerance must be a finite number >= 0, got {v!r}",
                          name="qp.tracking_tolerance", value=v)
    return float(v)


class TrackingFirstLaw(QPLaw):
    """Tracking has priority over damping and manipulability: strict, or within the tracking
    tolerance (module docstring)."""

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        from .backends import require

        require(self.solver_name, constraints=True, semidefinite=False)
        self.backend_stage2 = self._new_backend(self.n_q)
        self.events.update(path_left_steps=0, secondary_failures=0)
        self.tracking_tolerance = tracking_tolerance(self.formulation)

    def _resolve(self, ks: KinematicState, x4: np.ndarray, M: np.ndarray, lb: np.ndarray | None,
                 ub: np.ndarray | None, row: Any) -> tuple[np.ndarray | None, StepCertificate | None, str, Any]:
        """Stages 1 and 2 for eq. (4)'s x4; ``(x, certificate, status, solution)``."""
        if feasible(x4, lb, ub, row):  # every stage's solution is d = 0
            return x4, certify(wdcmm_stage(ks.J, M, x4, lb, ub, row, np.zeros(3)), np.zeros_like(x4), x4=x4,
                               stationarity_tol=self.stationarity_tol), "closed form feasible", None
        p1 = tracking_stage(ks.J, x4, lb, ub, row, meta=self.meta)
        x1, c1, status, sol = self._solve(self.backend, p1, x4, eq4=False, box=(lb, ub),
                                          stationarity_tol=max(self.stationarity_tol, STAGE1_STATIONARITY))
        if x1 is None:
            return None, c1, f"tracking stage: {status}", sol
        p2 = wdcmm_stage(ks.J, M, x4, lb, ub, row, ks.J @ (x1 - x4), tolerance=self.tracking_tolerance,
                         meta=self.meta)
        x, c2, status2, sol2 = self._solve(self.backend_stage2, p2, x4, box=(lb, ub), eq4=False)
        if x is None:
            # stage 1's point keeps the best tracking and every limit (certified): integrate it,
            # without the secondary objective this step
            self.events["secondary_failures"] += 1
            return x1, c1, f"tracking stage only (WDCMM stage: {status2})", sol
        return x, _worst(c1, c2), status2, sol2  # type: ignore[arg-type]  # c2 is set when x is

    def __call__(self, ks: KinematicState, r_prime: np.ndarray, *, q: np.ndarray | None = None,
                 qdot_prev: np.ndarray | None = None) -> np.ndarray:
        t0 = time.perf_counter()
        self.check_inputs(ks, r_prime=r_prime, q=q, qdot_prev=qdot_prev)
        x4 = wdcmm_velocity(ks.J, ks.xi, r_prime, nu=self.nu, eta=self.eta, Lambda=self.Lambda)
        M = metric(ks.J, eta=self.eta, Lambda=self.Lambda)
        row = self._damper_row(ks)
        lb, ub, relaxed = self._limits_box(q, qdot_prev, lambda a, b: tracking_stage(ks.J, x4, a, b, row))
        x, cert, status, sol = self._resolve(ks, x4, M, lb, ub, row)
        x = self._finish(x, cert, status, sol, x4, M, lb, ub, row, time.perf_counter() - t0, relaxed, ks)
        self.last_info["tracking_loss"] = float(np.linalg.norm(ks.J @ (x - x4)))
        return x

    def _finish(self, x: np.ndarray | None, cert: StepCertificate | None, status: str, sol: Any, x4: np.ndarray,
                M: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None, row: Any, build_time: float,
                relaxed: bool, ks: KinematicState) -> np.ndarray:
        ok = x is not None
        if x is None:
            self._fail(status, tracking_stage(ks.J, x4, lb, ub, row, meta=self.meta))
            x = self._fallback_x(x4, lb, ub)
        if not ok or cert is None:
            cert = certify(wdcmm_stage(ks.J, M, x4, lb, ub, row, ks.J @ (x - x4)), x - x4, x4=x4,
                           stationarity_tol=math.inf, eq4=False)
        self.last_info = self._info(sol, status, cert, ok, build_time, relaxed)
        return x


class TimeScaledLaw(TrackingFirstLaw):
    """Path-preserving time scaling (module docstring). The simulator calls :meth:`step`."""

    time_scaled = True

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.backend_progress = self._new_backend(self.n_q + 1)

    def __call__(self, ks: KinematicState, r_prime: np.ndarray, *, q: np.ndarray | None = None,
                 qdot_prev: np.ndarray | None = None) -> np.ndarray:
        raise ConfigError(f"formulation {self.formulation.name!r} is time-scaled: it needs the trajectory's "
                          "geometric path (simulate it with a trajectory that has one)", name="objective",
                          value="time_scaled")

    def step(self, ks: KinematicState, tangent: np.ndarray, feedback: np.ndarray, *, q: np.ndarray | None = None,
             qdot_prev: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """One control step: ``(qdot [rad/s], sigma [-])``.

        Args:
            tangent: the path's tangent at the current progress, d r_d / d tau [m/s].
            feedback: ``lambda_p (r_d(tau) - g(p))`` [m/s].
        """
        t0 = time.perf_counter()
        self.check_inputs(ks, tangent=tangent, feedback=feedback, q=q, qdot_prev=qdot_prev)
        J = ks.J
        p = damped_term(J, tangent, eta=self.eta, Lambda=self.Lambda)
        q0 = damped_term(J, feedback, eta=self.eta, Lambda=self.Lambda) + self.nu * null_space_term(J, ks.xi)
        x4_nominal = p + q0
        M = metric(J, eta=self.eta, Lambda=self.Lambda)
        row = self._damper_row(ks)
        lb, ub, relaxed = self._limits_box(q, qdot_prev, lambda a, b: tracking_stage(J, x4_nominal, a, b, row))
        sigma = 1.0
        if feasible(x4_nominal, lb, ub, row):
            x, cert, status, sol = self._resolve(ks, x4_nominal, M, lb, ub, row)
        else:
            prob = progress_stage(J, M, x4_nominal, p, lb, ub, row, meta=self.meta)
            z, c0, status, sol = self._solve(self.backend_progress, prob, x4_nominal, eq4=False)
            if z is None:  # not even sigma = 0 keeps the path inside the limits
                self.events["path_left_steps"] += 1
                sigma = 0.0
                x, cert, status, sol = self._resolve(ks, q0, M, lb, ub, row)
            else:
                sigma = float(min(1.0, max(0.0, 1.0 - z[-1])))
                x4 = sigma * p + q0
                xp = x4_nominal + z[:-1]  # on the path at rate sigma, inside the limits (certified)
                if lb is not None:
                    xp = np.minimum(np.maximum(xp, lb), ub)  # type: ignore[arg-type]
                p2 = wdcmm_stage(J, M, x4, lb, ub, row, J @ (xp - x4), meta=self.meta)
                x, c2, status2, sol2 = self._solve(self.backend_stage2, p2, x4, box=(lb, ub), eq4=False)
                if x is None:
                    self.events["secondary_failures"] += 1
                    x, cert, status = xp, c0, f"progress stage only (WDCMM stage: {status2})"
                else:
                    cert, status, sol = _worst(c0, c2), status2, sol2  # type: ignore[arg-type]
        x4 = sigma * p + q0
        x = self._finish(x, cert, status, sol, x4, M, lb, ub, row, time.perf_counter() - t0, relaxed, ks)
        self.last_info.update(progress_rate=sigma, tracking_loss=float(np.linalg.norm(J @ (x - x4))))
        return x, sigma


def _worst(a: StepCertificate | None, b: StepCertificate) -> StepCertificate:
    if a is None:
        return b
    return StepCertificate(max(a.primal, b.primal), max(a.stationarity, b.stationarity), b.eq4_distance,
                           a.ok and b.ok, "; ".join(r for r in (a.reason, b.reason) if r),
                           max(a.row_violation, b.row_violation))
