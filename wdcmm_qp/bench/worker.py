"""One benchmark record, run in its own subprocess: a solver at a setting, given one form of the QP,
over one problem set.

For every problem i of the set, in sequence order (what a controller does each control step):

1. ``kinematics``: for a QP solver, one call of the compiled QP-data kernel
   (:class:`~wdcmm_qp.kernels.qp_law.CompiledKinematics`: g, J, xi, eq. (4) as ``G r' + n`` and
   the metric M); for a closed-form baseline ``Kinematics.evaluate(p_i)`` (J, xi, w) [timed];
2. ``build``: the limits' box at (q_i, qdot_{i-1}) and the QP of eq. (4) in the record's form
   (``settings.FORMS``) from the kernel's x4 and M: textbook, ``H = M``, ``f = -M x4`` (as
   :func:`~wdcmm_qp.qp.eq4.build_wdcmm_qp`), or deviation, ``H = M``, ``f = 0`` over the shifted box
   (as :func:`~wdcmm_qp.qp.eq4.build_wdcmm_step`, and the compiled QP law); by those functions
   themselves where the kernel flags a state it leaves to numpy [timed];
3. ``solve``: ``backend.solve(prob)`` [timed: wall time of the call; the backend's own
   ``setup_time`` / ``solve_time`` are recorded too].

``step`` = 1 + 2 + 3, measured as one interval. Cold start resets the backend before each
problem (outside the timed interval); warm start keeps one workspace for the whole sequence.
The garbage collector is off during the loop; one untimed solve on a separate backend instance
warms caches and lazy imports first. The returned x (x = x4 + d in the deviation form, before any
projection) is then compared with the set's reference (``settings.TOL_ACCURATE`` / ``TOL_EXACT``),
and put through the law's acceptance (:mod:`.acceptance`: projection into the box, then the step
certificate; timed separately as ``certify``, not part of ``step``). An acceleration-level set
(``meta["level"]``) is rebuilt as its own QP (:class:`.acc_sets.AccelerationSteps`: box (A8), QP (A7),
x4 its eq. (A5)); a baseline gives eq. (A5) as ``k_n (x4(r'_eff) - qdot)`` with its own eq. (4).
"""

from __future__ import annotations

import gc
import importlib
import math
import time
import traceback
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..qp.eq4 import WdcmmQP, build_wdcmm_step
from ..qp.problem import QPProblem
from ..qp.step_certificate import PRIMAL_TOL
from .acceptance import accept, reason_kinds, stationarity_tolerance
from .baselines import make_baseline
from .problem_set import load_set
from .settings import BASELINES, FORMS, TOL_ACCURATE, TOL_EXACT


def _make(job: dict[str, Any], n: int) -> Any:
    factory = job.get("factory")
    if factory:
        mod, attr = str(factory).split(":", 1)
        cls = getattr(importlib.import_module(mod), attr)
        return cls(n, settings=job["settings"], warm_start=job["warm_start"])
    from ..qp.backends import make_backend

    return make_backend(job["solver"], n, settings=job["settings"], warm_start=job["warm_start"])


def _stats(v: np.ndarray, *, scale: float = 1.0) -> dict[str, float | None]:
    v = np.asarray(v, dtype=float) * scale
    v = v[np.isfinite(v)]
    if not len(v):
        return {"median": None, "p95": None, "max": None}
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "max": float(np.max(v))}


def run_record(job: dict[str, Any]) -> dict[str, Any]:
    """Run one record; returns ``{"summary": {...}, "arrays": {...}}`` (failures are summaries too)."""
    from ..formulation import load_formulation
    from ..kinematics import Kinematics
    from ..qp.limits import parse_limits
    from ..robot import load_robot

    t_wall = time.perf_counter()
    ps = load_set(job["set_path"])
    a = ps.arrays
    m = ps.meta
    N = len(ps)
    nq = int(m["n_q"])
    robot = load_robot(m["robot"])
    kin = Kinematics(robot)
    form = load_formulation(m["formulation"])
    ck = None
    limits = parse_limits(form.tables.get("limits"), robot.n_arm, robot=robot)
    nu, eta, Lam, dt = float(m["nu"]), float(m["eta"]), np.array(m["Lambda"]), float(m["dt_s"])
    stat_tol = stationarity_tolerance(form.tables)
    acc_steps = None
    if m.get("level") == "acceleration":
        from .acc_sets import AccelerationSteps

        acc_steps = AccelerationSteps(m, form)
    solver = job["solver"]
    qp_form = job.get("form", next(iter(FORMS)))
    base = {"n_problems": N, "form": qp_form}
    baseline = solver in BASELINES
    if not baseline and qp_form not in FORMS:
        return {"summary": {**base, "status": "config_error", "message": f"unknown QP form {qp_form!r}; "
                            f"valid: {list(FORMS)}"}, "arrays": {}}
    if baseline:
        step_fn = make_baseline(solver, nu=nu, eta=eta, Lambda=Lam)
        backend: Any = None
        desc: dict[str, Any] = {"name": solver, "exact": True, "warm_start": False, "settings": {}}
        row_tol = PRIMAL_TOL
    else:
        try:
            backend = _make(job, nq)
            warm_up = _make({**job, "warm_start": False}, nq)
        except ConfigError as exc:
            return {"summary": {**base, "status": "config_error", "message": str(exc)}, "arrays": {}}
        desc = backend.describe()
        row_tol = max(PRIMAL_TOL, float(backend.tolerance))
        from ..kernels.qp_law import CompiledKinematics

        eq4 = form if acc_steps is None else acc_steps.eq4_formulation()  # (A5) is eq. (4) at r'_eff
        ck = CompiledKinematics(robot, eq4.with_params(nu=nu, eta=eta, Lambda=tuple(Lam)), kin=kin)

    def box(i: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        if acc_steps is not None:
            return acc_steps.box(a["qdot_prev"][i])
        if not limits.any:
            return None, None
        prev = ps.qdot_prev(i)
        lb, ub = limits.box(a["qj"][i], prev, dt)
        if np.any(lb > ub):
            lb, ub = limits.box(a["qj"][i], None, dt, with_acceleration=False)
        return lb, ub

    def x4_and_metric(i: int, ks: Any, rp: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None
                      ) -> tuple[np.ndarray, np.ndarray]:
        """x4 (eq. (4); eq. (A5) for an acceleration-level set) and the metric M, from the kernel's data
        unless it leaves the state to numpy."""
        if acc_steps is not None:
            qd, kn = a["qdot_prev"][i], acc_steps.kn
            if ks.degenerate:
                st = acc_steps.step(ks.J, ks.xi, rp, qd, lb, ub)
                return st.x4, st.M
            # eq. (A5) from the kernel's eq. (4) at r'_eff = J qdot + rp / k_n
            return kn * (ks.G @ (ks.J @ qd + rp / kn) + ks.n - qd), ks.M
        if ks.degenerate:
            st = build_wdcmm_step(ks.J, ks.xi, rp, nu=nu, eta=eta, Lambda=Lam)
            return st.x4, st.M
        return ks.G @ rp + ks.n, ks.M

    def step_of(x4: np.ndarray, M: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None) -> WdcmmQP:
        """The step's deviation-form QP (the one the law certifies), as build_wdcmm_step makes it."""
        prob = QPProblem(M, np.zeros(nq), None if lb is None else lb - x4, None if ub is None else ub - x4,
                         reference=np.zeros(nq))
        return WdcmmQP(prob, x4, M, lb, ub)

    def build(i: int, ks: Any, rp: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None
              ) -> tuple[QPProblem, Any]:
        """(problem handed to the solver, its deviation-form step or what makes it: (x4, M))."""
        x4, M = x4_and_metric(i, ks, rp, lb, ub)
        if qp_form == "deviation":
            step = step_of(x4, M, lb, ub)
            return step.problem, step
        return QPProblem(M, -(M @ x4), lb, ub), (x4, M)

    def closed_form(i: int, J: np.ndarray, xi: np.ndarray, rp: np.ndarray) -> tuple[np.ndarray, float, float]:
        if acc_steps is not None:  # eq. (A5): the eq. (4) baseline at r'_eff, then k_n (x - qdot)
            qd, kn = a["qdot_prev"][i], acc_steps.kn
            x, b_t, s_t = step_fn(J, xi, J @ qd + rp / kn)
            return kn * (x - qd), b_t, s_t
        return step_fn(J, xi, rp)

    # untimed warm-up on problem 0
    if baseline:
        closed_form(0, a["J"][0], a["xi"][0], a["r_prime"][0])
    else:
        warm_up.solve(build(0, ck.evaluate(a["p"][0]), a["r_prime"][0], *box(0))[0])  # type: ignore[union-attr]
    cols = {k: np.full(N, np.nan) for k in ("kin", "build", "call", "step", "setup", "solve", "iters", "cert")}
    X = np.full((N, nq), np.nan)
    ok = np.zeros(N, bool)
    seen: list[tuple[Any, Any, tuple[Any, Any]]] = []  # (kinematic state, step, box) per problem, for acceptance
    statuses: dict[str, int] = {}
    rebuild = 0.0
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for i in range(N):
            if backend is not None and not job["warm_start"]:
                backend.reset()
            p, rp = a["p"][i], a["r_prime"][i]
            t0 = time.perf_counter()
            ks = kin.evaluate(p) if ck is None else ck.evaluate(p)
            t1 = time.perf_counter()
            if baseline:
                x, b_t, s_t = closed_form(i, ks.J, ks.xi, rp)
                t3 = time.perf_counter()
                t2 = t3 - s_t
                cols["setup"][i], cols["solve"][i] = 0.0, s_t
                X[i] = x
                ok[i] = bool(np.all(np.isfinite(x)))
                st = "solved"
                seen.append((ks, None, (None, None)))
            else:
                assert backend is not None  # a solver record (not a baseline) always has one
                lb, ub = box(i)
                prob, step = build(i, ks, rp, lb, ub)
                t2 = time.perf_counter()
                sol = backend.solve(prob)
                t3 = time.perf_counter()
                cols["setup"][i], cols["solve"][i] = sol.setup_time, sol.solve_time
                if sol.iterations is not None:
                    cols["iters"][i] = sol.iterations
                if sol.x is not None:
                    X[i] = step.x4 + np.asarray(sol.x, dtype=float) if qp_form == "deviation" else sol.x
                ok[i] = bool(sol.success and sol.x is not None)
                st = sol.status
                rebuild = max(rebuild, float(np.max(np.abs(prob.H - a["P"][i]))))
                seen.append((ks, step, (lb, ub)))
            statuses[st] = statuses.get(st, 0) + 1
            cols["kin"][i], cols["build"][i] = t1 - t0, t2 - t1
            cols["call"][i], cols["step"][i] = t3 - t2, t3 - t0
    finally:
        if gc_was:
            gc.enable()
    err = np.full(N, np.inf)
    viol = np.full(N, np.inf)
    kkt = np.full(N, np.inf)
    certified = np.zeros(N, bool)
    acc_viol = np.full(N, np.nan)
    cert_stat = np.full(N, np.nan)
    cert_eq4 = np.full(N, np.nan)
    acc_err = np.full(N, np.nan)  # error of the accepted (projected) answer
    reasons: dict[str, int] = {}
    for i in range(N):
        ks, step, (lb, ub) = seen[i]
        t0 = time.perf_counter()
        if step is None and acc_steps is not None:  # a closed-form baseline: the step's QP as the law builds it
            step = acc_steps.step(ks.J, ks.xi, a["r_prime"][i], a["qdot_prev"][i], lb, ub)
        elif step is None:
            step = build_wdcmm_step(ks.J, ks.xi, a["r_prime"][i], nu=nu, eta=eta, Lambda=Lam, lb=lb, ub=ub)
        elif not isinstance(step, WdcmmQP):
            step = step_of(step[0], step[1], lb, ub)
        fin_i = bool(np.all(np.isfinite(X[i])))
        e4 = None if acc_steps is not None else {"J": ks.J, "xi": ks.xi, "r_prime": a["r_prime"][i], "nu": nu,
                                                 "eta": eta, "Lambda": Lam}
        acc = accept(step, X[i] if fin_i else None, success=bool(ok[i]), stationarity_tol=stat_tol, row_tol=row_tol,
                     eq4=e4)
        cols["cert"][i] = time.perf_counter() - t0
        certified[i], acc_viol[i] = acc.certified, acc.accepted_violation
        cert_stat[i], cert_eq4[i] = acc.stationarity, acc.eq4_distance
        for kind in reason_kinds(acc.reason):
            reasons[kind] = reasons.get(kind, 0) + 1
        if not fin_i:
            continue
        prob = ps.problem(i)
        ref = a["x_ref"][i]
        scale = max(1.0, float(np.max(np.abs(ref))))
        err[i] = float(np.max(np.abs(X[i] - ref))) / scale
        if acc.x is not None:
            acc_err[i] = float(np.max(np.abs(acc.x - ref))) / scale
        viol[i] = prob.bound_violation(X[i])
        kkt[i] = prob.kkt_residual(X[i])
    acc_ok = ok & (err <= TOL_ACCURATE) & (viol <= TOL_ACCURATE)
    exact = ok & (err <= TOL_EXACT) & (viol <= TOL_EXACT)
    fin = np.isfinite(err)

    def cmax(v: np.ndarray) -> float | None:
        v = v[certified & np.isfinite(v)]
        return float(np.max(v)) if len(v) else None

    def fmax(v: np.ndarray) -> float | None:
        v = v[np.isfinite(v)]
        return float(np.max(v)) if len(v) else None

    summary = {
        **base, "status": "ok", "message": "", "backend": desc,
        "solver_success_rate": float(np.mean(ok)),
        "success_rate_accurate": float(np.mean(acc_ok)), "success_rate_exact": float(np.mean(exact)),
        "success_rate_certified": float(np.mean(certified)), "stationarity_tol": stat_tol,
        "accepted_bound_violation_max": cmax(acc_viol), "raw_bound_violation_max_certified": cmax(viol),
        "accepted_err_max": cmax(acc_err),
        "cert_stationarity_max": fmax(cert_stat), "cert_eq4_distance_max": fmax(cert_eq4),
        "cert_fail_reasons": reasons,
        "solve_us": _stats(cols["call"], scale=1e6), "backend_solve_us": _stats(cols["solve"], scale=1e6),
        "setup_us": _stats(cols["setup"], scale=1e6), "build_us": _stats(cols["build"], scale=1e6),
        "kinematics_us": _stats(cols["kin"], scale=1e6), "step_us": _stats(cols["step"], scale=1e6),
        "certify_us": _stats(cols["cert"], scale=1e6),
        "err_max": float(np.max(err)) if N else None, "err_median": float(np.median(err)) if N else None,
        "bound_violation_max": float(np.max(viol)) if N else None,
        "kkt_max": float(np.max(kkt)) if N else None,
        "iterations": _stats(cols["iters"]), "statuses": statuses,
        "n_no_solution": int(np.count_nonzero(~fin)), "rebuild_max_abs_diff": rebuild,
        "wall_s": time.perf_counter() - t_wall,
    }
    for k, v in list(summary.items()):
        if isinstance(v, float) and not math.isfinite(v):
            summary[k] = str(v)
    arrays = {"x": X, "ok": ok, "err": err, "viol": viol, "kkt": kkt, "certified": certified,
              "acc_viol": acc_viol, "acc_err": acc_err, "cert_stat": cert_stat, "cert_eq4": cert_eq4,
              **{f"{k}_s": v for k, v in cols.items()}}
    return {"summary": summary, "arrays": arrays}


def child_main(job: dict[str, Any], conn: Any) -> None:
    """Subprocess entry: run the record and send the outcome back through ``conn``."""
    try:
        out = run_record(job)
    except Exception as exc:  # an unexpected error in the harness or the backend: a failed record
        out = {"summary": {"status": "error", "message": f"{type(exc).__name__}: {exc}",
                           "traceback": traceback.format_exc(limit=8)}, "arrays": {}}
    conn.send(out)
    conn.close()
