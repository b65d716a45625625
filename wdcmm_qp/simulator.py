"""Integrate the wheeled mobile manipulator under a law.

State: ``p = [x_C, y_C, phi, theta]`` (3 + n) and the wheel angles ``[phi_l, phi_r]``; its rate is
``p' = T(phi) qdot`` (docs/model.md) and ``[phi_l', phi_r'] = qdot[:2]``, with ``qdot`` from the law
at ``r' = rdot_d + lambda_p (r_d - g(p))`` (paper eq. (4)).

Integrators: fixed-step classical RK4 (default; the law's output at each recorded state is the
first RK4 stage, so the recorded ``qdot`` is exactly what the law gives there), or an adaptive
scipy ``solve_ivp`` method (recorded on the same uniform grid, the law re-evaluated there).

Time-scaled QP laws (``[qp] objective = "time_scaled"``) choose the progress rate
``sigma = d tau / dt`` in [0, 1] along the trajectory's geometric path; the nominal time tau is
then one more state, the reference is the path's point and tangent at tau, and the run goes on past
the duration D until tau reaches D (at most ``MAX_TIME_FACTOR`` D). Recorded: ``progress_tau`` per
step, and in the metrics the lag ``D - tau(D)`` and the extra time to finish.

Breakpoints (times where the desired velocity jumps, ``Trajectory.breakpoints``): no step
straddles one. RK4 keeps the uniform recording grid t_k = k D / N; a grid point within
``1e-9 h`` of a breakpoint is moved onto it, and a step whose interior holds breakpoints is
split into sub-steps ending on them (not recorded). Every (sub-)step uses the reference's
right-hand values at its start and left-hand values at its end, so each RK4 stage sees one
smooth piece; a state recorded at a breakpoint is evaluated with the right-hand values. An
adaptive integrator is restarted at every breakpoint, each stretch with its own one-sided values.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .budget import MAX_STEPS, MAX_TIME_FACTOR
from .config import INTEGRATORS, RunConfig, make_run_config, refuse_with
from .errors import ConfigError, SimulationError, SolverError
from .formulation import Formulation
from .infra.progress import tick
from .kinematics import Kinematics
from .laws import Law, make_law
from .result import SimulationResult
from .robot import Robot
from .robot_record import robot_record
from .run_engines import RunSetup, default_compiled, pick
from .trajectories import Reference, Trajectory

__all__ = ["INTEGRATORS", "simulate"]  # INTEGRATORS: owned by wdcmm_qp.config, kept here for old imports



@dataclass
class _Recorder:
    n_q: int

    def __post_init__(self) -> None:
        self.rows: dict[str, list[Any]] = {k: [] for k in
                                           ("t", "q", "pose", "qdot", "r", "r_d", "w", "w_arm", "compute_time")}
        self.info: list[dict[str, Any]] = []

    def add(self, t: float, y: np.ndarray, qdot: np.ndarray, r: np.ndarray, r_d: np.ndarray, w: float,
            w_arm: float, ct: float, info: dict[str, Any]) -> None:
        n_p = len(y) - 2
        R = self.rows
        R["t"].append(t)
        R["q"].append(np.concatenate((y[n_p:], y[3:n_p])))
        R["pose"].append(y[:3].copy())
        R["qdot"].append(qdot)
        R["r"].append(r)
        R["r_d"].append(r_d)
        R["w"].append(w)
        R["w_arm"].append(w_arm)
        R["compute_time"].append(ct)
        self.info.append(info)

    def result(self, params: dict[str, Any], events: dict[str, Any]) -> SimulationResult:
        R = self.rows
        nq = self.n_q
        shapes = {"q": (0, nq), "pose": (0, 3), "qdot": (0, nq), "r": (0, 3), "r_d": (0, 3)}
        arr = {k: (np.array(v, dtype=float) if v else np.zeros(shapes.get(k, (0,)))) for k, v in R.items()}
        extra: dict[str, np.ndarray] = {}
        keys = sorted({k for d in self.info for k in d})
        for k in keys:
            vals = [d.get(k) for d in self.info]
            if all(isinstance(v, str) or v is None for v in vals):
                extra[k] = np.array(["" if v is None else v for v in vals])
            else:
                extra[k] = np.array([np.nan if v is None else v for v in vals], dtype=float)
        return SimulationResult(arr["t"], arr["q"], arr["pose"], arr["qdot"], arr["r"], arr["r_d"],
                                arr["w"], arr["w_arm"], arr["compute_time"], extra=extra, params=params,
                                events=events)


def simulate(
    robot: Robot | str | RunConfig = "wmsdm",
    formulation: Formulation | str = "wdcmm",
    task: Trajectory | None = None,
    *,
    dt: float = 0.01,
    integrator: str = "rk4",
    rtol: float = 1e-10,
    atol: float = 1e-12,
    kinematics: Kinematics | None = None,
    law: Law | None = None,
    law_options: dict[str, Any] | None = None,
    compiled: bool | None = None,
    max_steps: int | None = MAX_STEPS,
    plant: str | None = None,
    control_dt: float | None = None,
    plant_settings: dict[str, Any] | None = None,
) -> SimulationResult:
    """Simulate ``task`` under ``formulation`` on ``robot``.

    The arguments are validated as one :class:`~wdcmm_qp.config.RunConfig`
    (:func:`~wdcmm_qp.config.make_run_config`); a ready one can be given instead of them.

    Args:
        robot: a :class:`Robot`, a shipped robot name, or a whole :class:`~wdcmm_qp.config.RunConfig`
            (then ``formulation``, ``task``, ``dt``, ``integrator``, ``rtol``, ``atol`` and
            ``law_options`` come from it and must not be given).
        formulation: a :class:`Formulation`, shipped name or TOML path.
        task: the desired trajectory with the initial state (default: the paper's circle).
        dt: recording step, and the RK4 step [s].
        integrator: ``"rk4"`` (fixed step) or a scipy ``solve_ivp`` method (``"RK45"``, ``"DOP853"``, ...).
        rtol: relative tolerance of an adaptive integrator (ignored by RK4).
        atol: absolute tolerance of an adaptive integrator (ignored by RK4).
        kinematics: reuse an already built :class:`Kinematics` of ``robot``.
        law: use this law object instead of building one from the formulation.
        law_options: passed to the law's constructor (QP laws: ``solver=``, settings).
        compiled: run on generated C where a compiled engine applies (:mod:`wdcmm_qp.run_engines`;
            the same arrays): a closed-form law's whole RK4 trajectory in one compiled loop
            (``compute_time`` then times the RK4 step), or under an adaptive integrator its rate in
            one compiled call; a QP law of the weighted objective (and the clipped baseline) as one
            compiled RK4 loop, DAQP included (without a damper and another solver: the Python loop
            on the compiled step data); a tracking-first QP law (with or without the damper)
            likewise, both stages included; a time-scaled QP law (with or without the damper) as
            one compiled call per RK4 stage. Elsewhere (``law=``, an adaptive integrator for a QP
            law, another solver) the Python loop, with ``params["kernel"]["fallback"]`` saying why. None (default): True
            unless ``$WDCMM_QP_COMPILED`` is ``0``; False: always the Python loop.
        max_steps: refuse a run of more than this many steps (duration / dt; a time-scaled run may
            take up to ``MAX_TIME_FACTOR`` times as many); ``None`` lifts the cap.
        plant: ``"kinematic"`` (default) or ``"mujoco"`` (:mod:`wdcmm_qp.plants`); with
            ``"mujoco"`` or a ``control_dt`` the run is the sampled loop of :mod:`wdcmm_qp.sampled`
            (the law at the control rate, zero-order hold, the state measured from the plant).
        control_dt: control period [s] of the sampled loop (default ``dt``); ``None`` with the
            kinematic plant: the law evaluated continuously inside the integrator.
        plant_settings: the MuJoCo plant's ``[plant]`` table (:mod:`wdcmm_qp.physics.settings`).

    Returns:
        The recorded :class:`SimulationResult`.

    Raises:
        ConfigError: bad parameter (before any step is taken).
        SimulationError: the run stopped early, or its metrics are not finite
            (:meth:`SimulationResult.checked`); ``err.result`` holds what was recorded.
    """
    from .version import __version__

    if isinstance(robot, RunConfig):
        refuse_with("RunConfig", formulation=(formulation, "wdcmm"), task=(task, None), dt=(dt, 0.01),
                    integrator=(integrator, "rk4"), rtol=(rtol, 1e-10), atol=(atol, 1e-12),
                    law_options=(law_options, None), max_steps=(max_steps, MAX_STEPS))
        cfg = robot
    else:
        cfg = make_run_config(robot, formulation, task if task is not None else "circle", dt=dt,
                              integrator=integrator, rtol=rtol, atol=atol, law_options=law_options,
                              max_steps=max_steps)
    if plant not in (None, "kinematic") or control_dt is not None or plant_settings is not None:
        from .sampled import simulate_sampled

        if compiled is True or law is not None:
            raise ConfigError("the sampled loop (plant / control_dt) runs the formulation's law itself; compiled= and "
                              "law= do not apply", name="plant", value=plant)
        return simulate_sampled(cfg, plant=plant or "kinematic", control_dt=control_dt, plant_settings=plant_settings,
                                kinematics=kinematics)
    robot, form, task, dt, integrator = cfg.robot, cfg.formulation, cfg.task, cfg.dt, cfg.integrator
    rtol, atol, law_options = cfg.rtol, cfg.atol, cfg.law_options
    n = robot.n_arm
    p0 = task.initial_p(n)
    kin = kinematics if kinematics is not None else Kinematics(robot)
    if kin.robot is not robot and kin.robot != robot:  # another arm, or the same arm on another platform
        raise ConfigError(f"kinematics was built for another robot: {kin.robot.name!r} (n = {kin.n}, "
                          f"{kin.robot.platform}), not {robot.name!r} (n = {n}, {robot.platform})",
                          name="kinematics", value=kin.robot.name)
    compiled = default_compiled(compiled)
    engine, why_none = (pick(form, integrator, law_given=law is not None) if compiled and form.law != "mpc"
                        else (None, ""))  # the predictive law always runs its own compiled kernel
    the_law = engine.law(robot, form, law_options or {}) if engine is not None else None
    if the_law is None and form.law == "mpc" and law is None:  # the predictive law (wdcmm_qp.mpc)
        from .mpc.law import PredictiveLaw

        the_law = PredictiveLaw(form, robot, kinematics=kin)
    elif the_law is None:
        the_law = law if law is not None else make_law(form, robot.n_q, robot=robot, **(law_options or {}))
    cfg.check_law(the_law)
    scaled = bool(getattr(the_law, "time_scaled", False))
    timed = bool(getattr(the_law, "timed", False))  # a law of time (a replayed plan) is also given t and side
    n_steps = max(1, int(round(task.duration / dt)))
    h = task.duration / n_steps
    if hasattr(the_law, "bind"):
        the_law.bind(dt=h)
    ref = _anchored(task, kin.evaluate(p0).position)
    times, inner = _grid(task.duration, n_steps, ref.breakpoints)
    lam = form.lambda_p
    n_p = 3 + n
    rec = _Recorder(robot.n_q)
    params = {
        "robot": robot_record(robot),
        "formulation": form.to_dict(), "task": task.to_dict(),
        "dt_s": h, "dt_requested_s": dt, "integrator": integrator, "version": __version__,
        "law_options": law_options or {},
    }
    if integrator != "rk4":
        params.update(rtol=rtol, atol=atol)
    if form.law == "mpc":  # sampled: each command held over its step (wdcmm_qp.mpc.simulation)
        from .mpc.simulation import simulate_mpc

        return simulate_mpc(cfg, the_law, kin, ref, times, inner, rec, params)  # type: ignore[arg-type]
    if engine is not None:  # a compiled engine; the Python loop below is the one fallback
        setup = RunSetup(robot, form, kin, ref, p0, times, inner, params, integrator, rtol, atol, law_options or {})
        res, why = engine.run(setup, the_law)
        if res is not None:
            return res.checked()
        params["kernel"] = {"fallback": why}
        if hasattr(engine, "python_law"):  # a law the engine has used: a fresh one for the Python loop
            the_law, kin = engine.python_law(setup)
            the_law.bind(dt=h)
    elif compiled:
        params["kernel"] = {"fallback": why_none}
    state = {"qdot_prev": None}

    def rates(t: float, y: np.ndarray, side: int = 1) -> tuple[np.ndarray, np.ndarray, Any]:
        p = y[:n_p]
        ks = kin.evaluate(p)
        q = np.concatenate((y[n_p:n_p + 2], y[3:n_p]))
        if scaled:  # the state's last entry is the progress tau along the path [s]
            r_d, tangent = ref.path(y[-1])
            qdot, sigma = the_law.step(ks, tangent, lam * (r_d - ks.position), q=q,  # type: ignore[attr-defined, union-attr]
                                       qdot_prev=state["qdot_prev"])
        else:
            r_d, v_d = ref(t, side)
            kw = {"t": t, "side": side} if timed else {}
            qdot = the_law(ks, v_d + lam * (r_d - ks.position), q=q, qdot_prev=state["qdot_prev"], **kw)
        if not np.all(np.isfinite(qdot)):
            raise _NonFinite(t, qdot)
        ydot = np.concatenate((kin.platform_rates(p[2], qdot), qdot[:2]))
        if scaled:
            ydot = np.r_[ydot, sigma]
        return ydot, qdot, (ks, r_d)

    def record(t: float, y: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        ydot, qdot, (ks, r_d) = rates(t, y)
        ct = time.perf_counter() - t0
        info = dict(getattr(the_law, "last_info", {}) or {})
        if scaled:
            info["progress_tau"] = float(y[-1])
        rec.add(t, y[:n_p + 2], qdot, ks.position, r_d, ks.w, ks.w_arm, ct, info)
        tick(t)  # a command's progress bar, if one is drawn (infra.progress)
        return ydot

    y = np.r_[p0, 0.0, 0.0, 0.0] if scaled else np.r_[p0, 0.0, 0.0]
    t = 0.0
    k = 0
    try:
        if scaled:
            # steps of h until the progress reaches the path's end (lagging runs finish late),
            # at most MAX_TIME_FACTOR times the nominal duration
            for k in range(MAX_TIME_FACTOR * n_steps + 1):
                t = k * h
                k1 = record(t, y)
                state["qdot_prev"] = rec.rows["qdot"][-1]
                if k >= n_steps and y[-1] >= task.duration - 1e-9 * h:
                    break
                y = _rk4_step(rates, [t, t + h], y, k1)
                if not np.all(np.isfinite(y)):
                    raise _NonFinite(t + h, y)
        elif integrator == "rk4":
            for k in range(n_steps + 1):
                t = times[k]
                k1 = record(t, y)
                state["qdot_prev"] = rec.rows["qdot"][-1]
                if k == n_steps:
                    break
                y = _rk4_step(rates, [t, *inner.get(k, ()), times[k + 1]], y, k1)
                if not np.all(np.isfinite(y)):
                    raise _NonFinite(times[k + 1], y)
        else:
            from scipy.integrate import solve_ivp

            ends = [0.0, *ref.breakpoints, task.duration]
            for a, b in zip(ends[:-1], ends[1:], strict=True):  # restarted at every breakpoint
                grid = [tk for tk in times if a <= tk < b] + ([b] if b == task.duration else [])
                sol = solve_ivp(lambda tt, yy, b=b: rates(tt, yy, -1 if tt >= b else 1)[0], (a, b), y,
                                method=integrator, t_eval=sorted({*grid, b}), rtol=rtol, atol=atol)
                for tk, yk in zip(sol.t, sol.y.T, strict=True):
                    if tk in grid:
                        t, k = float(tk), len(rec.rows["t"])
                        record(t, yk)
                if sol.status != 0:
                    raise SimulationError(f"integrator {integrator} stopped at t = {sol.t[-1]:.6g} s: {sol.message}",
                                          result=rec.result(params, {"error": sol.message}), step=len(rec.rows["t"]),
                                          time=float(sol.t[-1]))
                y = sol.y[:, -1]
    except _NonFinite as exc:
        msg = f"non-finite velocity or state at t = {exc.t:.6g} s (step {k}): {exc.value}"
        raise SimulationError(msg, result=rec.result(params, {"error": msg}), step=k, time=exc.t) from None
    except SolverError as exc:
        msg = f"QP solve failed at t = {t:.6g} s (step {k}): {exc}"
        raise SimulationError(msg, result=rec.result(params, {"error": msg}), step=k, time=t) from exc
    events = dict(getattr(the_law, "events", {}) or {})
    if scaled:
        tau = np.array([d["progress_tau"] for d in rec.info])
        events.update(path_completed=bool(tau[-1] >= task.duration - 1e-9 * h),
                      lag_at_nominal_end_s=float(task.duration - tau[min(n_steps, len(tau) - 1)]),
                      extra_time_s=float(rec.rows["t"][-1] - task.duration))
    if hasattr(the_law, "describe"):
        params["law"] = the_law.describe()
    return rec.result(params, events).checked()


def simulate_adaptive(robot: Robot | str, formulation: Any, task: Any, *, dt: float = 0.01,
                      integrator: str = "RK45", rtol: float = 1e-10, atol: float = 1e-12,
                      kinematics: Kinematics | None = None) -> SimulationResult:
    """:func:`simulate` of a closed-form formulation under the adaptive
    ``integrator`` with ``compiled=True`` (:mod:`wdcmm_qp.adaptive`); the same arguments, validated
    the same way (and refused for another law or RK4).

    Raises:
        ConfigError: a bad argument, a law that is not closed-form, or ``integrator="rk4"``.
        SimulationError: the run stopped early (made by the Python path; ``err.result``).
    """
    from .adaptive import ADAPTIVE_LAWS, applies

    cfg = make_run_config(robot, formulation, task, dt=dt, integrator=integrator, rtol=rtol, atol=atol)
    if not applies(cfg.formulation.law, cfg.integrator):
        raise ConfigError(f"simulate_adaptive runs the closed-form laws {list(ADAPTIVE_LAWS)} under an adaptive "
                          f"integrator, not law {cfg.formulation.law!r} under {cfg.integrator!r}", name="integrator",
                          value=cfg.integrator)
    return simulate(cfg, kinematics=kinematics, compiled=True)


def _anchored(task: Trajectory, r0: np.ndarray) -> Reference:
    """``task.reference(r0)`` as a :class:`Reference` (a subclass's plain ``t -> (r_d, v_d)`` closure wrapped)."""
    ref = task.reference(r0)
    if isinstance(ref, Reference):
        return ref
    return Reference(lambda t, side: ref(t), task.duration, breakpoints=tuple(task.breakpoints), has_path=False)


def _grid(duration: float, n_steps: int, breakpoints: tuple[float, ...]) -> tuple[list[float], dict[int, list[float]]]:
    """Recording times t_k (those within 1e-9 h of a breakpoint moved onto it) and the breakpoints inside each step."""
    h = duration / n_steps
    times = [k * h for k in range(n_steps)] + [duration]
    inner: dict[int, list[float]] = {}
    for b in breakpoints:
        k = int(round(b / h))
        if abs(b - k * h) <= 1e-9 * h and 0 < k < n_steps:
            times[k] = b
        else:
            inner.setdefault(min(int(b // h), n_steps - 1), []).append(b)
    return times, inner


def _rk4_step(rates: Any, knots: list[float], y: np.ndarray, k1: np.ndarray) -> np.ndarray:
    """Classical RK4 over the sub-steps between ``knots`` (one step when there are two), ``k1`` the first stage.

    Each sub-step takes the right-hand reference values at its start and the left-hand ones at its end.
    """
    for i, (a, b) in enumerate(zip(knots[:-1], knots[1:], strict=True)):
        h = b - a
        s1 = k1 if i == 0 else rates(a, y, 1)[0]
        s2 = rates(a + h / 2, y + h / 2 * s1)[0]
        s3 = rates(a + h / 2, y + h / 2 * s2)[0]
        s4 = rates(b, y + h * s3, -1)[0]
        y = y + h / 6 * (s1 + 2 * s2 + 2 * s3 + s4)
    return y


class _NonFinite(Exception):
    def __init__(self, t: float, value: np.ndarray) -> None:
        self.t = t
        self.value = value
