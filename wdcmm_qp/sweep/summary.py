"""``summary.md`` of a sweep: the grid, the eta = 0 discontinuity, how much eta and nu matter, notable cells."""

from __future__ import annotations

import numpy as np

from ..infra.numbers import fmt_number as fmt
from .grid import format_grid
from .heatmaps import HEATMAPS
from .limit_check import limit_check
from .spec import SweepSpec
from .stats import median, median_span, pick, rank_corr, ratio, trend_word
from .table import SweepTable
from .tradeoffs import tradeoffs


def summarize(table: SweepTable, spec: SweepSpec, *, elapsed_s: float | None = None, computed: int | None = None,
              workers: str | None = None) -> str:
    """``summary.md``: the grid, the eta = 0 discontinuity, how much eta and nu matter, best cells, failures.

    Every number is computed from ``table`` (plus one kinematic evaluation at the initial state).
    """
    L: list[str] = []
    nus, etas = table.nu_values, table.eta_values
    n_ok, n_fail = len(table.ok), len(table.failed)
    f = spec.formulation
    L += [f"# Sweep summary: {spec.task.name} task, formulation {f.name!r} (law {f.law!r})", ""]
    L += [f"- grid: {len(nus)} nu x {len(etas)} eta = {len(table)} cells; {n_ok} ok, {n_fail} failed",
          f"- nu: {format_grid(nus)}", f"- eta: {format_grid(etas)}",
          f"- task: duration {fmt(spec.task.duration)} s; dt = {fmt(spec.dt)} s ({spec.integrator}); lambda_p = "
          f"{fmt(f.lambda_p)} 1/s; Lambda = {f.Lambda!r}; solver: {spec.solver or 'closed form'}"]
    wt = [float(r["wall_time_s"]) for r in table.rows if isinstance(r.get("wall_time_s"), (int, float))]
    if wt:
        L.append(f"- cost: {fmt(float(np.mean(wt)))} s per cell on average (one core), "
                 f"{fmt(float(np.sum(wt)))} core-s in all"
                 + (f"; this invocation computed {computed} cells in {fmt(elapsed_s)} s on {workers}"
                    if elapsed_s is not None and computed else ""))
    for n in spec.notes:
        L.append(f"- note: {n}")
    L.append("")
    if not n_ok:
        L += ["No cell finished; nothing to compare.", ""]
        L += _failed_section(table)
        return "\n".join(L) + "\n"

    E = {m: table.grid(m)[2] for m, _, _ in HEATMAPS if m in table.columns}
    E["max_position_error_m"] = table.grid("max_position_error_m")[2]
    nu_arr = np.array(nus)
    eta_arr = np.array(etas)
    has_zero = bool(etas and etas[0] == 0.0)
    pos_idx = [j for j, e in enumerate(etas) if e > 0]
    ref_nu = pick(nus, 6.0)
    iref = nus.index(ref_nu)
    keys = [("max_position_error_m", "max position error [m]"),
            ("max_abs_theta_dot_rad_s", "max \\|theta-dot\\| [rad/s]"),
            ("saltus_theta_rad_s2", "saltus of theta-dot [rad/s^2]"),
            ("min_w_arm", "min w_arm"), ("final_w", "final w")]
    keys = [(k, lab) for k, lab in keys if k in E]

    L += tradeoffs(spec, E, nus, etas, ref_nu, pos_idx, has_zero)

    # -- the eta = 0 discontinuity ------------------------------------------------------------
    L += ["## The discontinuity at eta = 0", ""]
    if has_zero and pos_idx:
        j0, j1 = 0, pos_idx[0]
        e1 = etas[j1]
        L += ["Eq. (4) is discontinuous at eta = 0: for eta -> 0+ its first term [J; eta Lambda]^+ [r'; 0] tends "
              "to a Lambda-weighted pseudoinverse (among the exact solutions of J qdot = r', the one with the "
              "least arm speed ||Lambda qdot||: the platform takes the task motion first), while at eta = 0 it "
              "is J^+ r' (least total speed). So the smallest positive eta is not close to eta = 0.", ""]
        L += [f"Per nu, eta = 0 against the smallest positive eta = {fmt(e1)}"
              + (f" and the next, eta = {fmt(etas[pos_idx[1]])}" if len(pos_idx) > 1 else "") + ":", ""]
        cols = [("max_abs_theta_dot_rad_s", "max \\|theta-dot\\|"), ("saltus_theta_rad_s2", "saltus theta"),
                ("min_w_arm", "min w_arm"), ("final_w", "final w"), ("max_position_error_m", "max pos. error")]
        cols = [c for c in cols if c[0] in E]
        hdr = "| nu | " + " | ".join(f"{lab} at 0 | at {fmt(e1)}" for _, lab in cols) + " |"
        L += [hdr, "| " + " | ".join(["---"] * (1 + 2 * len(cols))) + " |"]
        for i, nv in enumerate(nus):
            L.append(f"| {fmt(nv)} | " + " | ".join(f"{fmt(E[k][i, j0])} | {fmt(E[k][i, j1])}" for k, _ in cols) + " |")
        L.append("")
        jump: dict[str, float | None] = {}
        step: dict[str, float | None] = {}
        for k, _ in keys:
            a = E[k]
            jump[k] = median(ratio(a[i, j0], a[i, j1]) for i in range(len(nus)))
            if len(pos_idx) > 1:
                step[k] = median(ratio(a[i, pos_idx[1]], a[i, j1]) for i in range(len(nus)))
        L.append("Median over nu of the ratio (value at eta = 0) / (value at the smallest positive eta)"
                 + (", next to the same ratio between the two smallest positive etas "
                    f"({fmt(etas[pos_idx[1]])} / {fmt(e1)})" if len(pos_idx) > 1 else "") + ":")
        L.append("")
        for k, lab in keys:
            s = f"- {lab}: {fmt(jump[k])}"
            if k in step:
                s += f" (between the two smallest positive etas: {fmt(step[k])})"
            L.append(s)
        L.append("")
        nu0 = [i for i, nv in enumerate(nus) if nv == 0.0]
        if nu0:
            i = nu0[0]
            L.append(f"(At nu = 0 there is no null-space term: eta = 0 is the MVN scheme J^+ r'. Its min w_arm "
                     f"is {fmt(E['min_w_arm'][i, 0]) if 'min_w_arm' in E else 'n/a'} against "
                     f"{fmt(E['min_w_arm'][i, j1]) if 'min_w_arm' in E else 'n/a'} at eta = {fmt(e1)}.)")
            L.append("")
        L += limit_check(spec, etas)
        L.append("")
    else:
        L += ["The grid has no eta = 0 column (or no positive eta), so the discontinuity at eta = 0 is not "
              "covered; add 0 to the eta grid.", ""]

    # -- how much eta matters beyond that -----------------------------------------------------
    L += ["## How much eta matters beyond the jump (eta > 0)", ""]
    if len(pos_idx) >= 2:
        ep = eta_arr[pos_idx]
        L.append(f"Over eta = {fmt(ep[0])} .. {fmt(ep[-1])} ({len(ep)} values), per metric: the median over nu "
                 "of max/min across eta, the median rank correlation with eta, and the values at "
                 f"nu = {fmt(ref_nu)}:")
        L.append("")
        L += ["| metric | max/min over eta > 0 | trend with eta (rank corr.) | at nu = "
              f"{fmt(ref_nu)}: eta = {fmt(ep[0])} | eta = {fmt(ep[-1])} |", "| --- | --- | --- | --- | --- |"]
        flat_upto: dict[str, float | None] = {}
        for k, lab in keys:
            sub = E[k][:, pos_idx]
            span = median_span(sub)
            rho = median(rank_corr(np.log10(ep), row) for row in sub)
            L.append(f"| {lab} | {fmt(span)} | {trend_word(rho, span)} ({fmt(rho)}) | "
                     f"{fmt(sub[iref, 0])} | "
                     f"{fmt(sub[iref, -1])} |")
            base = sub[iref, 0]
            upto = None
            if np.isfinite(base) and base != 0:
                for jj, e in enumerate(ep):
                    v = sub[iref, jj]
                    if np.isfinite(v) and abs(v / base - 1) <= 0.1:
                        upto = float(e)
                    else:
                        break
            flat_upto[k] = upto
        L.append("")
        L.append(f"At nu = {fmt(ref_nu)}, starting from eta = {fmt(ep[0])}, each metric stays within 10 % of its "
                 "value there up to eta =")
        L.append("")
        for k, lab in keys:
            L.append(f"- {lab}: {fmt(flat_upto[k])}")
        L.append("")
        L.append("(The paper: a large eta moves the platform more but increases the positioning error; eta is "
                 "chosen experimentally for a balance.)")
        L.append("")
    else:
        L += ["Fewer than two positive eta values: no trend over eta > 0 can be shown.", ""]

    # -- nu ------------------------------------------------------------------------------------
    L += ["## How much nu matters", ""]
    if len(nus) >= 3:
        cols_e = [etas.index(e) for e in ([0.0] if has_zero else []) + ([pick(etas[1:] if has_zero else etas, 0.01)]
                  if pos_idx else [])]
        cols_e = sorted(set(cols_e))
        L += ["| metric | " + " | ".join(f"trend with nu at eta = {fmt(etas[j])} | range" for j in cols_e) + " |",
              "| " + " | ".join(["---"] * (1 + 2 * len(cols_e))) + " |"]
        for k, lab in keys:
            parts = []
            for j in cols_e:
                col = E[k][:, j]
                rho = rank_corr(nu_arr, col)
                fin = col[np.isfinite(col)]
                rng = f"{fmt(fin.min())} .. {fmt(fin.max())}" if fin.size else "n/a"
                span = float(fin.max() / fin.min()) if fin.size and np.all(fin > 0) else None
                parts.append(f"{trend_word(rho, span)} ({fmt(rho)}) | {rng}")
            L.append(f"| {lab} | " + " | ".join(parts) + " |")
        L.append("")
        L.append("(The paper's dilemma: too small a nu is near the MVN scheme, which does not avoid "
                 "singularities; too large a nu magnifies the gradient and the joint velocities.)")
        L.append("")
    else:
        L += ["Fewer than three nu values: no trend over nu.", ""]

    # -- notable cells --------------------------------------------------------------------------
    L += ["## Notable cells", ""]

    def best(metric: str, higher: bool) -> str:
        rows = [r for r in table.ok if isinstance(r.get(metric), (int, float))]
        if not rows:
            return "n/a"
        r = max(rows, key=lambda r: r[metric]) if higher else min(rows, key=lambda r: r[metric])
        return f"nu = {fmt(r['nu'])}, eta = {fmt(r['eta'])}: {fmt(r[metric])}"

    for k, lab in keys:
        higher = k in ("min_w_arm", "final_w")
        L.append(f"- {'largest' if higher else 'smallest'} {lab}: {best(k, higher)}")
    for nv, ev, name in ((6.0, 0.0, "Scheme 1 (nu = 6, eta = 0)"), (6.0, 0.01, "Scheme 2 (nu = 6, eta = 0.01)")):
        r = next((r for r in table.rows if r["nu"] == nv and r["eta"] == ev), None)
        if r is not None:
            if r["status"] == "ok":
                L.append(f"- paper's {name}: " + ", ".join(f"{lab} {fmt(r.get(k))}" for k, lab in keys))
            else:
                L.append(f"- paper's {name}: failed ({r['error']})")
    crit = None
    if spec.task.name == "circle":
        crit = ("the paper's circle claims for Scheme 2 (max \\|theta-dot\\| < 0.2 rad/s and max position error "
                "< 2.5e-6 m)", lambda r: r["max_abs_theta_dot_rad_s"] < 0.2 and r["max_position_error_m"] < 2.5e-6)
    elif spec.task.name == "v":
        crit = ("the paper's V-path claims (max position error < 2.5e-5 m, w and w_arm rise)",
                lambda r: r["max_position_error_m"] < 2.5e-5 and bool(r.get("w_rises")) and bool(r.get("w_arm_rises")))
    if crit is not None:
        try:
            meet = [r for r in table.ok if crit[1](r)]
        except (KeyError, TypeError):
            meet = []
        L.append(f"- cells meeting {crit[0]}: {len(meet)} of {n_ok}"
                 + (f"; eta range {fmt(min(r['eta'] for r in meet))} .. {fmt(max(r['eta'] for r in meet))}, "
                    f"nu range {fmt(min(r['nu'] for r in meet))} .. {fmt(max(r['nu'] for r in meet))}" if meet else ""))
    L.append("")
    L += _failed_section(table)
    L += ["Heatmaps: `heatmap_<metric>.png` (eta = 0 is its own column at the left; eta > 0 on a log axis). "
          "Table: `table.csv`, `table.json`.", ""]
    return "\n".join(L)


def _failed_section(table: SweepTable) -> list[str]:
    if not table.failed:
        return ["## Failed cells", "", "None.", ""]
    L = ["## Failed cells", ""]
    for r in table.failed:
        err = (r.get("error") or "").replace("\n", " ")
        if len(err) > 200:
            err = err[:200] + "..."
        L.append(f"- nu = {fmt(r['nu'])}, eta = {fmt(r['eta'])}: {r.get('error_type')}: {err}")
    L.append("")
    return L
