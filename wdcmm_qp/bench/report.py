"""``report.md`` and the PNG plots of a benchmark run (from results.json and the record arrays).

Numbers pooled over several sets are pooled over their problems (each problem counts once);
latencies are reported as median, p95 and max, success rates separately (no shifted geometric
mean, no single score). Rows are solver / setting / start / QP form; the law's acceptance
(certified rate, bound violation of the accepted answers) is in :mod:`.report_certificate`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..infra.files import atomic_savefig, atomic_write_text
from .pools import Key, Pool, fmt, form_of, group, label, pct, record_label
from .report_certificate import certificate_section
from .settings import BASELINE_FORM, BASELINES, FORMS, HIGH_ACCURACY, ROUTING_NOTES, SETTINGS, TOL_ACCURATE, TOL_EXACT

HEAD = ("| solver / setting / start / form | problems | solver ok | accurate (<=1e-6) | eq.(4)-exact (<=1e-9) | "
        "certified (law's check) | solve median / p95 / max [us] | control step median / p95 [us] | max err | "
        "median err | max bound viol. raw [rad/s] | max bound viol. accepted [rad/s] | iters median |")
SEP = "|" + "---|" * 13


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
    return (f"| {label}{fails} | {pool.n} | {pct(ok_rate)} | {pct(pool.rate(TOL_ACCURATE))} | "
            f"{pct(pool.rate(TOL_EXACT))} | {pct(pool.certified_rate())} | {fmt(pool.q('call_s', 50))} / "
            f"{fmt(pool.q('call_s', 95))} / {fmt(pool.q('call_s', 100))} | {fmt(pool.q('step_s', 50))} / "
            f"{fmt(pool.q('step_s', 95))} | {fmt(pool.max('err'))} | {fmt(pool.median('err'))} | "
            f"{fmt(pool.max('viol'))} | {fmt(pool.accepted_violation())} | {fmt(it)} |")


def _sort_key(item: tuple[Key, Pool]) -> tuple[float, float]:
    _, pool = item
    r = pool.rate(TOL_EXACT) or 0.0
    ra = pool.rate(TOL_ACCURATE) or 0.0
    med = pool.q("step_s", 50) or 1e12
    return (-(r + ra), med)


def headline(out: Path, data: dict[str, Any], variant: str, *, constrained: bool) -> tuple[list[str], dict]:
    """Table rows pooled over the unconstrained (or the constrained) sets, and the pools."""
    recs = [r for r in data["records"].values() if bool(r.get("constrained")) == constrained]
    pools = {k: Pool(out, v) for k, v in group(recs, variant).items()}
    rows = [HEAD, SEP]
    for key, pool in sorted(pools.items(), key=_sort_key):
        rows.append(_row(label(key), pool))
    return rows, pools


def _exactness_lists(pools_u: dict, pools_c: dict, form: str) -> list[str]:
    exact, accurate, inexact = [], [], []
    for (s, st, w, f), pool in sorted(pools_u.items()):
        if st != "default" or w or s in BASELINES or f != form:
            continue
        pc = pools_c.get((s, st, w, f))
        re = min(pool.rate(TOL_EXACT) or 0.0, (pc.rate(TOL_EXACT) if pc else 1.0) or 0.0)
        ra = min(pool.rate(TOL_ACCURATE) or 0.0, (pc.rate(TOL_ACCURATE) if pc else 1.0) or 0.0)
        emax = max(pool.max("err") or 0.0, (pc.max("err") or 0.0) if pc else 0.0)
        if re >= 1.0:
            exact.append(f"{s} (max err {fmt(emax)})")
        elif ra >= 1.0:
            accurate.append(f"{s} (max err {fmt(emax)}, exact on {pct(re)})")
        else:
            inexact.append(f"{s} (max err {fmt(emax)}, accurate on {pct(ra)}, exact on {pct(re)})")
    return [f"* **Exact enough for eq. (4) at their defaults** (every problem of every set within "
            f"{TOL_EXACT:g}, cold start): {', '.join(exact) or 'none'}.",
            f"* **Accurate (<= {TOL_ACCURATE:g}) but not eq.(4)-exact at defaults**: {', '.join(accurate) or 'none'}.",
            f"* **Not accurate at defaults** (some problem off by more than {TOL_ACCURATE:g}): "
            f"{', '.join(inexact) or 'none'}."]


def exactness_verdict(pools_u: dict, pools_c: dict, cond_max: float, cond_med: float) -> list[str]:
    lines = []
    for form in FORMS:
        if any(k[3] == form for k in pools_u):
            lines += [f"{form.capitalize()} form ({FORMS[form]}):", "", *_exactness_lists(pools_u, pools_c, form), ""]
    lines.append(f"Why: the Hessian H = J^T J + eta^2 Lambda^2 (+ N_A) of Scheme 2 has cond(H) ~ {fmt(cond_med)} "
                 f"(max {fmt(cond_max)}) along the sets: with eta = 0.01 the arm directions are damped by only "
                 "eta^2 = 1e-4 against the O(1) task directions. A solver that stops when its KKT residuals are "
                 "below eps leaves an error in x of up to about cond(H) * eps / ||H|| in the weakly damped "
                 "directions, so interior-point and first-order solvers at their default tolerances "
                 "(1e-3 .. 1e-8) miss eq. (4) by far more than rounding. Active-set and direct solvers "
                 "(DAQP, quadprog, the closed forms) factor the reduced system exactly and land at rounding "
                 "(~cond(H) * 1e-16). Scheme 1 (eta = 0) has cond(H) ~ 1e2-1e3 and is easier for every solver. "
                 "This is the textbook form; in the deviation form the unconstrained answer is d = 0, which a "
                 "solver meets whatever cond(H), so the error there is the constrained steps' only.")
    names = {k[0].removeprefix("qpsolvers:") for k in list(pools_u) + list(pools_c)}
    notes = [f"* {n}: {t}." for n, t in ROUTING_NOTES.items() if n in names]
    if notes:
        lines += ["", "Caveats:", *notes]
    return lines


def _step_stats(pool: Pool) -> tuple[float | None, float | None]:
    return pool.q("step_s", 50), pool.q("step_s", 95)


def closed_form_vs_daqp(pools_u: dict, pools_c: dict) -> tuple[list[str], dict[str, Any]]:
    """The target: QP + DAQP control step <= 2x the closed-form step (same sets, same run)."""
    cf = pools_u.get(("closed_form_pinv", "default", False, BASELINE_FORM))
    dq = dd = None
    for name in ("daqp", "qpsolvers:daqp"):
        dq = dq or pools_u.get((name, "default", False, "textbook"))
        dd = dd or pools_u.get((name, "default", False, "deviation"))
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
              f"| closed form eq. (4) (numpy pinv, laws.wdcmm_velocity) | {fmt(cm)} | {fmt(cp)} |",
              f"| QP + DAQP ({info['daqp_name']}, default, cold, textbook form) | {fmt(dm)} | {fmt(dp)} |",
              f"| ratio QP+DAQP / closed form | {fmt(info['ratio_median'])} | {fmt(info['ratio_p95'])} |"]
    if dd is not None:
        vm, vp = _step_stats(dd)
        info.update(daqp_deviation_median_us=vm, daqp_deviation_p95_us=vp,
                    ratio_deviation_median=vm / cm if cm and vm else None,
                    ratio_deviation_p95=vp / cp if cp and vp else None)
        lines[-1:-1] = [f"| QP + DAQP (default, cold, deviation form, as the law solves it) | {fmt(vm)} | {fmt(vp)} |"]
        lines.append(f"| ratio QP+DAQP (deviation form) / closed form | {fmt(info['ratio_deviation_median'])} | "
                     f"{fmt(info['ratio_deviation_p95'])} |")
    r = info["ratio_median"]
    if r is not None:
        verdict = "met" if r <= 2.0 and (info["ratio_p95"] or 0) <= 2.0 else "NOT met"
        lines.append("")
        lines.append(f"Target \"the QP formulation with DAQP costs at most 2x the closed-form step per "
                     f"control step\": **{verdict}** on this machine (median ratio {fmt(r)}, p95 ratio "
                     f"{fmt(info['ratio_p95'])}).")
    return lines, info


def plots(out: Path, pools: dict[Key, Pool]) -> list[str]:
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
        ax.set_yticks(range(1, len(items) + 1),
                      [k[0] if k[3] == BASELINE_FORM else f"{k[0]} ({k[3]})" for k, _ in items])
        ax.set_xscale("log")
        ax.set_xlabel("solve time per QP [us] (box: quartiles, whiskers: p5-p95, |: max)")
        ax.set_title("Latency per solver, default settings, cold start, all sets")
        fig.tight_layout()
        atomic_savefig(fig, out / "latency.png", dpi=110)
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
            c = cmap(names.index(k[0]) % 20)
            ax.scatter([x], [y], marker=markers.get((k[1], k[2]), "x"), s=45, label=label(k), edgecolors=c,
                       facecolors="none" if k[3] == "deviation" else c)
        ax.axhline(TOL_ACCURATE, ls="--", c="gray", lw=0.8)
        ax.axhline(TOL_EXACT, ls=":", c="gray", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("median solve time [us]")
        ax.set_ylabel("max error vs reference, ||x - x*||_inf / max(1, ||x*||_inf)")
        ax.set_title("Accuracy vs time (all sets; hollow: deviation form); dashed 1e-6, dotted 1e-9")
        ax.legend(fontsize=6, ncol=2, loc="best")
        fig.tight_layout()
        atomic_savefig(fig, out / "accuracy_vs_time.png", dpi=110)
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
          "build of the record's QP form + solve, measured as one interval on the same sequence. GC off, one "
          "untimed warm-up solve. Cold start: backend reset before each problem; warm start: workspace kept "
          "across the sequence.",
          "* QP forms (same metric M, same minimizer): " + "; ".join(f"`{k}`: {v}" for k, v in FORMS.items())
          + ". The error is measured on x (x = x4 + d in the deviation form), before any projection.",
          "* Certified: the QP law's own acceptance applied to each answer (the law's functions, not a copy): "
          "x projected into the box (`WdcmmQP.qdot`), then the step certificate (`step_certificate.certify`: "
          "bound violation <= 1e-9 rad/s, relative KKT stationarity <= the formulation's `[certificate] "
          "stationarity`, default 1e-8, and with no bound active the distance to eq. (4) <= 1e-9). A solver "
          "failure or a failed certificate is a failed step (the law's fallback policy handles it); a certified "
          "answer is the accepted one, projected, and what the law would integrate. Untimed (not in the "
          "control step); the QP law itself asks DAQP for `primal_tol = 1e-9`, which only `high_accuracy` "
          "does here.",
          "* Settings: " + "; ".join(f"`{k}`: {v}" for k, v in SETTINGS.items()) + ". High-accuracy option names: "
          + "; ".join(f"{s}: {', '.join(o) or '(none, exact)'}" for s, o in HIGH_ACCURACY.items()) + ".",
          "* Baselines (unconstrained sets only): closed_form_pinv (eq. (4) as the law computes it), "
          "closed_form_lstsq (stacked least squares), closed_form_cholesky (H x = -f by Cholesky).", ""]
    L += ["## Problem sets", "",
          "| set | description | problems | cond(H) median / max | steps with an active bound | reference | "
          "ref. max KKT residual | ref. max bound viol. | median ||x*||_inf [rad/s] |", "|" + "---|" * 9]
    for s in sets.values():
        L.append(f"| {s['name']} | {s['description']} | {s['n_problems']} | {fmt(s['cond_H']['median'])} / "
                 f"{fmt(s['cond_H']['max'])} | {pct(s['active_fraction'])} | "
                 f"{', '.join(f'{m} x{c}' for m, c in s['reference'].items())} | {fmt(s['ref_kkt_max'])} | "
                 f"{fmt(s['ref_viol_max'])} | {fmt(s['x_ref_inf']['median'])} |")
    rows_u, pools_u = headline(out, data, variant, constrained=False)
    rows_c, pools_c = headline(out, data, variant, constrained=True)
    L += ["", "## Headline: unconstrained sets (eq. (4) itself)", "", *rows_u,
          "", "## Headline: box-constrained sets (velocity / acceleration limits)", "", *rows_c]
    s2 = [s for s in sets.values() if s["eta"] > 0]
    cmax = max((s["cond_H"]["max"] for s in s2), default=float("nan"))
    cmed = float(np.median([s["cond_H"]["median"] for s in s2])) if s2 else float("nan")
    L += ["", *certificate_section(pools_u, pools_c)]
    L += ["", "## Which solvers are exact enough for eq. (4)", "", *exactness_verdict(pools_u, pools_c, cmax, cmed)]
    cf_lines, cf_info = closed_form_vs_daqp(pools_u, pools_c)
    L += ["", "## Control step: closed form vs QP + DAQP (same run, same sequence)", "", *cf_lines]
    data["closed_form_vs_daqp"] = cf_info
    # per set details
    L += ["", "## Per set", ""]
    for s in sets.values():
        recs = [r for r in data["records"].values() if r.get("variant") == variant and r["set"] == s["name"]]
        L += [f"### {s['name']} ({s['n_problems']} problems)", "",
              "| solver / setting / start / form | status | accurate | exact | certified | "
              "solve med / p95 / max [us] | setup med [us] | build med [us] | kinematics med [us] | "
              "step med / p95 / max [us] | max err | max viol. raw / accepted | iters med / max |",
              "|" + "---|" * 13]
        for r in sorted(recs, key=lambda r: (r["solver"], r["setting"], r["warm_start"], form_of(r))):
            if r.get("status") != "ok":
                L.append(f"| {record_label(r)} | {r.get('status')}: {r.get('message', '')[:120]} |" + " |" * 11)
                continue
            sv, st, it = r["solve_us"], r["step_us"], r["iterations"]
            L.append(f"| {record_label(r)} | ok | {pct(r['success_rate_accurate'])} | {pct(r['success_rate_exact'])} | "
                     f"{pct(r.get('success_rate_certified'))} | "
                     f"{fmt(sv['median'])} / {fmt(sv['p95'])} / {fmt(sv['max'])} | "
                     f"{fmt(r['setup_us']['median'])} | {fmt(r['build_us']['median'])} | "
                     f"{fmt(r['kinematics_us']['median'])} | {fmt(st['median'])} / {fmt(st['p95'])} / "
                     f"{fmt(st['max'])} | {fmt(r['err_max'])} | {fmt(r['bound_violation_max'])} / "
                     f"{fmt(r.get('accepted_bound_violation_max'))} | "
                     f"{fmt(it['median'])} / {fmt(it['max'])} |")
        L.append("")
    fails = [r for r in data["records"].values() if r.get("variant") == variant
             and r.get("status") not in ("ok", "not_applicable")]
    L += ["## Failed records (crash, timeout, rejected settings)", ""]
    L += [f"* {r['key']}: {r['status']}: {r.get('message', '')}" for r in fails] or ["none"]
    kt = data.get("kinematics_timing")
    if kt:
        L += ["", "## Kinematics evaluation (CasADi graph vs generated C vs Pinocchio)", "",
              f"{kt['repeats']} evaluations cycling through {kt['n_states']} states of the first set. "
              f"Code generation + compile: {fmt(kt.get('codegen_build_s'))} s. Max |J - J_graph|: "
              f"{kt['max_abs_J_difference_vs_graph']}.", "",
              "| variant | computes | median [us] | p95 [us] | max [us] |", "|---|---|---|---|---|"]
        for name, v in kt["variants"].items():
            L.append(f"| {name} | {v['computes']} | {fmt(v['median_us'])} | {fmt(v['p95_us'])} | "
                     f"{fmt(v['max_us'])} |")
        if "codegen_error" in kt:
            L.append(f"\nCode generation failed: {kt['codegen_error']}")
    peer_lines: list[str] = []
    if data.get("peers"):
        from .peers import report_lines

        peer_lines = report_lines(data["peers"])
        L += ["", "## Peers: pink and mink solve_ik on the same arm with a planar base (same run)", "", *peer_lines]
    if data.get("step_profile"):
        from .step_profile import report_lines as step_lines

        L += ["", "## Per-step breakdown with the compiled kernels (along the paper's circle)", "",
              *step_lines(data["step_profile"])]
    all_pools = {k: Pool(out, v) for k, v in group(list(data["records"].values()), variant).items()}
    files = plots(out, all_pools)
    L += ["", "## Plots", ""] + [f"![{f}]({f})" for f in files]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(L) + "\n")
    if log is not None:
        log("\n".join(["", "Unconstrained sets:", *rows_u, "", "Constrained sets:", *rows_c, "", *cf_lines, "",
                       *peer_lines, "", f"report: {path}"]))
    return path
