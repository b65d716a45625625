"""The sampled control loop: a velocity-level law at a fixed control rate on a plant, zero-order hold.

At every control instant t_k = k dt_c the loop measures the plant (:mod:`wdcmm_qp.plants`: the pose
of C, the heading, the joints), evaluates the kinematics there, asks the law for one step through
the public per-step API (:class:`StepLaw`: :class:`~wdcmm_qp.controller.Controller` for the QP laws
and the closed forms) at ``r' = rdot_d + lambda_p (r_d - g(p))`` (paper eq. (4)), records, and holds
the command on the plant until t_{k+1}. A time-scaled law's progress tau is held too
(``tau += sigma dt_c``); its reference, and so its error, is the path's point at its own progress
tau (as in docs/constrained.md). The predictive law (``law = "mpc"``) steps through
:class:`~wdcmm_qp.mpc.controller.PredictiveController` at (t_k, measured state): it replans every
``replan_period`` from the measured state, and between replans its plan's controls are applied, each
for its ``control_interval``; both must be whole multiples of dt_c.

The run is an ordinary :class:`~wdcmm_qp.result.SimulationResult`: ``qdot`` holds the commands,
``r`` the plant's own end effector, and the extra arrays the plant's own velocities
(``qdot_measured``), the wheels' longitudinal slip (``wheel_slip`` (N, 2) [m/s]), the axle
midpoint's lateral speed (``axle_lateral_speed`` [m/s]), the chassis tilt [rad] and height
(``platform_z`` [m]), and the largest change of a wheel and of a joint command from the previous
step (``command_jump_wheel``, ``command_jump_arm`` [rad/s]; NaN at the first step). Their maxima
are in the run's events (so in its metrics).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .budget import MAX_TIME_FACTOR, check_cap, check_step_count
from .config import RunConfig
from .errors import ConfigError, SimulationError, SolverError
from .infra.progress import tick
from .kinematics import Kinematics, KinematicState
from .plants import PLANTS, Plant, check_plant, make_plant
from .result import SimulationResult

#: Formulation laws that step through the closed-form :class:`~wdcmm_qp.controller.Controller`.
CLOSED_FORM_LAWS = ("wdcmm", "mvn", "gradient_projection")
#: What a plant object must have (:class:`wdcmm_qp.plants.Plant`).
PLANT_METHODS = ("reset", "apply", "measure", "describe")


def sampled_refusal(law: str) -> str | None:
    """Why a formulation's ``law`` cannot run in the sampled loop (a phrase), or None if it can."""
    if law.startswith("acc_"):
        return "is acceleration-level; the sampled loop runs velocity-level laws"
    return None


class StepLaw:
    """One control step of the run's law from a measured state (the laws' public per-step APIs).

    QP formulations and the closed forms (``wdcmm``, ``mvn``, ``gradient_projection``) run through a
    :class:`~wdcmm_qp.controller.Controller` built from the formulation (its tables: limits, damper,
    objective, solver, fallback); the predictive law through a
    :class:`~wdcmm_qp.mpc.controller.PredictiveController` (:meth:`start`, then :meth:`step_at`: it
    replans every ``replan_period`` and its plan's controls are applied between replans); the other
    velocity-level laws through their per-step call ``law(ks, r', q=, qdot_prev=)``.

    Raises:
        ConfigError: an acceleration-level formulation, a QP table the Controller does not take, or
            a predictive law whose ``control_interval`` or ``replan_period`` is not a whole multiple
            of the control period ``dt``.
    """

    def __init__(self, cfg: RunConfig, dt: float) -> None:
        form = cfg.formulation
        why = sampled_refusal(form.law)
        if why is not None:
            raise ConfigError(f"formulation {form.name!r} {why}", name="formulation", value=form.name)
        self.controller: Any = None
        self.law: Any = None
        self.predictive = form.law == "mpc"
        if form.law == "qp":
            self.controller = _controller(cfg, dt)
            self.time_scaled = bool(getattr(self.controller.law, "time_scaled", False))
        elif self.predictive:
            self.controller = _predictive(cfg, dt)
            self.time_scaled = False
        elif form.law in CLOSED_FORM_LAWS and not cfg.law_options:
            from .controller import Controller, Parameters

            prm = Parameters(nu=form.nu, eta=form.eta, lambda_p=form.lambda_p, Lambda=form.Lambda)
            self.controller = Controller(cfg.robot, prm, law=form.law)
            self.time_scaled = False
        else:
            self.law = cfg.make_law()
            if hasattr(self.law, "bind"):
                self.law.bind(dt=dt)
            self.time_scaled = bool(getattr(self.law, "time_scaled", False))
        self.qdot_prev: np.ndarray | None = None
        self.info: dict[str, Any] = {}

    @property
    def _inner(self) -> Any:
        return self.controller.law if self.controller is not None else self.law

    @property
    def events(self) -> dict[str, Any]:
        """The law's event counters (fallbacks, infeasible steps, replans, ...)."""
        if self.predictive:
            return dict(self.controller.summary())
        return dict(getattr(self._inner, "events", {}) or {})

    def describe(self) -> dict[str, Any]:
        """The law's description, and which per-step API ran it."""
        inner = self._inner
        d = dict(inner.describe()) if hasattr(inner, "describe") else {}
        d["per_step_api"] = type(self.controller).__name__ if self.controller is not None else type(inner).__name__
        return d

    def start(self, reference: Any, p0: np.ndarray) -> None:
        """Begin a predictive run: the anchored ``reference(t) -> (r_d, v_d)`` and the initial state p0."""
        self.controller.start(reference, p0)

    def step_at(self, t: float, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The predictive law's command qdot [rad/s] to hold from time t [s] at the measured state."""
        st = self.controller.step(t, p, q)
        self.info = st.info
        self.qdot_prev = np.asarray(st.qdot, dtype=float)
        return self.qdot_prev

    def step(self, p: np.ndarray, q: np.ndarray, ks: KinematicState, r_prime: np.ndarray) -> np.ndarray:
        """qdot [rad/s] for the commanded task velocity r' [m/s] at the measured state."""
        if self.controller is not None:
            st = self.controller.step(p, q, r_prime)
            qdot, self.info = st.qdot, st.info
        else:
            qdot = self.law(ks, r_prime, q=q, qdot_prev=self.qdot_prev)
            self.info = dict(getattr(self.law, "last_info", {}) or {})
        self.qdot_prev = np.array(qdot, dtype=float)
        return self.qdot_prev

    def step_scaled(self, p: np.ndarray, q: np.ndarray, tangent: np.ndarray, feedback: np.ndarray
                    ) -> tuple[np.ndarray, float]:
        """A time-scaled step: qdot [rad/s] and the progress rate sigma in [0, 1]."""
        st, sigma = self.controller.step_scaled(p, q, tangent, feedback)
        self.info = st.info
        self.qdot_prev = np.asarray(st.qdot, dtype=float)
        return self.qdot_prev, float(sigma)


def _predictive(cfg: RunConfig, dt: float) -> Any:
    """A :class:`~wdcmm_qp.mpc.controller.PredictiveController` equal to the ``law = "mpc"``
    formulation's law; its replan period and hold are checked to be whole multiples of the control
    period dt [s] (so each replan and each planned control starts on a control step) before it is built."""
    from .controller import Parameters, VelocityLimit
    from .mpc.controller import PredictiveController
    from .mpc_spec import MULTIPLE_RTOL, check_formulation

    form = cfg.formulation
    spec = check_formulation(form)
    for key in ("replan_period", "control_interval"):
        v = float(getattr(spec, key))
        m = round(v / dt)
        if m < 1 or abs(v - m * dt) > 1e-6 * dt + MULTIPLE_RTOL * v:
            raise ConfigError(f"formulation {form.name!r}: [mpc] {key} = {v:g} s is not a whole multiple of the "
                              f"control period {dt:g} s; use a control_dt that divides it", name="control_dt",
                              value=dt)
    t = form.tables
    lim = dict(t.get("limits", {}) or {})
    prm = Parameters(nu=form.nu, eta=form.eta, lambda_p=form.lambda_p, Lambda=form.Lambda)
    limits: list[Any] = [VelocityLimit(wheel=lim.get("wheel_velocity"), joint=lim.get("joint_velocity"))] if lim else []
    settings = dict(cfg.law_options.get("settings", {}) or {})
    return PredictiveController(cfg.robot, prm, limits=limits, settings=settings or None, **dict(t["mpc"]))


def _controller(cfg: RunConfig, dt: float) -> Any:
    """A :class:`~wdcmm_qp.controller.Controller` equal to the QP formulation's law."""
    from .controller import AccelerationLimit, Controller, JointPositionLimit, Parameters, VelocityLimit
    from .qp.damper import parse_damper

    form = cfg.formulation
    t = form.tables
    extra = sorted(set(t) - {"limits", "damper", "qp", "solver", "fallback"})
    if extra:
        raise ConfigError(f"formulation {form.name!r}: tables {extra} are not taken by the per-step Controller",
                          name="formulation", value=extra)
    lim = dict(t.get("limits", {}) or {})
    limits: list[Any] = []
    if "wheel_velocity" in lim or "joint_velocity" in lim:
        limits.append(VelocityLimit(wheel=lim.get("wheel_velocity"), joint=lim.get("joint_velocity")))
    if "joint_position" in lim:
        limits.append(JointPositionLimit(**lim["joint_position"]))
    if "acceleration" in lim:
        limits.append(AccelerationLimit(lim["acceleration"], initial_velocity=lim.get("initial_velocity", "zero")))
    qp = dict(t.get("qp", {}) or {})
    st = dict(t.get("solver", {}) or {})
    opts = cfg.law_options
    solver = opts.get("solver", st.get("name"))
    if not solver:
        raise ConfigError(f"formulation {form.name!r} names no solver: give one (CLI --solver)", name="solver",
                          value=None)
    prm = Parameters(nu=form.nu, eta=form.eta, lambda_p=form.lambda_p, Lambda=form.Lambda)
    return Controller(cfg.robot, prm, solver=str(solver), objective=qp.get("objective", "weighted"), limits=limits,
                      damper=parse_damper(t.get("damper")), tracking_tolerance=qp.get("tracking_tolerance", 0.0),
                      dt=dt, settings={**dict(st.get("settings", {})), **dict(opts.get("settings", {}))},
                      warm_start=bool(opts.get("warm_start", st.get("warm_start", False))),
                      fallback=str(opts.get("fallback", (t.get("fallback") or {}).get("policy", "raise"))))


def simulate_sampled(cfg: RunConfig, *, plant: str | Plant = "kinematic", control_dt: float | None = None,
                     plant_settings: Any = None, kinematics: Kinematics | None = None) -> SimulationResult:
    """Run ``cfg``'s law at the control rate on ``plant`` (module docstring).

    Args:
        cfg: the run (robot, formulation, trajectory; its ``dt`` is the control period unless
            ``control_dt`` is given).
        plant: a name of :data:`wdcmm_qp.plants.PLANTS`, or a plant object.
        control_dt: control period [s] (zero-order hold); default ``cfg.dt``.
        plant_settings: the MuJoCo plant's ``[plant]`` table (:mod:`wdcmm_qp.physics.settings`).
        kinematics: reuse the robot's :class:`Kinematics`.

    Raises:
        ConfigError: bad plant, period or settings, MuJoCo missing (before any step).
        SimulationError: the run stopped early; ``err.result`` holds what was recorded.
    """
    from .version import __version__

    h = cfg.dt if control_dt is None else control_dt
    if isinstance(h, bool) or not isinstance(h, (int, float)) or not np.isfinite(h) or h <= 0:
        raise ConfigError(f"control_dt must be a finite positive period [s], got {h!r}", name="control_dt", value=h)
    h = float(h)
    if cfg.integrator != "rk4":
        raise ConfigError(f"the sampled loop holds each command over the control period; integrator "
                          f"{cfg.integrator!r} does not apply (leave rk4)", name="integrator", value=cfg.integrator)
    robot, task = cfg.robot, cfg.task
    kin = kinematics if kinematics is not None else Kinematics(robot)
    if kin.robot is not robot and kin.robot != robot:
        raise ConfigError(f"kinematics was built for another robot: {kin.robot.name!r}, not {robot.name!r}",
                          name="kinematics", value=kin.robot.name)
    check_step_count(task.duration, h, cfg.max_steps)
    if h > task.duration * (1 + 1e-9):
        raise ConfigError(f"control_dt {h:g} s is longer than the run ({task.duration:g} s): the first command "
                          "would be held past the end; use a period at most the duration", name="control_dt", value=h)
    n_steps = max(1, math.ceil(task.duration / h - 1e-9))  # the last instant at or after the duration
    law = StepLaw(cfg, h)
    if law.time_scaled and not task.has_path:
        raise ConfigError(f"formulation {cfg.formulation.name!r} is time-scaled but the trajectory {task.name!r} has "
                          "no geometric path", name="task", value=task.name)
    if not isinstance(plant, str) and not all(callable(getattr(plant, m, None)) for m in PLANT_METHODS):
        raise ConfigError(f"plant must be a name among {list(PLANTS)} or an object with the methods "
                          f"{list(PLANT_METHODS)}, got {plant!r}", name="plant", value=repr(plant))
    the_plant = make_plant(check_plant(plant), robot, settings=plant_settings, kinematics=kin) \
        if isinstance(plant, str) else plant
    _check_physics_steps(the_plant, n_steps * h, cfg.max_steps)
    p0 = task.initial_p(robot.n_arm)
    ref = task.reference(kin.evaluate(p0).position)
    the_plant.reset(p0)
    if law.predictive:
        law.start(ref, p0)
    lam = cfg.formulation.lambda_p
    params: dict[str, Any] = {
        "robot": {"name": robot.name, "urdf": str(robot.urdf_path), "ee_frame": robot.ee_frame,
                  "base_frame": robot.base_frame, "n_arm": robot.n_arm,
                  "platform": {"wheel_radius_m": robot.platform.wheel_radius,
                               "half_axle_m": robot.platform.half_axle, "offset_m": robot.platform.offset}},
        "formulation": cfg.formulation.to_dict(), "task": task.to_dict(), "dt_s": h, "dt_requested_s": h,
        "control_dt_s": h, "integrator": "zero-order hold", "version": __version__, "law_options": cfg.law_options,
        "plant": the_plant.describe(), "law": law.describe(),
    }
    rows: dict[str, list[Any]] = {k: [] for k in ("t", "q", "pose", "qdot", "r", "r_d", "w", "w_arm",
                                                  "compute_time")}
    info_rows: list[dict[str, Any]] = []
    tau = 0.0
    k = 0
    t = 0.0
    prev: np.ndarray | None = None

    def result(events: dict[str, Any]) -> SimulationResult:
        params["law"] = law.describe()  # the predictive law's floor is fixed at its start
        return _result(rows, info_rows, robot.n_q, params, {**_plant_events(info_rows), **law.events, **events})

    try:
        for k in range(MAX_TIME_FACTOR * n_steps + 1 if law.time_scaled else n_steps + 1):
            t = task.duration if k == n_steps and abs(k * h - task.duration) <= 1e-9 * h else k * h
            meas = the_plant.measure()
            t0 = time.perf_counter()
            ks = kin.evaluate(meas.p)
            sigma = 0.0
            if law.predictive:
                r_d = ref(t)[0]
                qdot = law.step_at(t, meas.p, meas.q)
            elif law.time_scaled:
                r_d, tangent = ref.path(tau)
                qdot, sigma = law.step_scaled(meas.p, meas.q, tangent, lam * (r_d - ks.position))
            else:
                r_d, v_d = ref(t)
                qdot = law.step(meas.p, meas.q, ks, v_d + lam * (r_d - ks.position))
            ct = time.perf_counter() - t0
            if not np.all(np.isfinite(qdot)):
                raise SimulationError(f"non-finite velocity at t = {t:.6g} s (step {k}): {qdot}")
            jump = np.abs(qdot - prev) if prev is not None else np.full(qdot.shape, np.nan)
            prev = qdot
            for key, v in zip(("t", "q", "pose", "qdot", "r", "r_d", "w", "w_arm", "compute_time"),
                              (t, meas.q, meas.p[:3], qdot, meas.ee, r_d, ks.w, ks.w_arm, ct), strict=True):
                rows[key].append(v)
            info = dict(law.info)
            info.update(meas.extra, qdot_measured=meas.qdot, command_jump_wheel=float(np.max(jump[:2])),
                        command_jump_arm=float(np.max(jump[2:])))
            if law.time_scaled:
                info.update(progress_tau=tau, progress_rate=sigma)
            info_rows.append(info)
            tick(t)  # a command's progress bar, if one is drawn (infra.progress)
            if law.time_scaled:
                if k >= n_steps and tau >= task.duration - 1e-9 * h:
                    break
            elif k == n_steps:
                break
            the_plant.apply(qdot, h)
            tau = min(tau + sigma * h, task.duration)
    except SolverError as exc:
        msg = f"QP solve failed at t = {t:.6g} s (step {k}): {exc}"
        raise SimulationError(msg, result=result({"error": msg}), step=k, time=t) from exc
    except SimulationError as exc:
        msg = str(exc)
        raise SimulationError(msg, result=result({"error": msg}), step=k, time=t) from None
    events = law.events
    if law.time_scaled:
        events.update(path_completed=bool(tau >= task.duration - 1e-9 * h),
                      lag_at_nominal_end_s=float(task.duration - info_rows[min(n_steps, len(info_rows) - 1)]
                                                 ["progress_tau"]),
                      extra_time_s=float(rows["t"][-1] - task.duration))
    return result(events)


def _check_physics_steps(plant: Plant, seconds: float, max_steps: int | None) -> None:
    """Refuse a run whose plant would take more physics steps (its own ``timestep`` [s]) than ``max_steps``.

    Raises:
        ConfigError: naming the timestep, the count and how to lift the cap.
    """
    ts = (plant.describe().get("settings") or {}).get("timestep")
    cap = check_cap(max_steps, "max_steps")
    if cap is None or not isinstance(ts, (int, float)) or not ts > 0 or not seconds / ts > cap:
        return
    raise ConfigError(f"a run of {seconds:g} s at the plant's timestep {ts:g} s takes {seconds / ts:.4g} physics "
                      f"steps, more than the cap of {cap}; use a larger [plant] timestep or a shorter run, or lift "
                      "the cap (--max-steps N, 0 for none)", name="timestep", value=ts)


def _plant_events(info: list[dict[str, Any]]) -> dict[str, Any]:
    """The maxima of the plant's facts and of the command jumps (the first step's jump excluded)."""
    def peak(key: str) -> float:
        vals = np.array([np.max(np.abs(d[key])) for d in info[1:]] or [np.nan], dtype=float)
        return float(np.nanmax(vals)) if np.isfinite(vals).any() else float("nan")

    return {"max_command_jump_wheel_rad_s": peak("command_jump_wheel"),
            "max_command_jump_arm_rad_s": peak("command_jump_arm"),
            "max_wheel_slip_m_s": peak("wheel_slip"), "max_axle_lateral_speed_m_s": peak("axle_lateral_speed"),
            "max_tilt_rad": peak("tilt"), "max_abs_platform_z_m": peak("platform_z")}


def _result(rows: dict[str, list[Any]], info: list[dict[str, Any]], n_q: int, params: dict[str, Any],
            events: dict[str, Any]) -> SimulationResult:
    shapes = {"q": (0, n_q), "pose": (0, 3), "qdot": (0, n_q), "r": (0, 3), "r_d": (0, 3)}
    arr = {k: (np.array(v, dtype=float) if v else np.zeros(shapes.get(k, (0,)))) for k, v in rows.items()}
    extra: dict[str, np.ndarray] = {}
    for key in sorted({k for d in info for k in d}):
        vals = [d.get(key) for d in info]
        if all(isinstance(v, str) or v is None for v in vals):
            extra[key] = np.array(["" if v is None else v for v in vals])
        else:
            extra[key] = np.array([np.nan if v is None else v for v in vals], dtype=float)
    return SimulationResult(arr["t"], arr["q"], arr["pose"], arr["qdot"], arr["r"], arr["r_d"], arr["w"],
                            arr["w_arm"], arr["compute_time"], extra=extra, params=params, events=events)


__all__ = ["MAX_TIME_FACTOR", "StepLaw", "simulate_sampled"]
