"""Second-order simulation: the state (p, wheel angles, q') integrated under an acceleration law.

State ``y = [p, phi_l, phi_r, q']`` (3 + n + 2 + 2 + n) with ``p' = T(phi) q'``, ``[phi_l, phi_r]' = q'[:2]``
and ``q'' `` from the law at the commanded acceleration ``a_d`` (acc_derivation.md eq. (A2)):
the law resolves ``a_d - J' q'``. Runs start from rest unless ``qdot0`` is given.

Two ways the law acts on the plant:

* ``"continuous"`` (laws without limits): q'' is a function of the state, re-evaluated at every
  RK4 stage (or by a scipy ``solve_ivp`` method); the recorded q'' is the law at the recorded
  state. As in :mod:`wdcmm_qp.simulator`, no step straddles a time where the desired velocity or
  acceleration jumps (sub-steps end there, with one-sided reference values).
* ``"sampled"`` (laws with limits, RK4 only): q''_k is computed once at t_k and held over the
  step (zero-order hold); the plant is integrated with RK4 under the exactly linear velocity
  ``q'(t) = q'_k + (t - t_k) q''_k``, and ``q'_{k+1} = q'_k + dt q''_k``. So every integrated
  acceleration is a recorded q''_k, and every velocity between two samples lies on the segment
  between two recorded ones: bounds met at the samples are met throughout (eq. (A8)). The
  reference is read at the samples only.

The result is a :class:`~wdcmm_qp.result.SimulationResult` with every array a velocity-level run
records (``qdot`` is the state's velocity) plus ``extra["qddot"]`` (N, 2+n) [rad/s^2].

By default the whole RK4 loop of either mode runs as generated C (the ``acc_rk4`` engine of
:mod:`wdcmm_qp.run_engines`, :mod:`wdcmm_qp.kernels.acc_run`), with the same arrays; the loop
below is the ``compiled=False`` path and the fallback.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .acceleration.kinematics_term import AccelerationKinematics
from .acceleration.law import AccelerationLaw, commanded_acceleration
from .acceleration.make import make_acceleration_law
from .acceleration.start import check_start_velocity
from .config import RunConfig, make_run_config, refuse_with
from .errors import ConfigError, SimulationError, SolverError
from .formulation import ACCELERATION_LAWS, Formulation
from .infra.progress import tick
from .infra.suggest import did_you_mean
from .kinematics import Kinematics
from .result import SimulationResult
from .robot import Robot
from .robot_record import robot_record
from .run_engines import ACC_ENGINE, default_compiled
from .simulator import _grid, _NonFinite, _Recorder, _rk4_step
from .trajectories import Reference, Trajectory

CONTROLS = ("continuous", "sampled")


def simulate_acceleration(
    robot: Robot | str | RunConfig = "wmsdm",
    formulation: Formulation | str = "acc_wdcmm",
    task: Trajectory | None = None,
    *,
    dt: float = 0.01,
    integrator: str = "rk4",
    rtol: float = 1e-10,
    atol: float = 1e-12,
    qdot0: Any = None,
    control: str | None = None,
    kinematics: Kinematics | None = None,
    law: AccelerationLaw | None = None,
    law_options: dict[str, Any] | None = None,
    qp_form: str = "deviation",
    compiled: bool | None = None,
) -> SimulationResult:
    """Simulate ``task`` under an acceleration-level formulation (module docstring).

    The arguments are validated as one :class:`~wdcmm_qp.config.RunConfig`, as for
    :func:`wdcmm_qp.simulate`; a ready one can be given instead of them.

    Args:
        robot: a :class:`Robot`, shipped robot name, or a whole :class:`~wdcmm_qp.config.RunConfig`
            (then ``formulation``, ``task``, ``dt``, ``integrator``, ``rtol``, ``atol`` and
            ``law_options`` come from it and must not be given).
        formulation: an ``acc_wdcmm`` / ``acc_qp`` formulation, shipped name or TOML path.
        task: the trajectory with the initial state (default: the paper's circle).
        dt: recording step and RK4 step [s].
        integrator: ``"rk4"`` or a scipy ``solve_ivp`` method (continuous control only).
        rtol: relative tolerance of an adaptive integrator.
        atol: absolute tolerance of an adaptive integrator.
        qdot0: initial velocity (2+n,) [rad/s]; None: at rest.
        control: ``"continuous"`` or ``"sampled"``; default: sampled when the law has limits.
        kinematics: reuse a built :class:`Kinematics` of ``robot``.
        law: use this law object (``accelerate(...)``) instead of building one.
        law_options: the QP law's options (``solver``, ``settings``, ``warm_start``, ``fallback``).
        qp_form: what the QP law hands the solver: ``"deviation"`` (exact) or ``"textbook"``.
        compiled: run the whole RK4 loop as generated C (:mod:`wdcmm_qp.kernels.acc_run`; the same
            arrays, steps it cannot settle taken by the Python law); where it does not apply (an
            adaptive integrator, ``law=``, a solver other than DAQP, the textbook form) the Python
            loop, with ``params["kernel"]["fallback"]`` saying why. None (default): True unless
            ``$WDCMM_QP_COMPILED`` is ``0`` (:func:`wdcmm_qp.run_engines.default_compiled`).

    Raises:
        ConfigError: bad input (before any step): a velocity-level formulation, a non-finite or
            mismatched ``qdot0``, a start velocity outside the velocity limits, a bad dt or
            integrator, continuous control of a limited law.
        SimulationError: the run stopped early; ``err.result`` holds what was recorded.
    """
    from .version import __version__

    if isinstance(robot, RunConfig):
        refuse_with("RunConfig", formulation=(formulation, "acc_wdcmm"), task=(task, None), dt=(dt, 0.01),
                    integrator=(integrator, "rk4"), rtol=(rtol, 1e-10), atol=(atol, 1e-12),
                    law_options=(law_options, None))
        cfg = robot
    else:
        cfg = make_run_config(robot, formulation, task if task is not None else "circle", dt=dt,
                              integrator=integrator, rtol=rtol, atol=atol, law_options=law_options)
    rob: Robot = cfg.robot
    form, task, dt, integrator = cfg.formulation, cfg.task, cfg.dt, cfg.integrator
    rtol, atol, law_options = cfg.rtol, cfg.atol, cfg.law_options
    if form.law not in ACCELERATION_LAWS:
        raise ConfigError(f"formulation {form.name!r} has the velocity-level law {form.law!r}; run it with "
                          f"wdcmm_qp.simulate (acceleration-level laws: {list(ACCELERATION_LAWS)})",
                          name="formulation", value=form.name)
    n, nq = rob.n_arm, rob.n_q
    p0 = task.initial_p(n)
    kin = kinematics if kinematics is not None else Kinematics(rob)
    if kin.robot is not rob and kin.robot != rob:
        raise ConfigError(f"kinematics was built for another robot: {kin.robot.name!r}", name="kinematics",
                          value=kin.robot.name)
    extra = {"form": qp_form} if form.law == "acc_qp" or qp_form != "deviation" else {}
    the_law = law if law is not None else make_acceleration_law(form, nq, robot=rob, **law_options, **extra)
    mode = control if control is not None else ("sampled" if the_law.has_limits else "continuous")
    if mode not in CONTROLS:
        raise ConfigError(f"unknown control {mode!r}{did_you_mean(mode, CONTROLS)}; known: {list(CONTROLS)}",
                          name="control", value=mode)
    if the_law.has_limits and mode != "sampled":
        raise ConfigError(f"formulation {form.name!r} has limits: they hold only for sampled control (q'' held "
                          "over each step)", name="control", value=mode)
    if mode == "sampled" and integrator != "rk4":
        raise ConfigError("sampled control integrates with the fixed-step rk4 integrator", name="integrator",
                          value=integrator)
    v0 = check_start_velocity(qdot0, nq, limits=getattr(the_law, "limits", None))
    akin = AccelerationKinematics(kin)
    ref = _anchored(task, kin.evaluate(p0).position)
    n_steps = max(1, int(round(task.duration / dt)))
    h = task.duration / n_steps
    times, inner = _grid(task.duration, n_steps, ref.acceleration_breakpoints)
    gains = the_law.gains
    n_p = 3 + n
    rec = _Recorder(nq)
    qddots: list[np.ndarray] = []
    params = {
        "robot": robot_record(rob),
        "formulation": {k: v for k, v in form.to_dict().items() if k != "lambda_p"}, "task": task.to_dict(),
        "level": "acceleration", "gains": gains.to_dict(), "control": mode, "qdot0": v0.tolist(),
        "dt_s": h, "dt_requested_s": dt, "integrator": integrator, "version": __version__,
        "law_options": law_options, "qp_form": qp_form if form.law == "acc_qp" else None,
    }
    if integrator != "rk4":
        params.update(rtol=rtol, atol=atol)

    def law_at(t: float, y: np.ndarray, side: int) -> tuple[np.ndarray, Any, np.ndarray]:
        p, qdot = y[:n_p], y[n_p + 2:]
        ks, drift = akin.evaluate(p, qdot)
        r_d, v_d = ref(t, side)
        a_d = commanded_acceleration(ref.acceleration(t, side), v_d, r_d, ks.position, ks.J @ qdot,
                                     kp=gains.kp, kv=gains.kv)
        qddot = the_law.accelerate(ks, a_d - drift, qdot=qdot, dt=h)
        if not np.all(np.isfinite(qddot)):
            raise _NonFinite(t, qddot)
        return qddot, ks, r_d

    def plant(y: np.ndarray, qddot: np.ndarray) -> np.ndarray:
        qdot = y[n_p + 2:]
        return np.r_[kin.platform_rates(y[2], qdot), qdot[:2], qddot]

    def rates(t: float, y: np.ndarray, side: int = 1) -> tuple[np.ndarray, None, None]:
        return plant(y, law_at(t, y, side)[0]), None, None

    def record(t: float, y: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        qddot, ks, r_d = law_at(t, y, 1)
        ct = time.perf_counter() - t0
        rec.add(t, y[:n_p + 2], y[n_p + 2:].copy(), ks.position, r_d, ks.w, ks.w_arm, ct,
                dict(getattr(the_law, "last_info", {}) or {}))
        qddots.append(qddot)
        tick(t)  # a command's progress bar, if one is drawn (infra.progress)
        return qddot

    def finish(events: dict[str, Any]) -> SimulationResult:
        res = rec.result(params, events)
        res.extra["qddot"] = np.array(qddots, dtype=float).reshape(len(qddots), nq)
        return res

    y = np.r_[p0, 0.0, 0.0, v0]
    if default_compiled(compiled):
        why = ACC_ENGINE.why_not(form, integrator, law_given=law is not None)
        if why is None:
            res, why = ACC_ENGINE.run(rob, form, the_law, ref, y, times, inner, params, mode=mode, dt=h,
                                      kinematics=kin)
            if res is not None:
                return res.checked()
            the_law = make_acceleration_law(form, nq, robot=rob, **law_options, **extra)  # fresh events
        params["kernel"] = {"fallback": why}
    t, k = 0.0, 0
    try:
        if integrator == "rk4":
            for k in range(n_steps + 1):
                t = times[k]
                u = record(t, y)
                if k == n_steps:
                    break
                if mode == "sampled":  # q'' held over the step: the plant alone is integrated
                    held = lambda tt, yy, side=1, u=u: (plant(yy, u), None, None)  # noqa: E731
                    y_next = _rk4_step(held, [t, times[k + 1]], y, plant(y, u))
                    y_next[n_p + 2:] = y[n_p + 2:] + (times[k + 1] - t) * u
                    y = y_next
                else:
                    y = _rk4_step(rates, [t, *inner.get(k, ()), times[k + 1]], y, plant(y, u))
                if not np.all(np.isfinite(y)):
                    raise _NonFinite(times[k + 1], y)
        else:
            _adaptive(rates, record, y, ref, times, task.duration, integrator, rtol, atol, rec, finish)
    except _NonFinite as exc:
        msg = f"non-finite acceleration or state at t = {exc.t:.6g} s (step {k}): {exc.value}"
        raise SimulationError(msg, result=finish({"error": msg}), step=k, time=exc.t) from None
    except SolverError as exc:
        msg = f"QP solve failed at t = {t:.6g} s (step {k}): {exc}"
        raise SimulationError(msg, result=finish({"error": msg}), step=k, time=t) from exc
    if hasattr(the_law, "describe"):
        params["law"] = the_law.describe()
    return finish(dict(getattr(the_law, "events", {}) or {})).checked()


def _adaptive(rates: Any, record: Any, y: np.ndarray, ref: Reference, times: list[float], duration: float,
              integrator: str, rtol: float, atol: float, rec: _Recorder, finish: Any) -> None:
    """A scipy ``solve_ivp`` run, restarted at every velocity or acceleration jump, recorded on the grid."""
    from scipy.integrate import solve_ivp

    ends = [0.0, *ref.acceleration_breakpoints, duration]
    for a, b in zip(ends[:-1], ends[1:], strict=True):
        grid = [tk for tk in times if a <= tk < b] + ([b] if b == duration else [])
        sol = solve_ivp(lambda tt, yy, b=b: rates(tt, yy, -1 if tt >= b else 1)[0], (a, b), y, method=integrator,
                        t_eval=sorted({*grid, b}), rtol=rtol, atol=atol)
        for tk, yk in zip(sol.t, sol.y.T, strict=True):
            if tk in grid:
                record(float(tk), yk)
        if sol.status != 0:
            raise SimulationError(f"integrator {integrator} stopped at t = {sol.t[-1]:.6g} s: {sol.message}",
                                  result=finish({"error": sol.message}), step=len(rec.rows["t"]),
                                  time=float(sol.t[-1]))
        y = sol.y[:, -1]


def _anchored(task: Trajectory, r0: np.ndarray) -> Reference:
    """``task.reference(r0)`` as a :class:`Reference` (a plain closure wrapped; its acceleration is then
    the finite difference of its velocity)."""
    ref = task.reference(r0)
    if isinstance(ref, Reference):
        return ref
    return Reference(lambda t, side: ref(t), task.duration, breakpoints=tuple(task.breakpoints), has_path=False)
