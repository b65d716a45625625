"""Where the time of a control step and of a whole run goes, with the compiled kernels.

* :func:`control_steps`: one control step from Python along the paper's circle: the closed-form
  step (:class:`~wdcmm_qp.kernels.CompiledClosedForm`) split into the kernel call and the Python
  around it; the QP + DAQP step with box limits (``wdcmm_qp_limits``) split into the kernel call
  (kinematics, eq. (4), metric), the box and the QP build, the solver (DAQP's own setup + solve,
  and the backend wrapper), and the rest of the law (the project's certificate, bookkeeping);
  the steps whose eq. (4) lies inside the box (no solver call) and those with an active bound;
  the uncompiled steps for comparison.
  The same steps through the one-call compiled QP step (:class:`~wdcmm_qp.kernels.qp_control.CompiledQPStep`),
  split into the compiled call and the Python around it.
* :func:`runs`: the 30 s circle, compiled and not: wall time (the compiled runs are whole C loops).

Every number is a median (and p95) in microseconds, or seconds for whole runs (median of
``repeats``); GC off while timing single steps.
"""

from __future__ import annotations

import gc
import os
import time
import warnings
from typing import Any

import numpy as np


def _q(a: list[float] | np.ndarray, scale: float = 1e6) -> dict[str, float]:
    v = np.asarray(a, dtype=float) * scale
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95))}


def recorded_states(run: Any, task: Any, n: int) -> list[tuple[Any, ...]]:
    """``(p, q, qdot_{k-1}, r_d, v_d)`` at the first ``n`` recorded states of ``run`` along ``task``
    (qdot_{k-1} None at k = 0; the reference anchored at the run's first end-effector position)."""
    ref = task.reference(run.r[0])
    return [(np.r_[run.pose[k], run.q[k, 2:]], run.q[k], run.qdot[k - 1] if k else None, *ref(float(run.t[k])))
            for k in range(min(n, len(run.t)))]


def control_steps(robot: Any = None, *, n: int = 3001, duration: float = 30.0) -> dict[str, Any]:
    """Per-step times [us] at the first ``n`` steps of the circle of ``duration`` [s] (see module
    docstring)."""
    from ..formulation import load_formulation
    from ..kernels import CompiledClosedForm
    from ..kernels.qp_law import CompiledKinematics, CompiledQPLaw
    from ..kinematics import Kinematics
    from ..laws import make_law
    from ..robot import load_robot
    from ..simulator import simulate
    from ..trajectories import CircleTrajectory

    robot = robot if robot is not None else load_robot("wmsdm")
    kin = Kinematics(robot)
    task = CircleTrajectory(duration=duration)
    out: dict[str, Any] = {"load_average_start": os.getloadavg()[0]}
    gc_was = gc.isenabled()
    # closed form, along its own run
    run = simulate(robot, "wdcmm", task, kinematics=kin, compiled=True)
    P = np.hstack([run.pose, run.q[:, 2:]])[:n]
    ref = task.reference(run.r[0])
    R = [ref(float(t)) for t in run.t[:n]]
    cf = CompiledClosedForm(robot, "wdcmm")
    law_np = make_law(load_formulation("wdcmm"), robot.n_q)
    t_step, t_eval, t_np = [], [], []
    gc.disable()
    try:
        for k in range(len(P)):
            t0 = time.perf_counter()
            cf.step(P[k], R[k][0], R[k][1])
            t1 = time.perf_counter()
            cf._eval()
            t2 = time.perf_counter()
            ks = kin.evaluate(P[k])
            law_np(ks, R[k][1] + 20.0 * (R[k][0] - ks.position), q=run.q[k], qdot_prev=None)
            t3 = time.perf_counter()
            t_step.append(t1 - t0)
            t_eval.append(t2 - t1)
            t_np.append(t3 - t2)
    finally:
        if gc_was:
            gc.enable()
    out["closed_form"] = {"step": _q(t_step), "kernel": _q(t_eval),
                          "python": _q(np.array(t_step) - np.array(t_eval)), "uncompiled": _q(t_np),
                          "compiled": cf.compiled}
    # QP + DAQP with box limits, along its own run (the compiled loop: the Python loop's states to
    # ~1e-10, docs/performance.md, for a fraction of its time)
    name = "wdcmm_qp_limits"
    form = load_formulation(name)
    qrun = simulate(robot, name, task, kinematics=kin, compiled=True)
    ck = CompiledKinematics(robot, form, kin=kin)
    law_c = CompiledQPLaw(form, robot.n_q, robot=robot)
    law_p = make_law(form, robot.n_q, robot=robot)
    for law in (law_c, law_p):
        law.bind(dt=qrun.params["dt_s"])  # type: ignore[attr-defined]
    states = recorded_states(qrun, task, n)
    cols: dict[str, list[float]] = {k: [] for k in ("kernel", "law", "build", "solver_all", "solver_own",
                                                     "step", "step_inside", "step_active", "uncompiled")}
    gc.disable()
    try:
        for p, q, prev, r_d, v_d in states:
            t0 = time.perf_counter()
            cs = ck.evaluate(p)
            rp = v_d + form.lambda_p * (r_d - cs.position)
            t1 = time.perf_counter()
            law_c(cs, rp, q=q, qdot_prev=prev)
            t2 = time.perf_counter()
            ks = kin.evaluate(p)
            law_p(ks, v_d + form.lambda_p * (r_d - ks.position), q=q, qdot_prev=prev)
            t3 = time.perf_counter()
            info = law_c.last_info
            own = info["setup_time"] + info["solve_time"]
            cols["kernel"].append(t1 - t0)
            cols["law"].append(t2 - t1)
            cols["build"].append(info["build_time"])
            cols["solver_all"].append(own)
            if info["solver_status"] != "inside_box":
                cols["solver_own"].append(own)
            cols["step"].append(t2 - t0)
            cols["step_inside" if info["solver_status"] == "inside_box" else "step_active"].append(t2 - t0)
            cols["uncompiled"].append(t3 - t2)
    finally:
        if gc_was:
            gc.enable()
    # the same states through the one-call compiled step (kinematics, QP, DAQP, certificate in C)
    from ..kernels.qp_control import CompiledQPStep

    with warnings.catch_warnings():  # the deprecated class is the step's kernel through the same buffers
        warnings.simplefilter("ignore", DeprecationWarning)
        one = CompiledQPStep(robot, form, dt=qrun.params["dt_s"])
    c_step: list[float] = []
    c_call: list[float] = []
    gc.disable()
    try:
        for p, _, prev, r_d, v_d in states:
            t0 = time.perf_counter()
            one.step(p, r_d, v_d, prev)
            t1 = time.perf_counter()
            one._eval()
            c_step.append(t1 - t0)
            c_call.append(time.perf_counter() - t1)
    finally:
        if gc_was:
            gc.enable()
    out["qp_compiled_step"] = {"step": _q(c_step), "kernel": _q(c_call), "python": _q(np.array(c_step) - c_call),
                               "fallbacks": one.fallbacks}
    rest = np.array(cols["law"]) - np.array(cols["build"]) - np.array(cols.pop("solver_all"))
    out["qp_daqp_limits"] = {**{k: _q(v) for k, v in cols.items() if v}, "law_rest": _q(rest),
                             "compiled": ck.kernel.compiled,
                             "active_fraction": len(cols["step_active"]) / max(1, len(cols["step"]))}
    out["load_average_end"] = os.getloadavg()[0]
    return out


def runs(robot: Any = None, *, repeats: int = 3) -> dict[str, Any]:
    """Whole 30 s circle runs [s] (see module docstring)."""
    from ..kernels.functions import rk4_kernel
    from ..kinematics import Kinematics
    from ..robot import load_robot
    from ..simulator import simulate
    from ..trajectories import CircleTrajectory

    robot = robot if robot is not None else load_robot("wmsdm")
    kin = Kinematics(robot)
    task = CircleTrajectory()
    res: dict[str, Any] = {}
    for label, name, compiled in (("closed_form_compiled", "wdcmm", True), ("closed_form_python", "wdcmm", False),
                                  ("qp_limits_compiled", "wdcmm_qp_limits", True),
                                  ("qp_limits_python", "wdcmm_qp_limits", False)):
        walls, loops = [], []
        reps = repeats if compiled or label.startswith("closed") else 1
        for _ in range(reps):
            t0 = time.perf_counter()
            r = simulate(robot, name, task, kinematics=kin, compiled=compiled)
            walls.append(time.perf_counter() - t0)
            loops.append(float(np.sum(r.compute_time)))
        res[label] = {"wall_s": float(np.median(walls)), "steps": len(r.t),
                      "compute_time_sum_s": float(np.median(loops))}
    k = rk4_kernel(robot, (0, 1))
    res["closed_form_compiled"]["kernel_cached"] = k.cached
    return res


def report_lines(steps: dict[str, Any], whole: dict[str, Any] | None = None) -> list[str]:
    """Markdown tables of :func:`control_steps` and (if given) :func:`runs`, with the targets."""
    cf, qp = steps["closed_form"], steps["qp_daqp_limits"]
    one = steps.get("qp_compiled_step") or qp

    def mp(d: dict[str, float] | None) -> str:
        return "none" if d is None else f"{d['median']:.2f} / {d['p95']:.2f}"

    rows = [("closed form: whole step from Python (target <= 5 us median)", cf.get("step")),
            ("closed form: compiled kernel (kinematics + eq. (4))", cf.get("kernel")),
            ("closed form: Python around it (input/output copies)", cf.get("python")),
            ("closed form, uncompiled (Kinematics.evaluate + SVD law)", cf.get("uncompiled"))]
    if "python" in one:
        rows += [("QP + DAQP, box limits: one compiled call from Python (target <= 12 us median)", one["step"]),
                 ("QP one-call step: the compiled call (kinematics, QP data, box, DAQP, certificate)", one["kernel"]),
                 ("QP one-call step: Python around it", one["python"])]
    rows += [("QP + DAQP, box limits: step data compiled, lean law in Python", qp.get("step")),
             ("QP: steps with eq. (4) inside the box (no solve)", qp.get("step_inside")),
             (f"QP: steps with an active bound ({100 * qp.get('active_fraction', 0.0):.0f} % of the steps)",
              qp.get("step_active")),
             ("QP: compiled kernel (kinematics, eq. (4), metric)", qp.get("kernel")),
             ("QP: box + QP build", qp.get("build")),
             ("QP: DAQP's own setup + solve (steps with an active bound)", qp.get("solver_own")),
             ("QP: rest of the law (backend wrapper, certificate, bookkeeping)", qp.get("law_rest")),
             ("QP + DAQP, uncompiled step", qp.get("uncompiled"))]
    L = ["| per-step part | median / p95 [us] |", "|---|---|", *(f"| {what} | {mp(v)} |" for what, v in rows)]
    if whole:
        L += ["", "| 30 s circle (3001 RK4 steps) | wall [s] | sum of compute_time [s] |", "|---|---|---|"]
        targets = {"closed_form_compiled": " (target <= 0.05 s)", "qp_limits_compiled": " (target <= 0.4 s)"}
        for label, v in whole.items():
            L.append(f"| {label}{targets.get(label, '')} | {v['wall_s']:.3f} | {v['compute_time_sum_s']:.3f} |")
    return L + ["", *target_lines(steps, whole)]


def target_lines(steps: dict[str, Any], whole: dict[str, Any] | None = None) -> list[str]:
    """The targets of the compiled kernels next to this run's numbers, with the machine's load."""
    cf, qp = steps["closed_form"], steps["qp_daqp_limits"]
    one = steps.get("qp_compiled_step") or qp
    load = (f"load average {steps['load_average_start']:.2f} -> {steps['load_average_end']:.2f}, "
            f"{os.cpu_count()} cores" if "load_average_start" in steps else "load not recorded")

    def row(what: str, value: float, limit: float, unit: str, extra: str = "") -> str:
        verdict = "met" if value <= limit else "not met"
        return f"| {what} <= {limit:g} {unit} | {value:.3g} {unit}{extra} | {verdict} |"

    L = [f"Targets ({load}):", "", "| target | measured | verdict |", "|---|---|---|",
         row("closed-form control step, median", cf["step"]["median"], 5.0, "us",
             f" (p95 {cf['step']['p95']:.3g})"),
         row("QP + DAQP step with box limits, median", one["step"]["median"], 12.0, "us",
             f" (p95 {one['step']['p95']:.3g})")]
    if whole:
        for label, limit in (("closed_form_compiled", 0.05), ("qp_limits_compiled", 0.4)):
            if label in whole:
                L.append(row(f"30 s circle, {label}, wall", whole[label]["wall_s"], limit, "s"))
    return L
