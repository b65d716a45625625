"""The whole task as one nonlinear program: multiple shooting over the exact discrete model.

Decision variables: the states ``X_k`` (k = 0..N; ``X_0`` fixed at the task's start) and the
controls ``U_k = qdot`` (k = 0..N-1) [rad/s], held over the control interval ``H = D / N`` [s]
(:mod:`.model`). Every interval is sampled at ``M`` points ``t_k + j H / M`` (j = 0..M-1, the run's
recording grid when ``H / M`` is its dt), each state there computed exactly from ``X_k, U_k``.

Objective, eq. (4)'s ingredients integrated over the task (divided by the duration D)::

    (1/D) [ sum_samples lambda_p^2 |r_d(t) - r(x(t))|^2 (H/M)  +  sum_k eta^2 |Lambda U_k|^2 H ]

the position error [m] weighted by the feedback gain lambda_p [1/s] (eq. (4)'s task term with the
feed-forward met) and the Lambda-weighted damping [rad/s]; plus a capacity-weighted regulariser::

    lambda_p^2 rho mean_{k, i} (U_{k,i} / limit_i)^2        (rho [m^2]; mean over intervals and coordinates)

(rho = 1e-6 m^2 weighs a control at its limit like a 1 mm error; a coordinate without a velocity
limit is weighted 1 s/rad). Its effect on the tracking is small (about 3 % of a 1e-5 m error on the
paper's tasks), but it is what fixes the redundant directions the tracking does not: with eta = 0 the
problem is otherwise flat there. Where eta Lambda is not zero it is left out by default
(:func:`wdcmm_qp.planning.plan`, ``regularisation = "auto"``): the damping fixes those directions
already, and the regulariser, which then outweighs the arm's damping, only moves the optimum away
from the warm start along a valley of tiny curvature that ipopt creeps through (Scheme 2's circle:
248 iterations with it, 85 without; 8 with the adaptive barrier).
Constraints::

    X_{k+1} = step(X_k, U_k, H)                     continuity (exact unicycle)
    lb <= U_k <= ub                                  velocity limits [rad/s] (variable bounds)
    lower <= theta(X_k) <= upper                     joint position limits [rad], k >= 1 (theta is
                                                     linear in t over an interval: nodes suffice)
    |U_k - U_{k-1}| <= a_max dt                      acceleration limits, dt the run's step (the held
                                                     control jumps within one recorded step); U_{-1} = 0
                                                     when the formulation starts at rest
    w_arm(x(t)) >= floor w_arm(X_0)                  manipulability floor at every sample

Built once (:func:`build_problem`), solved by :func:`solve_problem` (ipopt through CasADi nlpsol).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ConfigError
from ..qp.limits import LimitSet
from .defaults import COMPILE_MODES, IPOPT_OPTIONS
from .model import DiscreteModel

#: ipopt return statuses accepted as a plan (anything else is a PlanError).
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass
class PlanProblem:
    """The NLP of one task (module docstring), ready to solve.

    Attributes:
        solver: the CasADi nlpsol object (ipopt).
        n_intervals: N. samples: M. control_dt: H [s]. nx, nu: state and control sizes.
        x0: (nx,) the fixed start. r_d: (3, N M + 1) desired positions at the samples [m].
        lbx, ubx, lbg, ubg: variable and constraint bounds. w0_arm: w_arm at the start.
        floor: the manipulability floor (fraction of w_arm(0)). meta: the problem's settings (JSON-ready).
    """

    solver: Any
    n_intervals: int
    samples: int
    control_dt: float
    nx: int
    nu: int
    x0: np.ndarray
    r_d: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    w0_arm: float
    floor: float
    meta: dict[str, Any] = field(default_factory=dict)

    def pack(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The NLP's variable vector from states (nx, N+1) and controls (nu, N)."""
        return np.r_[X.ravel(order="F"), U.ravel(order="F")]

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States (nx, N+1) and controls (nu, N) from the NLP's variable vector."""
        nX = self.nx * (self.n_intervals + 1)
        return (w[:nX].reshape((self.nx, -1), order="F"), w[nX:].reshape((self.nu, -1), order="F"))


@dataclass
class PlanSolution:
    """What ipopt returned for a :class:`PlanProblem`.

    Attributes:
        X: (nx, N+1) states. U: (nu, N) controls [rad/s]. objective: the NLP's objective value.
        status: ipopt's return status. success: status in :data:`CONVERGED`. iterations: ipopt's count.
        solve_time: wall time of the solve [s]. solve_cpu: its CPU time (this process: user + system) [s].
    """

    X: np.ndarray
    U: np.ndarray
    objective: float
    status: str
    success: bool
    iterations: int
    solve_time: float
    solve_cpu: float = 0.0


def capacity_weights(limits: LimitSet, nu: int) -> np.ndarray:
    """(nu,) 1 / velocity limit per coordinate [s/rad] (1 s/rad where a coordinate has none)."""
    ub = limits.velocity_box()[1][:nu]
    return np.where(np.isfinite(ub), 1.0 / np.where(np.isfinite(ub), ub, 1.0), 1.0)


def interval_function(model: DiscreteModel, M: int, H: float) -> ca.Function:
    """(X_k, U_k, r_d of the interval's M samples) -> (X_{k+1}, sum of squared errors [m^2], w_arm at the samples)."""
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    rd = ca.SX.sym("rd", 3 * M)
    err = ca.SX(0)
    wa = []
    for j in range(M):
        xj = x if j == 0 else model.step(x, u, j * H / M)
        err += ca.sumsqr(model.position(xj) - rd[3 * j:3 * j + 3])
        wa.append(model.w_arm(xj))
    return ca.Function("plan_interval", [x, u, rd], [model.step(x, u, H), err, ca.vertcat(*wa)])


def build_problem(model: DiscreteModel, x0: np.ndarray, r_d: np.ndarray, limits: LimitSet, *,
                  duration: float, control_dt: float, samples: int, dt: float, lambda_p: float, eta: float,
                  Lambda: np.ndarray, floor: float, ipopt_options: dict[str, Any] | None = None,
                  compiled: str = "none", regularisation: float = 0.0) -> PlanProblem:
    """Build the NLP of the module docstring.

    Args:
        model: the robot's :class:`~.model.DiscreteModel`.
        x0: (nx,) start [m, rad]. r_d: (3, N M + 1) desired positions at the samples [m].
        limits: the formulation's limits. duration: D [s]. control_dt: H [s], D / N.
        samples: M per interval. dt: the run's step [s] (the acceleration bound's step).
        lambda_p: tracking weight [1/s]. eta, Lambda: damping of eq. (4). floor: w_arm floor [-].
        ipopt_options: ipopt options over :data:`~.defaults.IPOPT_OPTIONS` (the adaptive barrier, ``tol``
            1e-8, constraint violation 1e-9 [m, rad] also at an acceptable point, ``max_iter`` 1000, bounds
            neither relaxed nor left, quiet).
        compiled: what runs as generated C, compiled once and cached (:mod:`.compiled`; needs cc; the same
            problem either way): ``"intervals"`` the interval function and its derivatives (a library per
            robot, control interval and samples), ``"nlp"`` every function of the whole problem (a library
            per problem, minutes to build), ``"none"`` nothing (CasADi's graph).
        regularisation: rho [m^2] of the capacity-weighted regulariser (module docstring; 0: none).
    """
    if compiled not in COMPILE_MODES:
        raise ConfigError(f"compiled must be one of {list(COMPILE_MODES)}, got {compiled!r}", name="compiled",
                          value=compiled)
    N = int(round(duration / control_dt))
    M = int(samples)
    nx, nu = model.nx, model.nu
    n = model.n
    if r_d.shape != (3, N * M + 1):
        raise ConfigError(f"r_d must have shape (3, {N * M + 1}), got {r_d.shape}", name="r_d", value=r_d.shape)
    F1 = interval_function(model, M, control_dt)
    build: dict[str, Any] = {"compiled": False}
    if compiled == "intervals":
        from .compiled import compiled_intervals

        F1, build = compiled_intervals(F1)
    F = F1.map(N)
    X = ca.MX.sym("X", nx, N + 1)
    U = ca.MX.sym("U", nu, N)
    RD = ca.DM(r_d[:, :N * M].reshape((3 * M, N), order="F"))
    Xn, err, wa = F(X[:, :N], U, RD)
    w0 = float(model.w_arm(x0))
    err_end = ca.sumsqr(model.position(X[:, N]) - ca.DM(r_d[:, -1]))
    lam2 = ca.DM(np.asarray(Lambda, dtype=float) ** 2)
    damping = ca.sum2(ca.mtimes(lam2.T, U ** 2))
    J = (lambda_p ** 2 * (ca.sum2(err) + err_end) * control_dt / M + eta ** 2 * damping * control_dt) / duration
    if regularisation > 0:
        weighted = ca.mtimes(ca.diag(ca.DM(capacity_weights(limits, nu))), U)
        J += lambda_p ** 2 * regularisation * ca.sumsqr(weighted) / (N * nu)
    g = [ca.vec(X[:, 1:] - Xn)]
    lbg = [np.zeros(nx * N)]
    ubg = [np.zeros(nx * N)]
    wa_all = ca.vertcat(ca.vec(wa), model.w_arm(X[:, N]))
    g.append(wa_all - floor * w0)
    lbg.append(np.zeros(N * M + 1))
    ubg.append(np.full(N * M + 1, np.inf))
    if limits.acc_max is not None:
        step = np.tile(limits.acc_max * dt, N)
        dU = ca.vec(U[:, 1:] - U[:, :-1])
        lo, hi = -step[nu:], step[nu:]
        if limits.initial_velocity == "zero":
            dU = ca.vertcat(U[:, 0], dU)
            lo, hi = -step, step
        g.append(dU)
        lbg.append(lo)
        ubg.append(hi)
    vlb, vub = limits.velocity_box()
    xlb = np.full((nx, N + 1), -np.inf)
    xub = np.full((nx, N + 1), np.inf)
    xlb[:, 0] = xub[:, 0] = x0
    if limits.pos_gain is not None:  # the window itself [rad]; the gain is the per-step law's, not needed here
        xlb[3:3 + n, 1:] = np.asarray(limits.pos_lower)[:, None]
        xub[3:3 + n, 1:] = np.asarray(limits.pos_upper)[:, None]
    lbx = np.r_[xlb.ravel(order="F"), np.tile(vlb, N)]
    ubx = np.r_[xub.ravel(order="F"), np.tile(vub, N)]
    ipopt: dict[str, Any] = dict(IPOPT_OPTIONS)
    ipopt.update(ipopt_options or {})
    opts: dict[str, Any] = {"print_time": False, "ipopt": ipopt}
    nlp: dict[str, Any] = {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "f": J, "g": ca.vertcat(*g)}
    if compiled == "nlp":
        from .compiled import compiled_solver

        solver, build = compiled_solver("wdcmm_plan", nlp, opts)
    else:
        solver = ca.nlpsol("wdcmm_plan", "ipopt", nlp, opts)
    meta = {"n_intervals": N, "samples_per_interval": M, "control_dt_s": control_dt, "floor": floor,
            "lambda_p": lambda_p, "eta": eta, "Lambda": [float(v) for v in Lambda], "w_arm_0": w0,
            "acceleration_step_s": dt if limits.acc_max is not None else None, "regularisation_m2": regularisation,
            "ipopt": opts["ipopt"],
            "build": {**build, "mode": compiled}}
    return PlanProblem(solver, N, M, control_dt, nx, nu, np.asarray(x0, dtype=float), r_d, lbx, ubx,
                       np.concatenate(lbg), np.concatenate(ubg), w0, floor, meta)


def solve_problem(problem: PlanProblem, X_guess: np.ndarray, U_guess: np.ndarray) -> PlanSolution:
    """Solve ``problem`` with ipopt from the guess (states (nx, N+1), controls (nu, N), clipped into the bounds)."""
    w0 = np.clip(problem.pack(X_guess, U_guess), problem.lbx, problem.ubx)
    t0, c0 = time.perf_counter(), time.process_time()
    sol = problem.solver(x0=w0, lbx=problem.lbx, ubx=problem.ubx, lbg=problem.lbg, ubg=problem.ubg)
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    stats = problem.solver.stats()
    status = str(stats.get("return_status", "unknown"))
    X, U = problem.unpack(np.asarray(sol["x"]).ravel())
    return PlanSolution(X, U, float(sol["f"]), status, status in CONVERGED, int(stats.get("iter_count", -1)),
                        elapsed, cpu)
