"""Per-step time of the tracking-first and time-scaled QP laws against the weighted QP law (DAQP).

Target: the tracking-first QP step stays within 3x the plain (weighted) QP step, median and p95.

The states are recorded from a weighted-QP run (``wdcmm_qp_limits`` / ``scheme1_qp_limits``:
|theta-dot| <= 0.3 rad/s, |phi-dot| <= 4 rad/s, DAQP) of the paper's circle and V, so the limits
bind where they bind in practice. At every recorded state, in one run, the same inputs go to

* ``closed form``: eq. (4) (``wdcmm`` / ``scheme1``, no limits);
* ``weighted``: the QP law ``*_qp_limits``;
* ``tracking-first``: ``*_qp_priority_limits`` (stages solved only where eq. (4) breaks a limit
  or the damper);
* ``time-scaled``: ``*_qp_timescaled_limits`` through ``.step(ks, tangent, feedback, q=...,
  qdot_prev=...)``, with the path's tangent and feedback at tau = t (the weighted run does not lag);

all with DAQP; and the two priority laws once more without their ``[damper]`` row (``(no
damper)``), the weighted law having none. The weighted run drives the arm far below the damper's
floor (0.5 w_arm(0)) on some states, where the damper row cannot be met inside the box: there the
priority laws fail (``tracking stage: infeasible``, a SolverError under ``[fallback] policy =
"raise"``); their own runs never reach such states. Failures are counted per law, and the times
are compared over the states where every law succeeded.

Timed: the law call only (kinematics evaluated beforehand, timed separately). Each pass calls the
six laws state by state, in a rotated order; a state's time is its median over the passes; then
median and p95 over the states. GC off while timing. Ratios to the weighted law, of the medians
and of the p95s, over all those states and over the states where a limit binds (eq. (4) breaks a
bound of the box, so the priority laws solve their stages), plus the median of the per-state
ratios; and the same from each state's fastest pass (timing noise only adds). ``--profile``:
cProfile of the tracking-first law where it solves its stages.

Run: python benchmarks/priority_step.py [--repeats 7] [--stride 1] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import io
import os
import platform
import pstats
import time
from typing import Any

import numpy as np

import wdcmm_qp as w
from wdcmm_qp.errors import SolverError
from wdcmm_qp.laws import make_law

RUNS = (("circle", 2), ("circle", 1), ("v", 2), ("v", 1))
NAMES = {2: ("wdcmm", "wdcmm_qp"), 1: ("scheme1", "scheme1_qp")}
LAWS = ("closed form", "weighted", "tracking-first", "time-scaled", "tracking-first (no damper)",
        "time-scaled (no damper)")
PRIORITY = ("tracking-first", "time-scaled", "tracking-first (no damper)", "time-scaled (no damper)")


class _Capture:
    """Wraps the weighted law; keeps every call's state (4 per RK4 step, the first is the recorded one)."""

    def __init__(self, law: Any) -> None:
        self.law, self.calls = law, []

    def __call__(self, ks: Any, r_prime: np.ndarray, *, q: Any = None, qdot_prev: Any = None) -> np.ndarray:
        self.calls.append((ks, np.array(r_prime), np.array(q), None if qdot_prev is None else np.array(qdot_prev)))
        return self.law(ks, r_prime, q=q, qdot_prev=qdot_prev)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.law, name)


def record_states(robot: Any, kin: Any, task_name: str, scheme: int, stride: int) -> dict[str, Any]:
    """The recorded states of the weighted-QP run, with what each law needs."""
    cf, qp = NAMES[scheme]
    task = w.make_task(task_name)
    law = _Capture(make_law(w.load_formulation(f"{qp}_limits"), robot.n_q, robot=robot, solver="daqp"))
    res = w.simulate(robot, f"{qp}_limits", task, kinematics=kin, law=law)
    rec = law.calls[0::4]
    assert len(rec) == len(res.t), "unexpected number of law calls"
    p0 = np.r_[res.pose[0], res.q[0, 2:]]
    ref = task.reference(kin.evaluate(p0).position)
    lam = w.load_formulation(f"{qp}_limits").lambda_p
    states = []
    for k in range(0, len(res.t), stride):
        ks, rp, q, prev = rec[k]
        r_d, tangent = ref.path(float(res.t[k]))
        feedback = lam * (r_d - ks.position)
        if not np.allclose(tangent + feedback, rp, rtol=0, atol=1e-9):  # the same inputs, split
            raise AssertionError(f"path tangent + feedback != r' at t = {res.t[k]}")
        states.append({"ks": ks, "rp": rp, "q": q, "prev": prev, "tangent": tangent, "feedback": feedback,
                       "p": np.r_[res.pose[k], res.q[k, 2:]]})
    laws = {"closed form": make_law(w.load_formulation(cf), robot.n_q, robot=robot)}
    for label, suffix in (("weighted", "limits"), ("tracking-first", "priority_limits"),
                          ("time-scaled", "timescaled_limits")):
        form = w.load_formulation(f"{qp}_{suffix}")
        laws[label] = make_law(form, robot.n_q, robot=robot, solver="daqp")
        if label != "weighted":
            plain = form.with_params(tables={k: v for k, v in form.tables.items() if k != "damper"})
            laws[f"{label} (no damper)"] = make_law(plain, robot.n_q, robot=robot, solver="daqp")
    h = float(res.params["dt_s"])
    for law_ in laws.values():
        if hasattr(law_, "bind"):
            law_.bind(dt=h)
        damper = getattr(law_, "damper", None)
        if damper is not None:
            damper.w_arm0 = rec[0][0].w_arm  # w_arm(0) of the run
    return {"states": states, "laws": laws, "name": f"{task_name} / Scheme {scheme}"}


def call(label: str, law: Any, s: dict[str, Any]) -> None:
    if label.startswith("time-scaled"):
        law.step(s["ks"], s["tangent"], s["feedback"], q=s["q"], qdot_prev=s["prev"])
    elif label == "closed form":
        law(s["ks"], s["rp"])
    else:
        law(s["ks"], s["rp"], q=s["q"], qdot_prev=s["prev"])


def time_run(run: dict[str, Any], repeats: int) -> dict[str, Any]:
    states, laws = run["states"], run["laws"]
    n = len(states)
    T = {lb: np.full((repeats, n), np.nan) for lb in LAWS}  # wall time
    C = {lb: np.full((repeats, n), np.nan) for lb in LAWS}  # CPU time of this thread
    bound = {lb: np.zeros(n, bool) for lb in LAWS}
    failed = {lb: np.zeros(n, bool) for lb in LAWS}
    for s in states[:20]:  # warm-up: caches, lazy imports, solver workspaces
        for lb in LAWS:
            try:
                call(lb, laws[lb], s)
            except SolverError:
                pass
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for r in range(repeats):
            order = LAWS[r % len(LAWS):] + LAWS[:r % len(LAWS)]
            for i, s in enumerate(states):
                for lb in order:
                    law = laws[lb]
                    c0 = time.thread_time()
                    t0 = time.perf_counter()
                    fail = False
                    try:
                        call(lb, law, s)
                    except SolverError:
                        fail = True
                    t1 = time.perf_counter()
                    C[lb][r, i] = time.thread_time() - c0
                    T[lb][r, i] = t1 - t0
                    if r == 0 and lb != "closed form":
                        failed[lb][i] = fail
                        info = law.last_info
                        if lb == "weighted":  # a bound active at the weighted QP's solution
                            bound[lb][i] = bool(np.isnan(info.get("cert_eq4_distance", 0.0)))
                        else:  # eq. (4) breaks a limit or the damper: the stages were solved (failed there)
                            bound[lb][i] = fail or info.get("solver_status") != "closed form feasible"
    finally:
        if gc_was:
            gc.enable()
    t_kin = []
    for s in states:
        t0 = time.perf_counter()
        run["kin"].evaluate(s["p"])
        t_kin.append(time.perf_counter() - t0)
    return {"T": {lb: v * 1e6 for lb, v in T.items()}, "C": {lb: v * 1e6 for lb, v in C.items()},
            "bound": bound, "failed": failed,
            "kin": np.array(t_kin) * 1e6, "n": n}


def _stats(v: np.ndarray) -> tuple[float, float]:
    return float(np.median(v)), float(np.percentile(v, 95))


def _ratios(t: dict[str, np.ndarray], lb: str, ok: np.ndarray, b: np.ndarray) -> str:
    """``median | p95 | limit binds: median | p95`` of t[lb] / t["weighted"] over the states ok."""
    m, p = _stats(t[lb][ok])
    wm, wp = _stats(t["weighted"][ok])
    out = f" {m / wm:.2f} | {p / wp:.2f} |"
    if (ok & b).any():
        bm, bp = _stats(t[lb][ok & b])
        wbm, wbp = _stats(t["weighted"][ok & b])
        return out + f" {bm / wbm:.2f} | {bp / wbp:.2f} |"
    return out + " - | - |"


def report(name: str, res: dict[str, Any]) -> list[str]:
    # per state: the median over the passes (wall and CPU time), and the fastest pass (wall)
    t = {lb: np.median(v, axis=0) for lb, v in res["T"].items()}
    c = {lb: np.median(v, axis=0) for lb, v in res["C"].items()}
    tmin = {lb: np.min(v, axis=0) for lb, v in res["T"].items()}
    b = res["bound"]["tracking-first (no damper)"]  # eq. (4) breaks a bound of the box
    km, kp = _stats(res["kin"])
    L = [f"### {name}: {res['n']} states; eq. (4) breaks a limit at {100 * b.mean():.1f}%; a bound active at the "
         f"weighted QP's solution at {100 * res['bound']['weighted'].mean():.1f}%; eq. (4) breaks a limit or the "
         f"damper at {100 * res['bound']['tracking-first'].mean():.1f}%", "",
         "| law | failed states | wall median [us] | wall p95 [us] | CPU median [us] | CPU p95 [us] | "
         "limit binds: CPU median [us] | limit binds: CPU p95 [us] | wall median of each pass (min-max) [us] |",
         "|---|---|---|---|---|---|---|---|---|"]
    for lb in LAWS:
        ok = ~res["failed"][lb]
        m, p = _stats(t[lb][ok])
        cm, cp = _stats(c[lb][ok])
        bm, bp = _stats(c[lb][ok & b]) if (ok & b).any() else (float("nan"), float("nan"))
        pm = np.median(res["T"][lb][:, ok], axis=1)
        L.append(f"| {lb} | {int((~ok).sum())} | {m:.1f} | {p:.1f} | {cm:.1f} | {cp:.1f} | {bm:.1f} | {bp:.1f} | "
                 f"{np.median(pm):.1f} ({min(pm):.1f}-{max(pm):.1f}) |")
    L.append(f"| (kinematics, not in the law times; wall) | | {km:.1f} | {kp:.1f} | | | | | |")
    L += ["", "| ratio (states both laws succeeded at) | states | wall: median | p95 | limit binds: median | p95 | "
          "CPU: median | p95 | limit binds: median | p95 | wall, fastest pass: median | p95 | limit binds: median | "
          "p95 |", "|" + "---|" * 14]
    for lb in PRIORITY:
        ok = ~res["failed"][lb] & ~res["failed"]["weighted"]
        L.append(f"| {lb} / weighted | {ok.sum()} |" + _ratios(t, lb, ok, b) + _ratios(c, lb, ok, b)
                 + _ratios(tmin, lb, ok, b))
    slow = {lb: float(np.mean(res["T"][lb] > 3000.0)) for lb in ("weighted", "tracking-first (no damper)")}
    L += ["", "Calls over 3 ms (wall; preemption on the shared machine): " + ", ".join(
        f"{lb} {100 * v:.1f}%" for lb, v in slow.items()) + "."]
    return L + [""]


#: (file suffix, function) -> what it is, for the profile's breakdown
PARTS = {
    ("resolution.py", "wdcmm_velocity"): "eq. (4), x4 (stable closed form: SVDs)",
    ("resolution.py", "damped_term"): "  damped least-squares terms (inside x4; the time-scaled law calls them "
                                      "directly)",
    ("eq4.py", "metric"): "metric M (SVD, eigvalsh)",
    ("law.py", "_limits_box"): "limits' box",
    ("damper.py", "row"): "damper row",
    ("priority.py", "feasible"): "is x4 feasible?",
    ("priority.py", "tracking_stage"): "build stage 1 (tracking)",
    ("priority.py", "wdcmm_stage"): "build stage 2 (WDCMM)",
    ("priority.py", "progress_stage"): "build the progress stage",
    ("eq4.py", "build_wdcmm_step"): "build the weighted QP (x4 and M inside)",
    ("law.py", "_solve"): "solve + project + certify, per stage (the next two are inside it)",
    ("base.py", "solve"): "  DAQP, through the backend",
    ("step_certificate.py", "certify"): "  step certificate (KKT with NNLS multipliers)",
    ("law.py", "_info"): "bookkeeping (last_info)",
}


def profile(run: dict[str, Any], label: str, passes: int = 3) -> str:
    """Where the CPU time of a law goes (cProfile, cumulative per law call) on the states where
    it solves its stages and succeeds."""
    law = run["laws"][label]
    states = []
    for s in run["states"]:
        if _feasible(run["laws"]["weighted"], s):
            continue
        try:
            call(label, law, s)
        except SolverError:
            continue
        states.append(s)
    pr = cProfile.Profile(time.thread_time)  # CPU time: the shared machine's preemption left out
    pr.enable()
    for _ in range(passes):
        for s in states:
            call(label, law, s)
    pr.disable()
    st = pstats.Stats(pr, stream=io.StringIO())
    raw: dict[Any, Any] = st.stats  # type: ignore[attr-defined]
    n_calls = passes * len(states)
    total = sum(ct for (f, _, fn), (_, _, _, ct, _) in raw.items() if fn == "call" and f.endswith("priority_step.py"))
    L = [f"{label}: {len(states)} states x {passes} passes (cProfile on CPU time; its overhead inflates every "
         "part)", "",
         "| part | calls per step | cumulative [us per step] | share of the step |", "|---|---|---|---|"]
    for (suffix, fn), what in PARTS.items():
        hits = [(nc, ct) for (f, _, name), (_, nc, _, ct, _) in raw.items() if name == fn and f.endswith(suffix)]
        if hits:
            nc, ct = sum(h[0] for h in hits), sum(h[1] for h in hits)
            L.append(f"| {what} | {nc / n_calls:.2f} | {1e6 * ct / n_calls:.1f} | {100 * ct / total:.0f}% |")
    L.append(f"| whole step | 1 | {1e6 * total / n_calls:.1f} | 100% |")
    return "\n".join(L)


def _feasible(weighted: Any, s: dict[str, Any]) -> bool:
    from wdcmm_qp.qp.priority import feasible
    from wdcmm_qp.resolution import wdcmm_velocity

    x4 = wdcmm_velocity(s["ks"].J, s["ks"].xi, s["rp"], nu=weighted.nu, eta=weighted.eta, Lambda=weighted.Lambda)
    lb, ub, _ = weighted.box(s["q"], s["prev"])
    return feasible(x4, lb, ub, None)


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="passes over the states (default 7)")
    ap.add_argument("--stride", type=int, default=1, help="use every k-th recorded state (default 1: all)")
    ap.add_argument("--profile", action="store_true", help="also profile the tracking-first law (cProfile)")
    args = ap.parse_args()
    from importlib.metadata import version

    robot = w.load_robot()
    kin = w.Kinematics(robot)
    print(f"# {time.strftime('%Y-%m-%d %H:%M')}; CPU {_cpu()}, {os.cpu_count()} cores; load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())} (before); Python {platform.python_version()}, "
          f"numpy {np.__version__}, daqp {version('daqp')}, wdcmm-qp {w.__version__}; repeats {args.repeats}, "
          f"stride {args.stride}\n")
    pooled: dict[str, Any] = {"T": {lb: [] for lb in LAWS}, "C": {lb: [] for lb in LAWS},
                              "bound": {lb: [] for lb in LAWS},
                              "failed": {lb: [] for lb in LAWS}, "kin": [], "n": 0}
    runs = []
    for task_name, scheme in RUNS:
        t0 = time.perf_counter()
        run = record_states(robot, kin, task_name, scheme, args.stride)
        run["kin"] = kin
        res = time_run(run, args.repeats)
        runs.append(run)
        print("\n".join(report(run["name"], res)))
        print(f"(recorded and timed in {time.perf_counter() - t0:.0f} s)\n", flush=True)
        for lb in LAWS:
            pooled["T"][lb].append(res["T"][lb])
            pooled["C"][lb].append(res["C"][lb])
            pooled["bound"][lb].append(res["bound"][lb])
            pooled["failed"][lb].append(res["failed"][lb])
        pooled["kin"].append(res["kin"])
        pooled["n"] += res["n"]
    for k in ("T", "C"):
        pooled[k] = {lb: np.concatenate(v, axis=1) for lb, v in pooled[k].items()}
    for k in ("bound", "failed"):
        pooled[k] = {lb: np.concatenate(v) for lb, v in pooled[k].items()}
    pooled["kin"] = np.concatenate(pooled["kin"])
    print("\n".join(report("all four runs pooled", pooled)))
    print(f"load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    if args.profile:
        print("\n## Where the time goes: circle / Scheme 2, states where the law solves its stages\n")
        for label in ("weighted", "tracking-first", "tracking-first (no damper)", "time-scaled (no damper)"):
            print(profile(runs[0], label), "\n")


if __name__ == "__main__":
    main()
