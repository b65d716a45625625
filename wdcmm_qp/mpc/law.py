"""The predictive WDCMM law (``law = "mpc"``): a receding-horizon QP over the exact discrete model,
one real-time iteration (or a few SQP iterations) a replan, its controls held between replans.

At each replan time ``t_0`` (every ``replan_period``), with the measured state ``p`` as node 0:

1. the previous plan is shifted by the intervals applied since (its last control repeated, its
   tail states propagated with the exact model): the linearisation point;
2. the horizon kernel (:mod:`.data`) linearises the prediction there and :mod:`.qp` assembles the
   structured QP (formulations/mpc_derivation.md), solved by the configured solver (:mod:`.solver`);
3. a certified step is added to the plan (its controls clipped into the box, which moves them by at
   most the certificate's box tolerance); SQP iterations repeat 2-3 while the largest control step
   exceeds ``sqp_tolerance``, at most ``sqp_iterations`` times (``start_iterations`` at the first
   replan, from rest).

The plan's controls are then applied as a zero-order hold, each for one ``control_interval``.
A replan whose first QP is not certified keeps the shifted previous plan (its next controls);
when there is none (the first replan) or the previous replan was itself such a fallback, the
per-step QP of eq. (4) under the same box is used at every step until the next replan. Both are
counted (``events``). Wall times are recorded and reported, never used to decide.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..formulation import Formulation
from ..kinematics import Kinematics
from ..mpc_spec import MpcSpec, check_formulation
from ..qp.limits import parse_limits
from ..robot import Robot
from .data import HorizonKernel
from .qp import StructuredQP
from .solver import make_solver

#: SQP iterations of the first replan (from rest, far from the solution).
START_ITERATIONS = 20
#: A time within this fraction of an interval of a grid point is on it.
GRID_RTOL = 1e-9


class PredictiveLaw:
    """The law of a ``law = "mpc"`` formulation (module docstring).

    Args:
        formulation: the formulation (its ``[parameters]``, ``[mpc]``, ``[limits]``).
        robot: the robot.
        kinematics: reuse a built :class:`Kinematics` of ``robot``.
        solver_settings: extra settings of the QP solver.
        cache: the kernel cache directory.

    Raises:
        ConfigError: a bad table (before anything is built).
    """

    time_scaled = False
    stateful = False  # its state is the plan, run by wdcmm_qp.mpc.simulation (rk4 only)
    sampled = True

    def __init__(self, formulation: Formulation, robot: Robot, *, kinematics: Kinematics | None = None,
                 solver_settings: dict[str, Any] | None = None, cache: str | None = None) -> None:
        if formulation.law != "mpc":
            raise ConfigError(f"formulation {formulation.name!r} has law {formulation.law!r}, not 'mpc'", name="law",
                              value=formulation.law)
        self.formulation = formulation
        self.spec: MpcSpec = check_formulation(formulation)
        self.robot = robot
        n = robot.n_arm
        self.nx, self.nu = 3 + n, 2 + n
        self.limits = parse_limits(formulation.tables["limits"], n, robot=robot)
        self.lb, self.ub = self.limits.velocity_box()
        self.kin = kinematics if kinematics is not None else Kinematics(robot)
        sp = self.spec
        self.hs = np.array(sp.intervals())  # the N intervals [s]
        self.N = self.hs.size
        self.S = np.r_[0.0, np.cumsum(self.hs)]  # node times from the replan [s]
        self.h_nodes = np.r_[self.hs, self.hs[-1]]  # the kernel's per-node interval (last: unused)
        weight = max(formulation.eta, sp.eta_floor) * formulation.Lambda_diag(robot.n_q)
        self.damping = weight
        self.kernel = HorizonKernel(robot, self.N, kinematics=self.kin, cache=cache)
        self.qp = StructuredQP(self.nx, self.nu, self.N, h=self.hs, tracking=sp.tracking, damping=weight,
                               regularization=sp.regularization, floor=sp.floor > 0)
        self.solver = make_solver(sp.solver, max_iter=sp.max_iter, settings=solver_settings)
        self._per_step: Any = None
        self.reference: Any = None
        self.last_info: dict[str, Any] = {}
        self.replan_s: list[float] = []
        self.reset()

    # -- run state -------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the plan, w_arm(0) and the counts (a new run)."""
        self.X = np.zeros((self.nx, self.N + 1))
        self.U = np.zeros((self.nu, self.N + 1))
        self.t_plan: float | None = None
        self._ref_cache: dict[int, np.ndarray] = {}
        self.mode = "none"  # "plan", "stale" (previous plan kept), "qp" (per-step QP)
        self.w_min = 0.0
        self.replan_s = []
        self.events: dict[str, Any] = {"replans": 0, "sqp_iterations": 0, "qp_iterations": 0, "fallback_plan": 0,
                                       "fallback_qp": 0, "qp_steps": 0, "max_eq_residual": 0.0,
                                       "max_box_step_violation": 0.0}

    def start(self, reference: Any, p0: np.ndarray) -> None:
        """Begin a run: ``reference(t) -> (r_d [m], v_d [m/s])`` (an anchored
        :class:`~wdcmm_qp.trajectories.Reference`) and the initial state p0; fixes the floor
        ``w_min = floor (1 + floor_margin) w_arm(p0)``."""
        self.reset()
        self.reference = reference
        p0 = np.asarray(p0, dtype=float)
        self.X[:] = p0[:, None]
        sp = self.spec
        self.w_min = sp.floor * (1 + sp.floor_margin) * self.kin.evaluate(p0).w_arm if sp.floor > 0 else -math.inf

    def __call__(self, *args: Any, **kwargs: Any) -> np.ndarray:
        raise ConfigError("the predictive law plans over time: run it with wdcmm_qp.simulate or "
                          "wdcmm_qp.PredictiveController.step(t, p, q)", name="law", value="mpc")

    # -- one step --------------------------------------------------------------------------
    def command(self, t: float, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The velocity ``qdot`` [rad/s] to hold from time t [s] at state p (replanning when due)."""
        if self.reference is None:
            raise ConfigError("call start(reference, p0) before the first command", name="reference", value=None)
        info: dict[str, Any] = {"replanned": 0.0}
        if self.t_plan is None or t >= self.t_plan + self.spec.replan_period * (1 - GRID_RTOL):
            info.update(self._replan(t, p))
        if self.mode == "qp":
            u = self._per_step_command(t, p, q)
        else:
            k = self._interval(t - self.t_plan)  # type: ignore[operator]
            u = self.U[:, k].copy()
        u = np.minimum(np.maximum(u, self.lb), self.ub)
        info["fallback"] = {"plan": 0.0, "stale": 1.0, "qp": 2.0}[self.mode]
        self.last_info = info
        return u

    def _interval(self, s: float) -> int:
        """The plan's interval that holds the time s [s] after its replan (the last one past the end)."""
        k = int(np.searchsorted(self.S, s * (1 + GRID_RTOL) + GRID_RTOL * self.hs[0], side="right")) - 1
        return min(max(k, 0), self.N - 1)

    def _shift(self, t: float, p: np.ndarray) -> None:
        """The previous plan moved to start at t (module docstring, 1.): each new node's state is the
        old plan's, propagated exactly from the old node before it with the old control; each new
        control is the old one active at the new interval's start."""
        if self.t_plan is not None and self.mode != "qp":
            new = (t - self.t_plan) + self.S  # the new node times on the old plan's clock [s]
            idx = np.searchsorted(self.S, new * (1 + GRID_RTOL) + GRID_RTOL * self.hs[0], side="right") - 1
            idx = np.where(new >= self.S[-1], self.N, np.clip(idx, 0, self.N - 1))  # past the end: from the last node
            src = np.minimum(idx, self.N - 1)
            self.X[:] = self.kernel.steps(self.X[:, idx], self.U[:, src], new - self.S[idx])
            self.U[:] = self.U[:, src]
        elif self.mode == "qp":  # restart from the current state at rest
            self.X[:] = np.asarray(p)[:, None]
            self.U[:] = 0.0
        self.X[:, 0] = p
        self.U[:, self.N] = self.U[:, self.N - 1]

    def _replan(self, t: float, p: np.ndarray) -> dict[str, Any]:
        t0 = time.perf_counter()
        sp, ev = self.spec, self.events
        first = self.t_plan is None or self.mode == "qp"
        self._shift(t, p)
        self.t_plan = t
        ev["replans"] += 1
        r_d = self._references(t)
        cap = START_ITERATIONS if first else sp.sqp_iterations
        iters = qp_iters = 0
        ok = False
        step = math.inf
        for _ in range(cap):
            data = self.qp.assemble(self.kernel(self.X, self.U, self.h_nodes, self.formulation.nu), self.X, self.U, r_d,
                                    (self.lb, self.ub), self.w_min)
            sol = self.solver.solve(data)
            qp_iters += sol.iterations
            if not sol.certified:
                break
            iters += 1
            ok = True
            ev["max_eq_residual"] = max(ev["max_eq_residual"], sol.eq)
            ev["max_box_step_violation"] = max(ev["max_box_step_violation"], sol.box)
            du = sol.d[self.qp.u_cols].T  # (nu, N)
            self.U[:, :self.N] = np.minimum(np.maximum(self.U[:, :self.N] + du, self.lb[:, None]), self.ub[:, None])
            self.X[:, 1:] += sol.d[self.qp.x_cols].T
            self.U[:, self.N] = self.U[:, self.N - 1]
            step = float(np.max(np.abs(du)))
            if step <= sp.sqp_tolerance:
                break
        ev["sqp_iterations"] += iters
        ev["qp_iterations"] += qp_iters
        if ok:
            self.mode = "plan"
        elif self.mode == "plan":
            self.mode = "stale"
            ev["fallback_plan"] += 1
        else:
            self.mode = "qp"
            ev["fallback_qp"] += 1
        wall = time.perf_counter() - t0
        self.replan_s.append(wall)
        return {"replanned": 1.0, "sqp_iterations": float(iters), "qp_iterations": float(qp_iters),
                "certified": float(ok), "sqp_step": step, "replan_s": wall}

    def _references(self, t: float) -> np.ndarray:
        """r_d at the nodes t + s_1 .. t + s_N, (3, N) [m]. The node times of successive replans
        repeat (they lie on the grid of the intervals), so each is evaluated once, the first time
        it is a node, and kept under its time rounded to 1 us until the plan has passed it."""
        times = t + self.S[1:]
        keys = [round(tk * 1e6) for tk in times]
        cache = self._ref_cache
        for key, tk in zip(keys, times, strict=True):
            if key not in cache:
                cache[key] = self.reference(float(tk))[0]
        if len(cache) > 4 * self.N:
            lo = round(t * 1e6)
            for key in [k for k in cache if k < lo]:
                del cache[key]
        return np.array([cache[key] for key in keys]).T

    def _per_step_command(self, t: float, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Eq. (4) as the per-step QP under the same box, at state p (the fallback)."""
        if self._per_step is None:
            from ..qp import make_qp_law

            f = self.formulation
            form = Formulation(f"{f.name} (per-step fallback)", law="qp", nu=f.nu, eta=f.eta, lambda_p=f.lambda_p,
                               Lambda=f.Lambda, tables={"solver": {"name": "daqp"}, "limits": f.tables["limits"]})
            self._per_step = make_qp_law(form, self.robot.n_q, robot=self.robot)
        ks = self.kin.evaluate(p)
        r_d, v_d = self.reference(t)
        self.events["qp_steps"] += 1
        return np.asarray(self._per_step(ks, v_d + self.formulation.lambda_p * (r_d - ks.position), q=q,
                                         qdot_prev=None), dtype=float)

    def summary(self) -> dict[str, Any]:
        """The run's counts and replan wall times [ms] (median, p99, max)."""
        ev = dict(self.events)
        if self.replan_s:
            ms = np.array(self.replan_s) * 1e3
            ev.update(replan_ms_median=float(np.median(ms)), replan_ms_p99=float(np.percentile(ms, 99)),
                      replan_ms_max=float(ms.max()))
        return ev

    def describe(self) -> dict[str, Any]:
        return {"law": "mpc", "mpc": self.spec.to_dict(), "solver": self.solver.name,
                "damping_weights": self.damping.tolist(), "w_min": self.w_min,
                "kernel": {"compiled": self.kernel.kernel.compiled, "cached": self.kernel.kernel.cached,
                           "build_s": self.kernel.kernel.build_s}}
