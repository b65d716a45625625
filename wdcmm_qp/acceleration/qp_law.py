"""The acceleration-level law as a QP, exact for every eta >= 0 and every J (acc_derivation.md eq. (A7)).

For any symmetric positive definite M the QP

    min_{q''} 1/2 (q'' - y)^T M (q'' - y)     over the box  lb <= q'' <= ub             (A7)

has the closed form y = eq. (A5) as its unconstrained minimizer. It is solved in the deviation
``d = q'' - y`` (so with no active bound d = 0 exactly), with eq. (4)'s floored metric M
(:func:`wdcmm_qp.qp.eq4.metric`): M-weighted, a constrained step gives up task acceleration
``J q''`` last, as eq. (4)'s QP gives up task velocity. The box (eq. (A8)) holds, per coordinate,

    max(-a_max, (-v_max - q') / dt)  <=  q''  <=  min(a_max, (v_max - q') / dt)      [rad/s^2]

so the velocity reached at the end of a step held at q'', ``q' + q'' dt``, keeps |.| <= v_max. The
box is never empty while |q'| <= v_max (q'' = 0 lies in it). As at the velocity level, the
solution is projected into the box and certified by the project (:mod:`wdcmm_qp.qp.step_certificate`),
never taken on the solver's word; the solver workspace, ``[solver]``, ``[fallback]`` and
``[certificate]`` are those of :class:`wdcmm_qp.qp.law.QPLaw`.

``form="textbook"`` hands the solver ``min 1/2 q''^T M q'' - (M y)^T q''`` instead (the same
minimizer, met only to about cond(M) eps): the form the solver benchmark stresses solvers with.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from ..acc_spec import check_formulation
from ..errors import ConfigError, SolverError
from ..formulation import Formulation
from ..infra.suggest import did_you_mean
from ..kinematics import KinematicState
from ..qp.eq4 import metric
from ..qp.law import QPLaw
from ..qp.problem import QPProblem
from ..qp.step_certificate import certify
from .law import wdcmm_acceleration

FORMS = ("deviation", "textbook")


def acceleration_box(qdot: np.ndarray, dt: float | None, *, acc_max: np.ndarray | None,
                     vel_max: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (A8): the box on q'' [rad/s^2] from ``|q''| <= acc_max`` and ``|q' + q'' dt| <= vel_max``.

    Args:
        qdot: the current velocity (2+n,) [rad/s]. dt: the step the acceleration is held [s].
        acc_max: (2+n,) [rad/s^2] or None. vel_max: (2+n,) [rad/s] (inf where none) or None.
    """
    nq = qdot.shape[0]
    lb, ub = np.full(nq, -np.inf), np.full(nq, np.inf)
    if acc_max is not None:
        lb, ub = -acc_max.copy(), acc_max.copy()
    if vel_max is not None:
        if dt is None:
            raise ConfigError("velocity limits on qdot + qddot dt need the step dt", name="dt", value=None)
        lb = np.maximum(lb, (-vel_max - qdot) / dt)
        ub = np.minimum(ub, (vel_max - qdot) / dt)
    return lb, ub


def build_acceleration_qp(J: np.ndarray, xi: np.ndarray, qdot: np.ndarray, a_task: np.ndarray, *, nu: float,
                          eta: float, Lambda: np.ndarray, kn: float, lb: np.ndarray | None = None,
                          ub: np.ndarray | None = None, form: str = "deviation") -> tuple[QPProblem, np.ndarray]:
    """(problem, y): the QP (A7) of one step and its closed form y (eq. (A5)) [rad/s^2].

    ``form="deviation"``: the variable is d = q'' - y, bounds ``lb - y``, ``ub - y``; ``"textbook"``:
    the variable is q'', ``f = -M y``, with y stored as ``reference``.
    """
    y = wdcmm_acceleration(J, xi, qdot, a_task, nu=nu, eta=eta, Lambda=Lambda, kn=kn)
    M = metric(J, eta=eta, Lambda=Lambda)
    meta = {"nu": nu, "eta": eta, "kn": kn, "form": form, "level": "acceleration"}
    if form == "textbook":
        return QPProblem(M, -(M @ y), lb, ub, reference=y, meta=meta), y
    return QPProblem(M, np.zeros_like(y), None if lb is None else lb - y, None if ub is None else ub - y,
                     reference=np.zeros_like(y), meta=meta), y


class AccelerationQPLaw(QPLaw):
    """Eq. (A7) with the limits of an ``acc_qp`` formulation (module docstring).

    Args:
        formulation: law ``acc_qp``.
        n_q: 2 + n.
        robot: the robot (unused by these limits).
        solver: the QP solver's name, as for :class:`~wdcmm_qp.qp.law.QPLaw`.
        settings: the solver's settings, as for :class:`~wdcmm_qp.qp.law.QPLaw`.
        warm_start: keep the solver workspace warm, as for :class:`~wdcmm_qp.qp.law.QPLaw`.
        fallback: what a failed step does, as for :class:`~wdcmm_qp.qp.law.QPLaw`.
        form: ``"deviation"`` (default) or ``"textbook"``: what the solver is handed.
    """

    def __init__(self, formulation: Formulation, n_q: int, *, robot: Any = None, solver: str | None = None,
                 settings: dict[str, Any] | None = None, warm_start: bool | None = None,
                 fallback: str | None = None, form: str = "deviation") -> None:
        if formulation.law != "acc_qp":
            raise ConfigError(f"law {formulation.law!r} is not the acceleration-level QP 'acc_qp'", name="law",
                              value=formulation.law)
        self.gains = check_formulation(formulation)
        super().__init__(formulation, n_q, robot=robot, solver=solver, settings=settings, warm_start=warm_start,
                         fallback=fallback)
        if form not in FORMS:
            raise ConfigError(f"unknown QP form {form!r}{did_you_mean(form, FORMS)}; known: {list(FORMS)}", name="form",
                              value=form)
        self.form = form
        ls = self.limits
        self.acc_max = ls.acc_max
        self.vel_max = None if ls.wheel_vmax is None and ls.joint_vmax is None else ls.velocity_box()[1]
        self.has_limits = ls.any
        self.stateful = False  # the box depends on the current velocity (a state), not on the last step
        self.meta["level"] = "acceleration"

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "law": "acc_qp", "gains": self.gains.to_dict(), "form": self.form}

    def __call__(self, ks: KinematicState, r_prime: np.ndarray, *, q: np.ndarray | None = None,
                 qdot_prev: np.ndarray | None = None) -> np.ndarray:
        raise ConfigError("an acceleration-level law resolves q-ddot: call accelerate(), or run it with "
                          "wdcmm_qp.simulate_acceleration", name="law", value="acc_qp")

    def box_at(self, qdot: np.ndarray, dt: float | None) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The box (A8) on q'' at velocity qdot, or (None, None) without limits."""
        if not self.has_limits:
            return None, None
        return acceleration_box(qdot, dt, acc_max=self.acc_max, vel_max=self.vel_max)

    def accelerate(self, ks: KinematicState, a_task: np.ndarray, *, qdot: np.ndarray,
                   dt: float | None = None) -> np.ndarray:
        t0 = time.perf_counter()
        lb, ub = self.box_at(qdot, dt)
        if lb is not None and np.any(lb > ub):  # only when |qdot| > v_max, excluded before the run
            i = int(np.argmax(lb - ub))  # type: ignore[operator]
            self.events["infeasible_steps"] += 1
            raise SolverError(f"acceleration box empty at coordinate {i}: lb = {lb[i]:.6g} > ub = {ub[i]:.6g} "  # type: ignore[index]
                              "rad/s^2 (the velocity is outside its limit by more than a_max dt)",
                              solver=self.solver_name, status="infeasible")
        kw: dict[str, Any] = {"nu": self.nu, "eta": self.eta, "Lambda": self.Lambda, "kn": self.gains.kn, "lb": lb,
                              "ub": ub}
        dev, y = build_acceleration_qp(ks.J, ks.xi, qdot, a_task, **kw)
        handed = dev if self.form == "deviation" else build_acceleration_qp(ks.J, ks.xi, qdot, a_task,
                                                                            form="textbook", **kw)[0]
        build_time = time.perf_counter() - t0
        if self.form == "deviation":
            x, cert, status, sol = self._solve(self.backend, dev, y, box=(lb, ub))
        else:
            x, cert, status, sol = self._solve_textbook(handed, dev, y, lb, ub)
        ok = x is not None
        if x is None:
            self._fail(status, handed)
            x = self._fallback_x(y, lb, ub)
        if not ok or cert is None:
            cert = certify(dev, x - y, x4=y, stationarity_tol=math.inf)
        self.last_info = self._info(sol, status, cert, ok, build_time, False)
        return x

    def _solve_textbook(self, handed: QPProblem, dev: QPProblem, y: np.ndarray, lb: np.ndarray | None,
                        ub: np.ndarray | None) -> tuple[np.ndarray | None, Any, str, Any]:
        """Solve the textbook form; project and certify the answer as a deviation from y."""
        sol = self.backend.solve(handed)
        if not (sol.success and sol.x is not None):
            return None, None, sol.status, sol
        x = np.asarray(sol.x, dtype=float)
        if lb is not None:
            x = np.minimum(np.maximum(x, lb), ub)  # type: ignore[arg-type]
        cert = certify(dev, x - y, x4=y, stationarity_tol=self.stationarity_tol)
        if not cert.ok:
            return None, cert, f"{sol.status} (certificate failed: {cert.reason})", sol
        return x, cert, sol.status, sol
