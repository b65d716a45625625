"""The constrained experiment's ``report.md``: the table per task and the acceptance criteria as measured.

Acceptance criteria (each reported as measured, holding or not, only where the runs it needs
were part of the selection):

* every limited run keeps the velocity limits to ``BOUND_TOL`` (measured on the recorded qdot);
* tracking-first QP: Scheme 2's min w_arm >= ``W_FLOOR`` w_arm(0), and max error within
  ``ERROR_FACTOR`` x the weighted QP's on every task and scheme;
* time-scaled QP: max distance to the path <= ``PATH_TOL``, the limits to ``BOUND_TOL``, Scheme 2's
  min w_arm >= ``W_FLOOR`` w_arm(0), the path completed, the lag reported.
"""

from __future__ import annotations

from typing import Any

from ...infra.numbers import fmt_number
from .metrics import NEIGHBOURS, PATH_SAMPLES
from .runs import JOINT_VMAX, TASKS, WHEEL_VMAX

BOUND_TOL = 1e-9  # [rad/s]
PATH_TOL = 1e-5  # [m]
W_FLOOR = 0.5  # [-]
ERROR_FACTOR = 1.2  # [-]

COLUMNS = [  # (header, row key, significant digits)
    ("scheme", "scheme", 0), ("variant", "variant", 0), ("max err [m]", "max_position_error_m", 3),
    ("RMS err [m]", "rms_position_error_m", 3), ("max dist. to path [m]", "max_path_distance_m", 3),
    ("lag D−τ(D) [s]", "lag_at_nominal_end_s", 3), ("extra time [s]", "extra_time_s", 3),
    ("max abs(θ̇) [rad/s]", "max_abs_theta_dot_rad_s", 3), ("saltus [rad/s²]", "saltus_rad_s2", 3),
    ("min w_arm", "min_w_arm", 3), ("min w_arm / w_arm(0)", "min_w_arm_ratio", 4),
    ("max bound viol. [rad/s]", "max_bound_violation_rad_s", 2),
    ("fail. / fallb.", "failures", 0), ("sec. fail. / path left", "secondary", 0), ("wall [s]", "wall_s", 3),
]


def _cell(r: dict[str, Any], key: str, digits: int) -> str:
    if key == "failures":
        return f"{fmt_number(r.get('solver_failures'))} / {fmt_number(r.get('fallbacks'))}"
    if key == "secondary":
        return f"{fmt_number(r.get('secondary_failures'))} / {fmt_number(r.get('path_left_steps'))}"
    v = r.get(key)
    return fmt_number(v, digits=digits) if digits else fmt_number(v)


def table(rows: list[dict[str, Any]]) -> list[str]:
    """Markdown table lines of ``rows`` (the row of a stopped run is followed by its error)."""
    out = ["| " + " | ".join(c[0] for c in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in rows:
        out.append("| " + " | ".join(_cell(r, k, d) for _, k, d in COLUMNS) + " |")
        if r.get("error"):
            out.append(f"| ↳ stopped: {r['error'][:160]} |" + " |" * (len(COLUMNS) - 1))
    return out


def _find(rows: list[dict[str, Any]], **kw: str) -> list[dict[str, Any]]:
    return [r for r in rows if all(r.get(k) == v for k, v in kw.items())]


def acceptance(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The acceptance criteria (module docstring) on ``rows``: ``{criterion, run, measured, holds}``."""
    checks: list[dict[str, Any]] = []

    def add(criterion: str, r: dict[str, Any], measured: str, holds: bool) -> None:
        checks.append({"criterion": criterion, "run": f"{r['task']}, {r['scheme'].split(' (')[0]}",
                       "measured": measured, "holds": bool(holds) and not r.get("error")})

    for r in rows:
        if r["variant_key"] != "closed" and "max_bound_violation_rad_s" in r:
            v = r["max_bound_violation_rad_s"]
            add(f"{r['variant']}: limits to {BOUND_TOL:g} rad/s", r, fmt_number(v, "rad/s"), v <= BOUND_TOL)
    for r in _find(rows, variant_key="priority"):
        if r["scheme_key"] == "wdcmm":
            add(f"tracking-first: min w_arm >= {W_FLOOR} w_arm(0)", r, fmt_number(r.get("min_w_arm_ratio"), digits=4),
                r.get("min_w_arm_ratio", 0.0) >= W_FLOOR)
        for q in _find(rows, variant_key="qp", task=r["task"], scheme_key=r["scheme_key"]):
            ratio = r["max_position_error_m"] / q["max_position_error_m"]
            add(f"tracking-first: max error <= {ERROR_FACTOR} x weighted QP's", r,
                f"{fmt_number(r['max_position_error_m'], 'm')} vs {fmt_number(q['max_position_error_m'], 'm')} "
                f"({fmt_number(ratio)}x)", ratio <= ERROR_FACTOR)
    for r in _find(rows, variant_key="timescaled"):
        d = r.get("max_path_distance_m", float("inf"))
        add(f"time-scaled: distance to path <= {PATH_TOL:g} m", r, fmt_number(d, "m"), d <= PATH_TOL)
        if r["scheme_key"] == "wdcmm":
            add(f"time-scaled: min w_arm >= {W_FLOOR} w_arm(0)", r, fmt_number(r.get("min_w_arm_ratio"), digits=4),
                r.get("min_w_arm_ratio", 0.0) >= W_FLOOR)
        lag = r.get("lag_at_nominal_end_s")
        add("time-scaled: task completes, lag reported", r,
            f"completed: {fmt_number(r.get('path_completed'))}, lag {fmt_number(lag, 's')}, "
            f"extra time {fmt_number(r.get('extra_time_s'), 's')}", bool(r.get("path_completed")) and lag is not None)
    return checks


def report(doc: dict[str, Any]) -> str:
    """``report.md`` of an experiment document (``experiment.json``'s content)."""
    rows = doc["rows"]
    lines = ["# The constrained experiment: speed limits on the circle and the V", "",
             f"The paper's circle and V paths, dt = {doc['dt_s']} s, RK4; QP solver `{doc['solver']}`. Limits: "
             f"|θ̇ᵢ| ≤ {JOINT_VMAX} rad/s, |φ̇| ≤ {WHEEL_VMAX} rad/s (the closed form declares none; its row "
             "shows by how much it breaks them). Wall time of the experiment: "
             f"{fmt_number(doc['wall_time_s'], 's')} on {doc['workers']} worker process(es)"
             + (f" (per-step and predictive rows {fmt_number(doc['steps_wall_time_s'], 's')}, whole-task plans "
                f"{fmt_number(doc['plan_wall_time_s'], 's')}; a plan is cached in the output folder)"
                if "plan_wall_time_s" in doc else "") + ".", "",
             "* **Position error**: |r_d − r| at each recorded step, r_d the desired point at the run's time; "
             "for the time-scaled runs r_d is the path's point at the run's own progress τ(t) (they lag "
             "instead of leaving the path).",
             f"* **Distance to the path**: the distance of r(t) to the nearest point of the geometric path curve, "
             f"the same computation for every run: the path sampled at {PATH_SAMPLES} uniform nominal times "
             f"(plus its breakpoints), each r(t) measured to the segments beside its {NEIGHBOURS} nearest samples "
             "(k-d tree). The polyline's own chord error on each task: " + ", ".join(
                 f"{TASKS[t]} {fmt_number(e, 'm')}" for t, e in doc.get("path_sampling_error_m", {}).items()) + ".",
             "* **Lag** (time-scaled runs only): D − τ(D), the path still ahead at the nominal end, and the "
             "extra time the run took to finish the path.",
             "* **Bound violation**: max(abs(q̇) − limit, 0) over the recorded velocities, measured here, "
             "not taken from the laws. **Saltus**: the largest step-to-step change of q̇ per unit time.",
             "* **fail. / fallb.**: solver failures and fallbacks; **sec. fail.**: steps where the "
             "secondary (WDCMM) stage failed and the first stage's point was used; **path left**: "
             "time-scaled steps where not even a stop kept the path.", ""]
    for t, label in TASKS.items():
        sub = [r for r in rows if r["task_key"] == t]
        if sub:
            lines += [f"## {label}", "", *table(sub), ""]
    checks = acceptance(rows)
    if checks:
        lines += ["## Acceptance criteria, as measured", "", "| criterion | run | measured | holds |",
                  "|---|---|---|---|"]
        lines += [f"| {c['criterion']} | {c['run']} | {c['measured']} | {'yes' if c['holds'] else 'NO'} |"
                  for c in checks]
        lines.append("")
    if doc.get("figures"):
        lines += ["Figures: " + ", ".join(f"`{f}`" for f in doc["figures"]) + ".", ""]
    return "\n".join(lines)
