"""Peers measured side by side: pink's and mink's ``solve_ik`` on the same arm with a planar base.

Both controllers follow the paper's circle (paper section IV-A) for ``steps`` control steps of
dt = 0.01 s, each in its own closed loop, one after the other in the same process:

* **ours**: one control step of :class:`~wdcmm_qp.kernels.CompiledClosedForm` (kinematics + paper
  eq. (4) in generated C) at the state of the compiled run, for the shipped ``wdcmm``
  formulation; and, when the QP kernel is available, the QP + DAQP step with box limits.
* **pink** (``pin-pink``, the optional ``peers`` extra): the arm's URDF on a Pinocchio planar
  root joint (x, y, yaw: a holonomic base, the closest pink model of the platform), a
  ``FrameTask`` on the end-effector with position cost 1 and orientation cost 0 (a position task),
  a ``PostureTask`` of cost 1e-3 (posture regularisation), ``solve_ik(..., solver="daqp")``.
  Timed per step: ``configuration.update(q)`` (forward kinematics and Jacobians) + ``solve_ik``;
  the integration of q is outside the timed interval, as ours.

Times are medians and p95 over the steps [us]; the garbage collector is off while timing.

The diff-drive problem (:func:`diff_drive_comparison`): our ``Controller.step_to`` with the 0.3 /
4 rad/s box, pink's and mink's ``solve_ik`` on the same circle with the platform's no-slip
condition as an equality constraint and the same box (:mod:`.pink_peer`, :mod:`.mink_peer`),
interleaved step by step in one loop; a peer that is not installed is skipped with a line that says so.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .mink_peer import DT, mink_version
from .pink_peer import pink_version

STEPS = 3001
#: Wheel [rad/s] and arm joint [rad/s] speed bounds of the diff-drive problem.
WHEEL, JOINT = 4.0, 0.3
#: The position error is sampled every 50 steps up to this time [s] (the circle's first half).
HALF_S = 15.0


def _stats(ts: list[float]) -> dict[str, float]:
    a = np.asarray(ts) * 1e6
    return {"median_us": float(np.median(a)), "p95_us": float(np.percentile(a, 95)), "n": int(a.size)}


def _timed(fn: Callable[[int], Any], n: int) -> list[float]:
    ts = []
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for k in range(n):
            t0 = time.perf_counter()
            fn(k)
            ts.append(time.perf_counter() - t0)
    finally:
        if gc_was:
            gc.enable()
    return ts


def time_ours(robot: Any, steps: int) -> dict[str, Any]:
    """Our closed-form control step along the compiled run of the circle."""
    from ..formulation import load_formulation
    from ..kernels import CompiledClosedForm
    from ..simulator import simulate
    from ..trajectories import CircleTrajectory

    task = CircleTrajectory()
    run = simulate(robot, "wdcmm", task, compiled=True)
    n = min(steps, len(run.t))
    law = CompiledClosedForm(robot, load_formulation("wdcmm"))
    P = np.hstack([run.pose, run.q[:, 2:]])[:n]
    refs = [task.reference(run.r[0])(float(t)) for t in run.t[:n]]
    for k in range(min(50, n)):  # warm caches
        law.step(P[k], *refs[k])
    ts = _timed(lambda k: law.step(P[k], refs[k][0], refs[k][1]), n)
    return {"closed_form": {**_stats(ts), "compiled": law.compiled, "what": "kinematics + eq. (4), one call"}}


def time_pink(robot: Any, steps: int) -> dict[str, Any]:
    """pink's ``solve_ik`` step (see module docstring); ``{"skipped": reason}`` without pink."""
    version = pink_version()
    if version is None:
        return {"skipped": "pink is not installed (pip install 'wdcmm-qp[peers]')"}
    import pink
    import pinocchio as pin
    from pink.tasks import FrameTask, PostureTask

    from ..trajectories import CircleTrajectory

    task = CircleTrajectory()
    model = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelPlanar())
    data = model.createData()
    q = pin.neutral(model)
    q[:4] = [task.xy0[0], task.xy0[1], np.cos(task.phi0), np.sin(task.phi0)]
    q[4:] = task.theta0
    conf = pink.Configuration(model, data, q)
    ee = FrameTask(robot.ee_frame, position_cost=1.0, orientation_cost=0.0)
    posture = PostureTask(cost=1e-3)
    posture.set_target(q)
    start = conf.get_transform_frame_to_world(robot.ee_frame).copy()
    ref = task.reference(start.translation.copy())
    dt = 0.01
    target = start.copy()
    state = {"q": q}

    def step(k: int) -> None:
        conf.update(state["q"])
        target.translation = ref(k * dt)[0]
        ee.set_target(target)
        v = pink.solve_ik(conf, [ee, posture], dt, solver="daqp")
        state["v"] = v

    for k in range(min(50, steps)):
        step(k)
    state["q"] = q.copy()
    ts = []
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for k in range(steps):
            t0 = time.perf_counter()
            step(k)
            ts.append(time.perf_counter() - t0)
            state["q"] = pin.integrate(model, state["q"], state["v"] * dt)
    finally:
        if gc_was:
            gc.enable()
    err = float(np.linalg.norm(conf.get_transform_frame_to_world(robot.ee_frame).translation - ref(steps * dt)[0]))
    return {**_stats(ts), "version": version, "final_position_error_m": err,
            "what": "configuration.update + solve_ik (FrameTask position + PostureTask, DAQP)"}


def diff_drive_check(kin: Any, phi: float, w: np.ndarray) -> tuple[float, np.ndarray]:
    """The no-slip residual [m/s] of a velocity w = (x_C', y_C', phi', theta') at heading phi [rad],
    and the speeds (left, right wheel, theta') [rad/s] that realise it best.

    Independent of the peers' own constraint rows: the wheel speeds are the least-squares solution
    of ``kin.platform_rates(phi, .) = w`` (``kin`` a :class:`~wdcmm_qp.kinematics.Kinematics`: the
    platform map T(phi) of the robot model); the residual is what no wheel speeds can produce.
    """
    T = np.column_stack([kin.platform_rates(phi, e)[:3] for e in np.eye(2 + kin.n)[:2]])
    wheels, *_ = np.linalg.lstsq(T, w[:3], rcond=None)
    return float(np.linalg.norm(T @ wheels - w[:3])), np.r_[wheels, w[3:]]


class _OursBox:
    """``Controller.step_to`` with the box, its state integrated outside the timed interval."""

    def __init__(self, robot: Any, task: Any) -> None:
        from ..controller import Controller, Parameters, VelocityLimit
        from ..kinematics import Kinematics

        self.ctrl = Controller(robot, Parameters(nu=6.0, eta=0.01), solver="daqp",
                               limits=[VelocityLimit(wheel=WHEEL, joint=JOINT)])
        self.kin = self.ctrl.kinematics
        self.p = task.initial_p(robot.n_arm)
        self.ref = task.reference(Kinematics(robot).evaluate(self.p).position)
        self.q = np.r_[0.0, 0.0, self.p[3:]]
        self.qdot = np.zeros(2 + robot.n_arm)

    def solve(self, r_d: np.ndarray, rdot_d: np.ndarray) -> np.ndarray:
        self.qdot = self.ctrl.step_to(self.p, self.q, r_d, rdot_d).qdot
        return self.qdot

    def advance(self) -> None:
        self.p = self.p + DT * self.kin.platform_rates(self.p[2], self.qdot)
        self.q = np.r_[self.q[:2] + DT * self.qdot[:2], self.p[3:]]

    def ee_position(self) -> np.ndarray:
        return np.asarray(self.kin.evaluate(self.p).position)


def diff_drive_comparison(robot: Any = None, *, steps: int = STEPS) -> dict[str, Any]:
    """Ours, pink and mink on the diff-drive problem, interleaved step by step (module docstring).

    Per controller: wall and CPU (``time.process_time``) medians / p95 of one step [us], the largest
    end-effector position error up to :data:`HALF_S` (sampled every 50 steps) and the final one [m],
    the largest no-slip residual [m/s] and box excess [rad/s, 0 inside the box] of its velocities
    (:func:`diff_drive_check`); per peer also the ratios peer / ours. A peer that is not installed
    is ``{"skipped": reason}``.
    """
    from ..robot import load_robot
    from ..trajectories import CircleTrajectory

    robot = robot if robot is not None else load_robot("wmsdm")
    task = CircleTrajectory()
    makers: dict[str, tuple[str | None, Callable[[], Any]]] = {}
    from .mink_peer import MinkCircle
    from .pink_peer import PinkCircle

    makers["pink"] = (pink_version(), lambda: PinkCircle(robot, task, wheel=WHEEL, joint=JOINT))
    makers["mink"] = (mink_version(), lambda: MinkCircle(robot, task, wheel=WHEEL, joint=JOINT))
    out: dict[str, Any] = {"steps": steps, "dt_s": DT}
    ctl: dict[str, Any] = {"ours": _OursBox(robot, task)}
    for name, (version, make) in makers.items():
        if version is None:
            out[name] = {"skipped": f"{name} is not installed (pip install 'wdcmm-qp[peers]')"}
            continue
        ctl[name] = make()
        out[name] = {"version": version}
    ref = ctl["ours"].ref
    for name, c in list(ctl.items()):  # warm up, then start afresh
        for k in range(min(50, steps)):
            c.solve(*ref(k * DT))
            c.advance()
        ctl[name] = _OursBox(robot, task) if name == "ours" else makers[name][1]()
    wall: dict[str, list[float]] = {n: [] for n in ctl}
    cpu: dict[str, list[float]] = {n: [] for n in ctl}
    vel: dict[str, list[tuple[float, np.ndarray]]] = {n: [] for n in ctl}  # checked after the loop
    err = dict.fromkeys(ctl, 0.0)
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for k in range(steps):
            r_d, v_d = ref(k * DT)
            for name, c in ctl.items():
                c0, t0 = time.process_time(), time.perf_counter()
                c.solve(r_d, v_d)
                wall[name].append(time.perf_counter() - t0)
                cpu[name].append(time.process_time() - c0)
                vel[name].append((c.phi, c.world_v()) if name != "ours" else (0.0, c.qdot.copy()))
                c.advance()
                if (k + 1) % 50 == 0 and (k + 1) * DT <= HALF_S:  # sampled, outside the timed calls
                    err[name] = max(err[name], float(np.linalg.norm(c.ee_position() - ref((k + 1) * DT)[0])))
    finally:
        if gc_was:
            gc.enable()
    t_end = steps * DT
    kin = ctl["ours"].kin
    bound = np.r_[WHEEL, WHEEL, np.full(robot.n_arm, JOINT)]
    out["ours"] = {"what": "Controller.step_to (compiled kinematics + eq. (4) QP + DAQP, box)"}
    for name, c in ctl.items():
        cs = _stats(cpu[name])
        checks = [(0.0, w) if name == "ours" else diff_drive_check(kin, phi, w) for phi, w in vel[name]]
        out[name].update({**_stats(wall[name]), "cpu_median_us": cs["median_us"], "cpu_p95_us": cs["p95_us"],
                          "final_position_error_m": float(np.linalg.norm(c.ee_position() - ref(t_end)[0])),
                          "max_position_error_first_half_m": err[name],
                          "max_no_slip_residual_m_s": max(res for res, _ in checks),
                          "max_box_excess_rad_s": max(0.0, *(float(np.max(np.abs(sp) - bound)) for _, sp in checks))})
        if name != "ours":
            out[name]["what"] = "update + solve_ik (FrameTask + PostureTask, no-slip equality, box, DAQP)"
            o = out["ours"]
            out[name]["ratio"] = {"median": out[name]["median_us"] / o["median_us"],
                                  "p95": out[name]["p95_us"] / o["p95_us"],
                                  "cpu_median": out[name]["cpu_median_us"] / o["cpu_median_us"]}
    return out


def peer_comparison(robot: Any = None, *, steps: int = STEPS, diff_drive: bool = True) -> dict[str, Any]:
    """Ours and pink's per-step times and the ratios pink / ours (medians and p95); with ``diff_drive``
    also :func:`diff_drive_comparison` (ours, pink and mink on the diff-drive problem)."""
    from ..robot import load_robot

    robot = robot if robot is not None else load_robot("wmsdm")
    out: dict[str, Any] = {"steps": steps, "ours": time_ours(robot, steps), "pink": time_pink(robot, steps)}
    pk = out["pink"]
    if "median_us" in pk:
        out["ratio"] = {name: {"median": pk["median_us"] / v["median_us"], "p95": pk["p95_us"] / v["p95_us"]}
                        for name, v in out["ours"].items()}
    if diff_drive:
        out["diff_drive"] = diff_drive_comparison(robot, steps=steps)
    return out


def report_lines(res: dict[str, Any]) -> list[str]:
    """Markdown lines of :func:`peer_comparison`'s result."""
    L = [f"{res['steps']} control steps along the paper's circle, each controller in its own closed loop, "
         "one after the other in this process.", "",
         "| controller | computes | median [us] | p95 [us] |", "|---|---|---|---|"]
    for name, v in res["ours"].items():
        L.append(f"| wdcmm-qp {name} | {v['what']} | {v['median_us']:.2f} | {v['p95_us']:.2f} |")
    pk = res["pink"]
    if "skipped" in pk:
        L += ["", f"pink: skipped ({pk['skipped']})."]
    else:
        L.append(f"| pink {pk['version']} | {pk['what']} | {pk['median_us']:.2f} | {pk['p95_us']:.2f} |")
        L.append("")
        for name, r in res.get("ratio", {}).items():
            L.append(f"Ratio pink / wdcmm-qp {name}: {r['median']:.1f}x (median), {r['p95']:.1f}x (p95); "
                     "target >= 8x.")
    if res.get("diff_drive"):
        L += ["", *diff_drive_lines(res["diff_drive"])]
    return L


def diff_drive_lines(dd: dict[str, Any]) -> list[str]:
    """Markdown lines of :func:`diff_drive_comparison`'s result."""
    L = [f"Diff-drive problem (no-slip equality, {WHEEL:g} rad/s wheel / {JOINT:g} rad/s joint box): "
         f"{dd['steps']} steps of the circle, the three controllers interleaved step by step in one loop.", "",
         "| controller | computes | median [us] | p95 [us] | CPU median [us] | max error t <= 15 s [m] | "
         "final error [m] | max no-slip residual [m/s] | max box excess [rad/s] |",
         "|---|---|---|---|---|---|---|---|---|"]
    o = dd["ours"]
    L.append(f"| wdcmm-qp | {o['what']} | {o['median_us']:.2f} | {o['p95_us']:.2f} | {o['cpu_median_us']:.2f} | "
             f"{o['max_position_error_first_half_m']:.2e} | {o['final_position_error_m']:.2e} | "
             f"0 (wheel speeds are its variables) | {o['max_box_excess_rad_s']:.1e} |")
    notes = []
    for name in ("pink", "mink"):
        v = dd[name]
        if "skipped" in v:
            notes.append(f"{name}: skipped ({v['skipped']}).")
            continue
        L.append(f"| {name} {v['version']} | {v['what']} | {v['median_us']:.2f} | {v['p95_us']:.2f} | "
                 f"{v['cpu_median_us']:.2f} | {v['max_position_error_first_half_m']:.2e} | "
                 f"{v['final_position_error_m']:.2e} | "
                 f"{v['max_no_slip_residual_m_s']:.1e} | {v['max_box_excess_rad_s']:.1e} |")
        r = v["ratio"]
        notes.append(f"Ratio {name} / wdcmm-qp: {r['median']:.1f}x (median), {r['p95']:.1f}x (p95), "
                     f"{r['cpu_median']:.1f}x (CPU median); target >= 10x.")
    return [*L, "", *notes]
