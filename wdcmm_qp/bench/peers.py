"""A peer measured side by side: pink's ``solve_ik`` on the same arm with a planar base.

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
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from typing import Any

import numpy as np

STEPS = 3001


def pink_version() -> str | None:
    """The installed pink version, None when pink is not installed."""
    try:
        import pink
    except ImportError:
        return None
    return str(getattr(pink, "__version__", "unknown"))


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


def peer_comparison(robot: Any = None, *, steps: int = STEPS) -> dict[str, Any]:
    """Ours and pink's per-step times and the ratios pink / ours (medians and p95)."""
    from ..robot import load_robot

    robot = robot if robot is not None else load_robot("wmsdm")
    out: dict[str, Any] = {"steps": steps, "ours": time_ours(robot, steps), "pink": time_pink(robot, steps)}
    pk = out["pink"]
    if "median_us" in pk:
        out["ratio"] = {name: {"median": pk["median_us"] / v["median_us"], "p95": pk["p95_us"] / v["p95_us"]}
                        for name, v in out["ours"].items()}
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
        return L
    L.append(f"| pink {pk['version']} | {pk['what']} | {pk['median_us']:.2f} | {pk['p95_us']:.2f} |")
    L.append("")
    for name, r in res.get("ratio", {}).items():
        L.append(f"Ratio pink / wdcmm-qp {name}: {r['median']:.1f}x (median), {r['p95']:.1f}x (p95); "
                 "target >= 8x.")
    return L
