"""``report.md`` and the PNG plots of a benchmark run (from results.json and the record arrays).

Numbers pooled over several sets are pooled over their problems (each problem counts once);
latencies are reported as median, p95 and max, success rates separately (no shifted geometric
mean, no single score).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ..infra.files import atomic_write_text
from ..infra.numbers import fmt_number, fmt_percent
from .settings import BASELINES, HIGH_ACCURACY, ROUTING_NOTES, SETTINGS, TOL_ACCURATE, TOL_EXACT


def _load(out: Path, rec: dict[str, Any]) -> dict[str, np.ndarray] | None:
    p = rec.get("arrays")
    if not p or not (out / p).exists():
        return None
    with np.load(out / p) as z:
        return {k: z[k] for k in z.files}


_fmt = partial(fmt_number, missing="-")
_pct = partial(fmt_percent, digits=1, missing="-")


def _label(rec: dict[str, Any]) -> str:
    return f"{rec['solver']} / {rec['setting']} / {'warm' if rec['warm_start'] else 'cold'}"


class Pool:
    """Per-problem arrays of several records (same solver x setting x start) concatenated."""

    def __init__(self, out: Path, recs: list[dict[str, Any]]) -> None:
        self.recs = recs
        self.arrays: dict[str, np.ndarray] = {}
        parts: dict[str, list[np.ndarray]] = {}
        self.n_fail_records = 0
        self.n_problems_failed_records = 0
        for r in recs:
            a = _load(out, r) if r.get("status") == "ok" else None
            if a is None:
                self.n_fail_records += 1
                self.n_problems_failed_records += int(r.get("n_problems") or 0)
                continue
            for k in ("call_s", "step_s", "err", "viol", "ok", "iters_s", "setup_s", "build_s", "kin_s"):
                parts.setdefault(k, []).append(a[k])
        self.arrays = {k: np.concatenate(v) for k, v in parts.items()}

    @property
    def n(self) -> int:
        return int(len(self.arrays.get("err", []))) + self.n_problems_failed_records

    def rate(self, tol: float) -> float | None:
        if self.n == 0:
            return None
        if not self.arrays:
            return 0.0
        a = self.arrays
        good = a["ok"].astype(bool) & (a["err"] <= tol) & (a["viol"] <= tol)
        return float(np.count_nonzero(good)) / self.n

    def q(self, key: str, p: float, scale: float = 1e6) -> float | None:
        v = self.arrays.get(key)
        if v is None:
            return None
        v = v[np.isfinite(v)]
        if not len(v):
            return None
        return float(np.percentile(v, p) * scale) if p < 100 else float(np.max(v) * scale)

    def max(self, key: str) -> float | None:
        v = self.arrays.get(key)
        return None if v is None or not len(v) else float(np.max(v))

    def median(self, key: str) -> float | None:
        v = self.arrays.get(key)
        return None if v is None or not len(v) else float(np.median(v))


def _group(records: list[dict[str, Any]], variant: str) -> dict[tuple[str, str, bool], list[dict[str, Any]]]:
    g: dict[tuple[str, str, bool], list[dict[str, Any]]] = {}
    for r in records:
        if r.get("variant") != variant or r.get("status") == "not_applicable":
            continue
        g.setdefault((r["solver"], r["setting"], bool(r["warm_start"])), []).append(r)
    return g


HEAD = ("| solver / setting / start | problems | solver ok | accurate (<=1e-6) | eq.(4)-exact (<=1e-9) | "
        "solve median / p95 / max [us] | control step median / p95 [us] | max err | median err | "
        "max bound viol. [rad/s] | iters median |")
SEP = "|" + "---|" * 11


def _row(label: str, pool: Pool) -> str:
    a = pool.arrays
    ok_rate = (float(np.count_nonzero(a["ok"])) / pool.n) if a else 0.0
    it = pool.median("iters_s") if a and np.any(np.isfinite(a["iters_s"])) else None
    if it is not None and not np.isfinite(it):
        it = None
    if a and np.any(np.isfinite(a["iters_s"])):
        v = a["iters_s"][np.isfinite(a["iters_s"])]
        it = float(np.median(v))
    fails = f" ({pool.n_fail_records} record(s) failed)" if pool.n_fail_records else ""
    return (f"| {label}{fails} | {pool.n} | {_pct(ok_rate)} | {_pct(pool.rate(TOL_ACCURATE))} | "
            f"{_pct(pool.rate(TOL_EXACT))} | {_fmt(pool.q('call_s', 50))} / {_fmt(pool.q('call_s', 95))} / "
            f"{_fmt(pool.q('call_s', 100))} | {_fmt(pool.q('step_s', 50))} / {_fmt(pool.q('step_s', 95))} | "
            f"{_fmt(pool.max('err'))} | {_fmt(pool.median('err'))} | {_fmt(pool.max('viol'))} | {_fmt(it)} |")


def _sort_key(item: tuple[tuple[str, str, bool], Pool]) -> tuple[float, float]:
    _, pool = item
    r = pool.rate(TOL_EXACT) or 0.0
    ra = pool.rate(TOL_ACCURATE) or 0.0
    med = pool.q("step_s", 50) or 1e12
    return (-(r + ra), med)


def headline(out: Path, data: dict[str, Any], variant: str, *, constrained: bool) -> tuple[list[str], dict]:
    """Table rows pooled over the unconstrained (or the constrained) sets, and the pools."""
    recs = [r for r in data["records"].values() if bool(r.get("constrained")) == constrained]
    pools = {k: Pool(out, v) for k, v in _group(recs, variant).items()}
    rows = [HEAD, SEP]
    for (s, st, w), pool in sorted(pools.items(), key=_sort_key):
        rows.append(_row(f"{s} / {st} / {'warm' if w else 'cold'}", pool))
    return rows, pools


def exactness_verdict(pools_u: dict, pools_c: dict, cond_max: float, cond_med: float) -> list[str]:
    lines = []
    exact, accurate, inexact = [], [], []
    for (s, st, w), pool in sorted(pools_u.items()):
        if st != "default" or w or s in BASELINES:
            continue
        pc = pools_c.get((s, st, w))
        re = min(pool.rate(TOL_EXACT) or 0.0, (pc.rate(TOL_EXACT) if pc else 1.0) or 0.0)
        ra = min(pool.rate(TOL_ACCURATE) or 0.0, (pc.rate(TOL_ACCURATE) if pc else 1.0) or 0.0)
        emax = max(pool.max("err") or 0.0, (pc.max("err") or 0.0) if pc else 0.0)
        if re >= 1.0:
            exact.append(f"{s} (max err {_fmt(emax)})")
        elif ra >= 1.0:
            accurate.append(f"{s} (max err {_fmt(emax)}, exact on {_pct(re)})")
        else:
            inexact.append(f"{s} (max err {_fmt(emax)}, accurate on {_pct(ra)}, exact on {_pct(re)})")
    lines.append(f"* **Exact enough for eq. (4) at their defaults** (every problem of every set within "
                 f"{TOL_EXACT:g}, cold start): {', '.join(exact) or 'none'}.")
    lines.append(f"* **Accurate (<= {TOL_ACCURATE:g}) but not eq.(4)-exact at defaults**: "
                 f"{', '.join(accurate) or 'none'}.")
    lines.append(f"* **Not accurate at defaults** (some problem off by more than {TOL_ACCURATE:g}): "
                 f"{', '.join(inexact) or 'none'}.")
    lines.append("")
    lines.append(f"Why: the Hessian H = J^T J + eta^2 Lambda^2 (+ N_A) of Scheme 2 has cond(H) ~ {_fmt(cond_med)} "
                 f"(max {_fmt(cond_max)}) along the sets: with eta = 0.01 the arm directions are damped by only "
                 "eta^2 = 1e-4 against the O(1) task directions. A solver that stops when its KKT residuals are "
                 "below eps leaves an error in x of up to about cond(H) * eps / ||H|| in the weakly damped "
                 "directions, so interior-point and first-order solvers at their default tolerances "
                 "(1e-3 .. 1e-8) miss eq. (4) by far more than rounding. Active-set and direct solvers "
                 "(DAQP, quadprog, the closed forms) factor the reduced system exactly and land at rounding "
                 "(~cond(H) * 1e-16). Scheme 1 (eta = 0) has cond(H) ~ 1e2-1e3 and is easier for every solver.")
    names = {k[0].removeprefix("qpsolvers:") for k in list(pools_u) + list(pools_c)}
    notes = [f"* {n}: {t}." for n, t in ROUTING_NOTES.items() if n in names]
    if notes:
        lines += ["", "Caveats:", *notes]
    return lines


def _step_stats(pool: Pool) -> tuple[float | None, float | None]:
    return pool.q("step_s", 50), pool.q("step_s", 95)


def closed_form_vs_daqp(pools_u: dict, pools_c: dict) -> tuple[list[str], dict[str, Any]]:
    """The target: QP + DAQP control step <= 2x the closed-form step (same sets, same run)."""
    cf = pools_u.get(("closed_form_pinv", "default", False))
    dq = None
    for name in ("daqp", "qpsolvers:daqp"):
        dq = dq or pools_u.get((name, "default", False))
    lines: list[str] = []
    info: dict[str, Any] = {}
    if cf is None or dq is None:
        return ["(closed_form_pinv or daqp default cold not in this run)"], info
    cm, cp = _step_stats(cf)
    dm, dp = _step_stats(dq)
    info = {"closed_form_median_us": cm, "closed_form_p95_us": cp, "daqp_median_us": dm, "daqp_p95_us": dp,
            "ratio_median": dm / cm if cm and dm else None, "ratio_p95": dp / cp if cp and dp else None,
            "daqp_name": dq.recs[0]["solver"]}
    lines += ["| control step (kinematics + build + solve), unconstrained sets | median [us] | p95 [us] |",
              "|---|---|---|",
              f"| closed form eq. (4) (numpy pinv, laws.wdcmm_velocity) | {_fmt(cm)} | {_fmt(cp)} |",
              f"| QP + DAQP ({info['daqp_name']}, default, cold) | {_fmt(dm)} | {_fmt(dp)} |",
              f"| ratio QP+DAQP / closed form | {_fmt(info['ratio_median'])} | {_fmt(info['ratio_p95'])} |"]
    r = info["ratio_median"]
    if r is not None:
        verdict = "met" if r <= 2.0 and (info["ratio_p95"] or 0) <= 2.0 else "NOT met"
        lines.append("")
        lines.append(f"Target \"the QP formulation with DAQP costs at most 2x the closed-form step per "
                     f"control step\": **{verdict}** on this machine (median ratio {_fmt(r)}, p95 ratio "
                     f"{_fmt(info['ratio_p95'])}).")
    return lines, info


def plots(out: Path, pools: dict[tuple[str, str, bool], Pool]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    # latency distribution per solver: default, cold, all sets pooled
    items = [(k, p) for k, p in sorted(pools.items()) if k[1] == "default" and not k[2] and "call_s" in p.arrays]
    if items:
        fig, ax = plt.subplots(figsize=(8, 0.45 * len(items) + 1.5))
        data = [np.maximum(p.arrays["call_s"] * 1e6, 1e-3) for _, p in items]
        ax.boxplot(data, orientation="horizontal", whis=(5, 95), showfliers=False)
        for i, d in enumerate(data, start=1):
            ax.plot([np.max(d)], [i], "k|", ms=8)
        ax.set_yticks(range(1, len(items) + 1), [k[0] for k, _ in items])
        ax.set_xscale("log")
        ax.set_xlabel("solve time per QP [us] (box: quartiles, whiskers: p5-p95, |: max)")
        ax.set_title("Latency per solver, default settings, cold start, all sets")
        fig.tight_layout()
        fig.savefig(out / "latency.png", dpi=110)
        plt.close(fig)
        files.append("latency.png")
    pts = [(k, p) for k, p in sorted(pools.items()) if "call_s" in p.arrays]
    if pts:
        fig, ax = plt.subplots(figsize=(8, 6))
        markers = {("default", False): "o", ("high_accuracy", False): "s", ("default", True): "^",
                   ("high_accuracy", True): "D"}
        names = sorted({k[0] for k, _ in pts})
        cmap = plt.get_cmap("tab20")
        for k, p in pts:
            x = p.q("call_s", 50)
            if x is None:
                continue
            y = max(p.max("err") or 0.0, 1e-17)
            ax.scatter([x], [y], marker=markers.get((k[1], k[2]), "x"), color=cmap(names.index(k[0]) % 20),
                       label=f"{k[0]} / {k[1]} / {'warm' if k[2] else 'cold'}", s=45)
        ax.axhline(TOL_ACCURATE, ls="--", c="gray", lw=0.8)
        ax.axhline(TOL_EXACT, ls=":", c="gray", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("median solve time [us]")
        ax.set_ylabel("max error vs reference, ||x - x*||_inf / max(1, ||x*||_inf)")
        ax.set_title("Accuracy vs time (all sets); dashed 1e-6, dotted 1e-9")
        ax.legend(fontsize=6, ncol=2, loc="best")
        fig.tight_layout()
        fig.savefig(out / "accuracy_vs_time.png", dpi=110)
        plt.close(fig)
        files.append("accuracy_vs_time.png")
    return files


def write_report(out: Path, data: dict[str, Any], *, variant: str,
                 log: Callable[[str], None] | None = None) -> Path:
    """Write ``<out>/report.md`` and the plots; also print the headline to ``log``."""
    out = Path(out)
    run = data["runs"][-1]
    env = run["environment"]
    sets = {k: v for k, v in data["sets"].items() if v.get("variant") == variant}
    L: list[str] = [f"# QP solver benchmark for the WDCMM control step ({variant})", ""]
    L.append(f"Date {env['date']}; CPU {env['cpu']}, {env['cores']} cores; Python {env['python']}; "
             f"records run one at a time, each in its own subprocess. Elapsed (last invocation, incl. set "
             f"generation): {data.get('elapsed_s_last_run', 0):.1f} s.")
    L.append("")
    L.append("Versions: " + ", ".join(f"{k} {v}" for k, v in sorted(env["versions"].items())) + ".")
    L.append("")
    L.append(f"BLAS: {env['blas']}. Thread variables: {env['thread_env'] or 'none set'}.")
    L += ["", "## Method", "",
          "* Problem sets: the QPs a controller meets at every recorded step (RK4, dt = 0.01 s) of the "
          "paper's circle and V tasks, with Scheme 2 (nu = 6, eta = 0.01) and Scheme 1 (eta = 0), without and "
          "with the limits of the shipped `*_qp_limits` / `*_qp_accel` formulations (box on qdot). Saved in "
          "`sets/` (npz, format version + SHA-256 checksum) and reusable.",
          "* Reference: unconstrained sets, eq. (4) in closed form (SVD pseudo-inverses); constrained sets, "
          "an exact active-set solve (quadprog, then a primal-dual active-set re-solve of the reduced system "
          "until the active set is stable and KKT-verified). Their KKT residuals are in the set table.",
          f"* Error: err = ||x - x*||_inf / max(1 rad/s, ||x*||_inf). Accurate: solver success and err <= "
          f"{TOL_ACCURATE:g} and bound violation <= {TOL_ACCURATE:g} rad/s; eq.(4)-exact: the same with "
          f"{TOL_EXACT:g}.",
          "* Times: solve = wall time of `backend.solve` (incl. the wrapper: for `qpsolvers:` backends the "
          "qpsolvers conversion); control step = kinematics (CasADi `Kinematics.evaluate`) + box + "
          "`build_wdcmm_qp` + solve, measured as one interval on the same sequence. GC off, one untimed warm-up "
          "solve. Cold start: backend reset before each problem; warm start: workspace kept across the sequence.",
          "* Settings: " + "; ".join(f"`{k}`: {v}" for k, v in SETTINGS.items()) + ". High-accuracy option names: "
          + "; ".join(f"{s}: {', '.join(o) or '(none, exact)'}" for s, o in HIGH_ACCURACY.items()) + ".",
          "* Baselines (unconstrained sets only): closed_form_pinv (eq. (4) as the law computes it), "
          "closed_form_lstsq (stacked least squares), closed_form_cholesky (H x = -f by Cholesky).", ""]
    L += ["## Problem sets", "",
          "| set | description | problems | cond(H) median / max | steps with an active bound | reference | "
          "ref. max KKT residual | ref. max bound viol. | median ||x*||_inf [rad/s] |", "|" + "---|" * 9]
    for s in sets.values():
        L.append(f"| {s['name']} | {s['description']} | {s['n_problems']} | {_fmt(s['cond_H']['median'])} / "
                 f"{_fmt(s['cond_H']['max'])} | {_pct(s['active_fraction'])} | "
                 f"{', '.join(f'{m} x{c}' for m, c in s['reference'].items())} | {_fmt(s['ref_kkt_max'])} | "
                 f"{_fmt(s['ref_viol_max'])} | {_fmt(s['x_ref_inf']['median'])} |")
    rows_u, pools_u = headline(out, data, variant, constrained=False)
    rows_c, pools_c = headline(out, data, variant, constrained=True)
    L += ["", "## Headline: unconstrained sets (eq. (4) itself)", "", *rows_u,
          "", "## Headline: box-constrained sets (velocity / acceleration limits)", "", *rows_c]
    s2 = [s for s in sets.values() if s["eta"] > 0]
    cmax = max((s["cond_H"]["max"] for s in s2), default=float("nan"))
    cmed = float(np.median([s["cond_H"]["median"] for s in s2])) if s2 else float("nan")
    L += ["", "## Which solvers are exact enough for eq. (4)", "", *exactness_verdict(pools_u, pools_c, cmax, cmed)]
    cf_lines, cf_info = closed_form_vs_daqp(pools_u, pools_c)
    L += ["", "## Control step: closed form vs QP + DAQP (same run, same sequence)", "", *cf_lines]
    data["closed_form_vs_daqp"] = cf_info
    # per set details
    L += ["", "## Per set", ""]
    for s in sets.values():
        recs = [r for r in data["records"].values() if r.get("variant") == variant and r["set"] == s["name"]]
        L += [f"### {s['name']} ({s['n_problems']} problems)", "",
              "| solver / setting / start | status | accurate | exact | solve med / p95 / max [us] | "
              "setup med [us] | build med [us] | kinematics med [us] | step med / p95 / max [us] | max err | "
              "max viol. | iters med / max |",
              "|" + "---|" * 12]
        for r in sorted(recs, key=lambda r: (r["solver"], r["setting"], r["warm_start"])):
            if r.get("status") != "ok":
                L.append(f"| {_label(r)} | {r.get('status')}: {r.get('message', '')[:120]} |" + " |" * 10)
                continue
            sv, st, it = r["solve_us"], r["step_us"], r["iterations"]
            L.append(f"| {_label(r)} | ok | {_pct(r['success_rate_accurate'])} | {_pct(r['success_rate_exact'])} | "
                     f"{_fmt(sv['median'])} / {_fmt(sv['p95'])} / {_fmt(sv['max'])} | "
                     f"{_fmt(r['setup_us']['median'])} | {_fmt(r['build_us']['median'])} | "
                     f"{_fmt(r['kinematics_us']['median'])} | {_fmt(st['median'])} / {_fmt(st['p95'])} / "
                     f"{_fmt(st['max'])} | {_fmt(r['err_max'])} | {_fmt(r['bound_violation_max'])} | "
                     f"{_fmt(it['median'])} / {_fmt(it['max'])} |")
        L.append("")
    fails = [r for r in data["records"].values() if r.get("variant") == variant
             and r.get("status") not in ("ok", "not_applicable")]
    L += ["## Failed records (crash, timeout, rejected settings)", ""]
    L += [f"* {r['key']}: {r['status']}: {r.get('message', '')}" for r in fails] or ["none"]
    kt = data.get("kinematics_timing")
    if kt:
        L += ["", "## Kinematics evaluation (CasADi graph vs generated C vs Pinocchio)", "",
              f"{kt['repeats']} evaluations cycling through {kt['n_states']} states of the first set. "
              f"Code generation + compile: {_fmt(kt.get('codegen_build_s'))} s. Max |J - J_graph|: "
              f"{kt['max_abs_J_difference_vs_graph']}.", "",
              "| variant | computes | median [us] | p95 [us] | max [us] |", "|---|---|---|---|---|"]
        for name, v in kt["variants"].items():
            L.append(f"| {name} | {v['computes']} | {_fmt(v['median_us'])} | {_fmt(v['p95_us'])} | "
                     f"{_fmt(v['max_us'])} |")
        if "codegen_error" in kt:
            L.append(f"\nCode generation failed: {kt['codegen_error']}")
    peer_lines: list[str] = []
    if data.get("peers"):
        from .peers import report_lines

        peer_lines = report_lines(data["peers"])
        L += ["", "## Peer: pink solve_ik on the same arm with a planar base (same run)", "", *peer_lines]
    if data.get("step_profile"):
        from .step_profile import report_lines as step_lines

        L += ["", "## Per-step breakdown with the compiled kernels (along the paper's circle)", "",
              *step_lines(data["step_profile"])]
    all_pools = {k: Pool(out, v) for k, v in _group(list(data["records"].values()), variant).items()}
    files = plots(out, all_pools)
    L += ["", "## Plots", ""] + [f"![{f}]({f})" for f in files]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(L) + "\n")
    if log is not None:
        log("\n".join(["", "Unconstrained sets:", *rows_u, "", "Constrained sets:", *rows_c, "", *cf_lines, "",
                       *peer_lines, "", f"report: {path}"]))
    return path
