"""``summary.md`` of a sweep: the grid, the eta = 0 discontinuity, how much eta and nu matter, notable cells."""

from __future__ import annotations

import numpy as np

from ..infra.numbers import fmt_number as fmt
from .grid import format_grid
from .heatmaps import HEATMAPS
from .spec import SweepSpec
from .stats import pick
from .summary_sections import Grids, discontinuity, eta_beyond, nu_matters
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
    f = spec.config.formulation
    L += [f"# Sweep summary: {spec.config.task.name} task, formulation {f.name!r} (law {f.law!r})", ""]
    L += [f"- grid: {len(nus)} nu x {len(etas)} eta = {len(table)} cells; {n_ok} ok, {n_fail} failed",
          f"- nu: {format_grid(nus)}", f"- eta: {format_grid(etas)}",
          f"- task: duration {fmt(spec.config.task.duration)} s; dt = {fmt(spec.config.dt)} s "
          f"({spec.config.integrator}); lambda_p = "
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
    has_zero = bool(etas and etas[0] == 0.0)
    pos_idx = [j for j, e in enumerate(etas) if e > 0]
    ref_nu = pick(nus, 6.0)
    keys = [("max_position_error_m", "max position error [m]"),
            ("max_abs_theta_dot_rad_s", "max \\|theta-dot\\| [rad/s]"),
            ("saltus_theta_rad_s2", "saltus of theta-dot [rad/s^2]"),
            ("min_w_arm", "min w_arm"), ("final_w", "final w")]
    keys = [(k, lab) for k, lab in keys if k in E]

    L += tradeoffs(spec, E, nus, etas, ref_nu, pos_idx, has_zero)

    G = Grids(spec, E, nus, etas, keys, pos_idx, has_zero, ref_nu)
    L += _section("The discontinuity at eta = 0", discontinuity(G),
                  "The grid has no eta = 0 column (or no positive eta), so the discontinuity at eta = 0 is not "
                  "covered; add 0 to the eta grid.")
    L += _section("How much eta matters beyond the jump (eta > 0)", eta_beyond(G),
                  "Fewer than two positive eta values: no trend over eta > 0 can be shown.")
    L += _section("How much nu matters", nu_matters(G), "Fewer than three nu values: no trend over nu.")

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
    if spec.config.task.name == "circle":
        crit = ("the paper's circle claims for Scheme 2 (max \\|theta-dot\\| < 0.2 rad/s and max position error "
                "< 2.5e-6 m)", lambda r: r["max_abs_theta_dot_rad_s"] < 0.2 and r["max_position_error_m"] < 2.5e-6)
    elif spec.config.task.name == "v":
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


def _section(title: str, lines: list[str] | None, missing: str) -> list[str]:
    """A ``## title`` section: its lines, or the sentence saying why the grid cannot show it."""
    return [f"## {title}", "", *(lines if lines is not None else [missing, ""])]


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
