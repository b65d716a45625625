"""The offline planner: the whole task as one trajectory optimisation, then re-simulated as a run.

:func:`plan` builds the NLP of :mod:`.nlp` for a task under a formulation's limits, warm-starts
it from the formulation's own per-step run, solves it with ipopt, and replays the controls through
:func:`wdcmm_qp.simulate` at the run's step (:class:`.replay.ControlReplay`, a zero-order hold).
The returned run is an ordinary :class:`~wdcmm_qp.result.SimulationResult`: its error, its
manipulability and its bound violations are the project's measurements of what was integrated,
not the solver's; ``params["plan"]`` and the events hold the solve (status, iterations, time).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..config import RunConfig, make_run_config
from ..errors import ConfigError, PlanError, SimulationError
from ..formulation import ACCELERATION_LAWS, Formulation
from ..qp.limits import parse_limits
from ..result import SimulationResult
from ..robot import Robot
from ..trajectories import Trajectory
from .defaults import COMPILE_MODES, CONTROL_DT, FLOOR, REGULARISATION, WARM_STARTS
from .model import discrete_model
from .nlp import build_problem, solve_problem
from .replay import ControlReplay


def check_control_dt(control_dt: Any, duration: float, dt: float) -> tuple[int, int]:
    """(N intervals, M samples each) for a control interval H [s] on a task of ``duration`` [s] at step ``dt``.

    H is rounded to D / N like the simulator's step; it must hold a whole number of the run's steps.

    Raises:
        ConfigError: H not a finite number in (0, duration], or H / dt not a whole number.
    """
    if isinstance(control_dt, bool) or not isinstance(control_dt, (int, float)) or not math.isfinite(control_dt) \
            or control_dt <= 0 or control_dt > duration * (1 + 1e-12):
        raise ConfigError(f"control_dt must be a finite number in (0, {duration:g}] s (the task's duration), "
                          f"got {control_dt!r}", name="control_dt", value=control_dt)
    N = max(1, int(round(duration / control_dt)))
    n_steps = max(1, int(round(duration / dt)))
    if n_steps % N:
        raise ConfigError(f"control_dt = {control_dt!r} s must hold a whole number of the run's steps dt = {dt!r} s "
                          f"({N} intervals over {duration:g} s, {n_steps} steps)", name="control_dt",
                          value=control_dt)
    return N, n_steps // N


def check_floor(floor: Any) -> float:
    """The manipulability floor: a number in [0, 1] (0: none; above 1 the start itself violates it) [-]."""
    if isinstance(floor, bool) or not isinstance(floor, (int, float)) or not 0 <= floor <= 1:
        raise ConfigError(f"floor must be a number in [0, 1] (a fraction of w_arm(0)), got {floor!r}",
                          name="floor", value=floor)
    return float(floor)


def check_regularisation(value: Any) -> float | str:
    """The regulariser's rho: ``"auto"`` or a finite number >= 0 [m^2]."""
    if value == "auto":
        return "auto"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise ConfigError(f"regularisation must be 'auto' or a finite number >= 0 [m^2], got {value!r}",
                          name="regularisation", value=value)
    return float(value)


def effective_regularisation(requested: float | str, eta: float, Lambda: np.ndarray) -> float:
    """rho [m^2] in the objective: ``"auto"`` is :data:`~.defaults.REGULARISATION` where eq. (4)'s damping
    eta Lambda vanishes (Scheme 1: the objective is otherwise flat in the redundant directions) and 0 where
    it does not (the damping already fixes them); a number is itself."""
    if requested == "auto":
        return REGULARISATION if eta == 0 or not np.any(np.asarray(Lambda) != 0) else 0.0
    return float(requested)


def check_compiled(value: Any) -> str:
    """What runs as compiled C: one of :data:`~.defaults.COMPILE_MODES`; True is ``"nlp"``, False ``"none"``."""
    if value is True or value is False:
        return "nlp" if value else "none"
    if value not in COMPILE_MODES:
        raise ConfigError(f"compiled must be one of {list(COMPILE_MODES)} (or a bool), got {value!r}", name="compiled",
                          value=value)
    return str(value)


#: eta of the damped closed-form start, where the formulation's own closed form falls below the floor
#: (Scheme 2's; with eta = 0 the closed form collapses the arm) [-].
DAMPED_ETA = 0.01


def _warm_start(cfg: RunConfig, kin: Any, N: int, M: int, how: str, floor: float
                ) -> tuple[np.ndarray, np.ndarray, str]:
    """States at the nodes and interval-mean controls of a per-step run (its partial record when it
    stops early, the last state held after it), or the start at rest. A closed-form run whose w_arm
    falls below the floor (Scheme 1's arm collapses) is no start: the closed form damped with
    eta = :data:`DAMPED_ETA` (Scheme 2's) is tried instead, and the start at rest where it too falls
    below the floor."""
    from ..simulator import simulate

    n = cfg.robot.n_arm
    given = cfg
    if how == "closed_form":
        f = cfg.formulation
        free = Formulation(f"{f.name}_closed_form", law="wdcmm", nu=f.nu, eta=f.eta, lambda_p=f.lambda_p,
                           Lambda=tuple(f.Lambda_diag(cfg.robot.n_q).tolist()))
        cfg = cfg.model_copy(update={"formulation": free, "solver": type(cfg.solver)()})
    res: SimulationResult | None = None
    if how != "rest":
        try:
            res = simulate(cfg, kinematics=kin)
            how = f"{how}: per-step run of {cfg.formulation.name!r}"
        except SimulationError as exc:
            res = exc.result
            how = f"{how}: per-step run of {cfg.formulation.name!r}, stopped early ({exc})"
    nx, nu = 5 + n, 2 + n
    if how.startswith("closed_form") and res is not None and len(res.t) and \
            float(np.min(res.w_arm)) < floor * float(res.w_arm[0]):
        ratio = float(np.min(res.w_arm) / res.w_arm[0])
        why = f"the closed form's w_arm fell to {ratio:.3g} w_arm(0), below the floor"
        if given.formulation.eta < DAMPED_ETA:
            damped = given.model_copy(update={"formulation": given.formulation.with_params(eta=DAMPED_ETA)})
            X, U, got = _warm_start(damped, kin, N, M, "closed_form", floor)
            return X, U, (f"{got} (eta = {DAMPED_ETA:g}: {why})" if got.startswith("closed_form")
                          else f"rest: {why}, and damped with eta = {DAMPED_ETA:g} too")
        res, how = None, f"rest: {why}"
    rows = len(res.t) if res is not None else 0
    if rows == 0:
        p0 = cfg.task.initial_p(n)
        return (np.tile(np.r_[p0, 0.0, 0.0][:, None], N + 1), np.zeros((nu, N)),
                how if how.startswith("rest") else "rest: the start held")
    assert res is not None
    xs = np.hstack((res.pose, res.q[:, 2:], res.q[:, :2]))
    idx = np.minimum(np.arange(N + 1) * M, rows - 1)
    X = xs[idx].T.copy()
    U = np.zeros((nu, N))
    for k in range(N):
        seg = res.qdot[k * M:min((k + 1) * M, rows)]
        U[:, k] = seg.mean(axis=0) if len(seg) else res.qdot[-1]
    assert X.shape == (nx, N + 1)
    return X, U, how


def plan(
    robot: Robot | str = "wmsdm",
    formulation: Formulation | str = "wdcmm_qp_limits",
    task: Trajectory | str = "circle",
    *,
    control_dt: float = CONTROL_DT,
    dt: float = 0.01,
    floor: float = FLOOR,
    params: dict[str, Any] | None = None,
    task_params: dict[str, Any] | None = None,
    ipopt_options: dict[str, Any] | None = None,
    warm_start: str = "closed_form",
    compiled: bool | str = "intervals",
    regularisation: float | str = "auto",
) -> SimulationResult:
    """Plan ``task`` under ``formulation``'s limits over the whole task, and re-simulate the plan.

    Args:
        robot, formulation, task, params, task_params: as :func:`~wdcmm_qp.config.make_run_config`
            (a velocity-level formulation; its ``[limits]`` bound the plan, its lambda_p, eta and
            Lambda weight the objective, :mod:`.nlp`).
        control_dt: the control interval H [s] (rounded to D / N; a whole number of run steps).
        dt: the run's step [s]: the re-simulation's RK4 step and the plan's sampling.
        floor: w_arm >= floor w_arm(0) at every sample (0: no floor) [-].
        ipopt_options: ipopt options over the planner's (``max_iter``, ``tol``, ``print_level``, ...).
        warm_start: where ipopt starts (:data:`WARM_STARTS`): ``"closed_form"`` (default), the per-step
            eq. (4) with the formulation's parameters and no limits (on the path; its controls are
            clipped into the box; where its w_arm falls below the floor, the same closed form damped with
            eta = 0.01, and the start at rest where that falls below it too),
            ``"law"``, the formulation's own per-step run (under the limits it leaves the path, and
            ipopt starts far from the optimum), or ``"rest"``.
        compiled: what runs as generated C, compiled once and cached (:mod:`.compiled`; :data:`COMPILE_MODES`):
            ``"intervals"`` (default) the interval function and its derivatives, a small library per robot,
            control interval and sample count, built in seconds; ``"nlp"`` (or True) the whole problem, a
            library per problem, built in minutes, each iteration a few times faster again; ``"none"`` (or
            False) CasADi's graph. The problem and its solution are the same.
        regularisation: rho [m^2] of the capacity-weighted regulariser ``lambda_p^2 rho mean((qdot /
            limit)^2)`` (:mod:`.nlp`; a control at its limit weighs like an error of sqrt(rho)), or
            ``"auto"`` (default): :data:`REGULARISATION` (1e-6 m^2) where the formulation's damping eta Lambda
            vanishes (Scheme 1: the objective is otherwise flat in the redundant directions and ipopt does
            not converge), none where it does not (the damping fixes those directions; the regulariser
            there only moves the optimum along a flat valley that ipopt creeps through).

    Returns:
        The re-simulated run; ``params["plan"]`` holds the NLP's settings and the solve, the events
        ``plan_status``, ``plan_iterations``, ``plan_solve_time_s``, ``plan_objective``,
        ``plan_resimulation_gap_m`` (largest distance between the plan's and the run's end-effector
        at the samples) and ``max_joint_position_violation_rad``.

    Raises:
        ConfigError: a bad argument (before any solve).
        PlanError: ipopt did not converge or found the problem infeasible (its status attached).
    """
    cfg = make_run_config(robot, formulation, task, dt=dt, params=params, task_params=task_params)
    form = cfg.formulation
    if form.law in ACCELERATION_LAWS:
        raise ConfigError(f"the planner takes velocity-level formulations, not {form.name!r} (law {form.law!r})",
                          name="formulation", value=form.name)
    N, M = check_control_dt(control_dt, cfg.task.duration, cfg.dt)
    fl = check_floor(floor)
    rho_asked = check_regularisation(regularisation)
    mode = check_compiled(compiled)
    if ipopt_options is not None and not isinstance(ipopt_options, dict):
        raise ConfigError(f"ipopt_options must be a dict, got {ipopt_options!r}", name="ipopt_options",
                          value=ipopt_options)
    if warm_start not in WARM_STARTS:
        raise ConfigError(f"warm_start must be one of {list(WARM_STARTS)}, got {warm_start!r}", name="warm_start",
                          value=warm_start)
    kin = cfg.check_start()
    rob = cfg.robot
    n = rob.n_arm
    limits = parse_limits(form.tables.get("limits"), n, robot=rob)
    H = cfg.task.duration / N
    h = H / M
    model = discrete_model(rob, kinematics=kin)
    p0 = cfg.task.initial_p(n)
    x0 = np.r_[p0, 0.0, 0.0]
    from ..simulator import _anchored

    ref = _anchored(cfg.task, kin.evaluate(p0).position)
    times = np.arange(N * M + 1) * h
    r_d = np.column_stack([ref(float(t), -1 if k == N * M else 1)[0] for k, t in enumerate(times)])
    problem = build_problem(model, x0, r_d, limits, duration=cfg.task.duration, control_dt=H, samples=M, dt=h,
                            lambda_p=form.lambda_p, eta=form.eta, Lambda=form.Lambda_diag(rob.n_q), floor=fl,
                            ipopt_options=ipopt_options, compiled=mode,
                            regularisation=effective_regularisation(rho_asked, form.eta, form.Lambda_diag(rob.n_q)))
    Xg, Ug, how = _warm_start(cfg, kin, N, M, warm_start, fl)
    sol = solve_problem(problem, Xg, Ug)
    solve = {"status": sol.status, "iterations": sol.iterations, "solve_time_s": sol.solve_time,
             "solve_cpu_s": sol.solve_cpu,
             "objective": sol.objective, "warm_start": how}
    if not sol.success:
        raise PlanError(f"plan of {cfg.task.name!r} under {form.name!r} (control_dt = {H:g} s) failed: ipopt "
                        f"{sol.status} after {sol.iterations} iterations ({sol.solve_time:.1f} s)",
                        status=sol.status, iterations=sol.iterations, solve_time=sol.solve_time)
    from ..simulator import simulate

    controls = sol.U.T
    res = simulate(cfg, kinematics=kin, law=ControlReplay(controls, H, limits))
    planned = np.column_stack([np.asarray(model.position(model.step(sol.X[:, k // M], sol.U[:, min(k // M, N - 1)],
                                                                    (k % M) * h))).ravel()
                               if k < N * M else np.asarray(model.position(sol.X[:, N])).ravel()
                               for k in range(N * M + 1)]).T
    gap = float(np.max(np.linalg.norm(planned - res.r, axis=1))) if len(res.r) == len(planned) else float("nan")
    th = res.q[:, 2:]
    jpv = 0.0
    if limits.pos_gain is not None:
        jpv = float(max(0.0, np.max(th - np.asarray(limits.pos_upper)), np.max(np.asarray(limits.pos_lower) - th)))
    res.params["plan"] = {**problem.meta, "regularisation": rho_asked, **solve}
    res.events.update(plan_status=sol.status, plan_iterations=sol.iterations, plan_solve_time_s=sol.solve_time,
                      plan_objective=sol.objective, plan_resimulation_gap_m=gap,
                      max_joint_position_violation_rad=jpv)
    return res
