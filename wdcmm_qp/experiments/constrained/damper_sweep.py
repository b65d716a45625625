"""The manipulability damper's trade-off: tracking-first QP runs over a grid of floor x gain.

The damper (``[damper] floor, gain``) keeps ``d w_arm / dt >= -gain (w_arm - floor w_arm(0))``.
Each grid point is one tracking-first run with that damper; references on the same task and
scheme: the tracking-first QP without a damper, the weighted QP and the clipped closed form.
Result: max position error against min w_arm / w_arm(0), as ``damper_sweep.json``, a table in
``damper_sweep.md`` and the scatter ``damper_tradeoff.png``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...errors import ConfigError
from ...formulation import load_formulation
from ...infra.files import atomic_write_text, ensure_out_dir, write_json
from ...infra.numbers import fmt_number
from ...infra.parallel import available_cores
from .experiment import check_common
from .runs import SCHEMES, TASKS, VARIANTS, RunSpec, run_specs, select

FLOORS = (0.0, 0.25, 0.5, 0.75, 0.9)  # [-]
GAINS = (0.3, 1.0, 3.0)  # [1/s]
REFERENCES = ("clipped", "qp")


@dataclass
class DamperSweep:
    """Rows (grid points, then references), the output folder, the wall time [s], the files written."""

    rows: list[dict[str, Any]]
    out_dir: Path
    wall_time_s: float
    files: list[Path] = field(default_factory=list)


def _number_list(name: str, values: Any, ok: Any, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        vals = ()
    if not vals or any(isinstance(v, bool) or not math.isfinite(v) or not ok(v) for v in vals):
        raise ConfigError(f"{name} must be a non-empty list of numbers {what}, got {values!r}", name=name,
                          value=values)
    return vals


def sweep_specs(task: str, scheme: str, floors: tuple[float, ...], gains: tuple[float, ...],
                solver: str) -> list[RunSpec]:
    """The grid's tracking-first runs, the undamped one, then the references."""
    base = load_formulation(VARIANTS["priority"][1].format(s=scheme))
    label = {"task": TASKS[task], "scheme": SCHEMES[scheme], "task_key": task, "scheme_key": scheme}
    specs = []
    for fl in floors:
        for g in gains:
            form = base.with_params(name=f"{base.name}_floor{fl:g}_gain{g:g}",
                                    tables={**base.tables, "damper": {"floor": fl, "gain": g}})
            specs.append(RunSpec(task, scheme, "priority", form, f"{task}_{form.name}", solver,
                                 {**label, "variant": "tracking-first QP", "variant_key": "priority",
                                  "floor": fl, "gain_1_s": g}))
    tables = {k: v for k, v in base.tables.items() if k != "damper"}
    form = base.with_params(name=f"{base.name}_no_damper", tables=tables)
    specs.append(RunSpec(task, scheme, "priority", form, f"{task}_{form.name}", solver,
                         {**label, "variant": "tracking-first QP, no damper", "variant_key": "priority_no_damper",
                          "floor": None, "gain_1_s": None}))
    for v in REFERENCES:
        name, pattern, uses_qp = VARIANTS[v]
        f = pattern.format(s=scheme)
        specs.append(RunSpec(task, scheme, v, f, f"{task}_{f}", solver if uses_qp else None,
                             {**label, "variant": name, "variant_key": v, "floor": None, "gain_1_s": None}))
    return specs


def run_damper_sweep(out_dir: str | Path = "results/qp_experiment", *, tasks: list[str] | None = None,
                     schemes: list[str] | None = None, floors: tuple[float, ...] = FLOORS,
                     gains: tuple[float, ...] = GAINS, solver: str = "daqp", dt: float = 0.01,
                     workers: int | None = None, figures: bool = True, progress: bool = True) -> DamperSweep:
    """Tracking-first runs over ``floors`` x ``gains`` on each selected task and scheme (default:
    the circle, Scheme 2), with the references; writes the sweep's JSON, table and scatter.

    Args:
        floors: damper floors, fractions of w_arm(0) in [0, 1) [-]. gains: damper gains > 0 [1/s].
        progress: a progress bar of the runs on stderr.

    Raises:
        ConfigError: unknown task, scheme or solver; a bad floor, gain, dt or worker count.
    """
    workers = available_cores() if workers is None else workers
    check_common(solver, dt, workers)
    floors = _number_list("floors", floors, lambda v: 0.0 <= v < 1.0, "in [0, 1)")
    gains = _number_list("gains", gains, lambda v: v > 0.0, "> 0 [1/s]")
    specs = [s for t in select(tasks or ["circle"], TASKS, "tasks")
             for sc in select(schemes or ["wdcmm"], SCHEMES, "schemes")
             for s in sweep_specs(t, sc, floors, gains, solver)]
    out = ensure_out_dir(out_dir)
    t0 = time.perf_counter()
    rows = run_specs(specs, out, dt, workers, progress=progress, desc="damper sweep")
    wall = time.perf_counter() - t0
    sweep = DamperSweep(rows, out, wall)
    doc = {"rows": rows, "wall_time_s": wall, "workers": workers, "solver": solver, "dt_s": dt,
           "floors": list(floors), "gains_1_s": list(gains)}
    if figures:
        sweep.files.append(_scatter(rows, out / "damper_tradeoff.png"))
    sweep.files.append(write_json(out / "damper_sweep.json", doc, indent=2))
    sweep.files.append(atomic_write_text(out / "damper_sweep.md", sweep_table(doc)))
    return sweep


def sweep_table(doc: dict[str, Any]) -> str:
    """The sweep as markdown: one table per task and scheme."""
    lines = ["# The manipulability damper's trade-off (tracking-first QP)", "",
             f"dt = {doc['dt_s']} s, solver `{doc['solver']}`, wall time {fmt_number(doc['wall_time_s'], 's')} "
             f"on {doc['workers']} worker process(es). Damper: d w_arm/dt ≥ −gain (w_arm − floor w_arm(0)).", ""]
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in doc["rows"]:
        groups.setdefault((r["task"], r["scheme"]), []).append(r)
    for (task, scheme), rows in groups.items():
        lines += [f"## {task}, {scheme}", "",
                  "| variant | floor [-] | gain [1/s] | max err [m] | RMS err [m] | min w_arm / w_arm(0) | "
                  "max bound viol. [rad/s] | sec. fail. | fail. | wall [s] |", "|" + "---|" * 10]
        for r in rows:
            cells = [r["variant"], fmt_number(r.get("floor")), fmt_number(r.get("gain_1_s")),
                     fmt_number(r.get("max_position_error_m")), fmt_number(r.get("rms_position_error_m")),
                     fmt_number(r.get("min_w_arm_ratio"), digits=4), fmt_number(r.get("max_bound_violation_rad_s"),
                                                                              digits=2),
                     fmt_number(r.get("secondary_failures")), fmt_number(r.get("solver_failures")),
                     fmt_number(r.get("wall_s"))]
            lines.append("| " + " | ".join(cells) + " |")
            if r.get("error"):
                lines.append(f"| ↳ stopped: {r['error'][:160]} |" + " |" * 9)
        lines.append("")
    return "\n".join(lines)


def _scatter(rows: list[dict[str, Any]], path: Path) -> Path:
    from .figures import _plt, _save

    plt = _plt()
    groups = sorted({(r["task"], r["scheme"]) for r in rows})
    fig, axes = plt.subplots(1, len(groups), figsize=(6 * len(groups), 4.5), squeeze=False)
    for ax, (task, scheme) in zip(axes[0], groups, strict=True):
        sub = [r for r in rows if (r["task"], r["scheme"]) == (task, scheme) and "max_position_error_m" in r]
        grid = [r for r in sub if r.get("floor") is not None]
        for g in sorted({r["gain_1_s"] for r in grid}):
            pts = sorted((r["floor"], r["min_w_arm_ratio"], r["max_position_error_m"]) for r in grid
                         if r["gain_1_s"] == g)
            ax.plot([p[1] for p in pts], [p[2] for p in pts], "o-", label=f"gain {g:g} /s")
            for fl, x, y in pts:
                ax.annotate(f"{fl:g}", (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
        for r, m in zip([r for r in sub if r.get("floor") is None], "s^vD", strict=False):
            ax.plot([r["min_w_arm_ratio"]], [r["max_position_error_m"]], m, color="k", label=r["variant"])
        ax.set_xscale("log")
        ax.set_xlabel("min w_arm / w_arm(0) [-] (labels: floor)")
        ax.set_ylabel("max position error [m]")
        ax.set_title(f"{task}, {scheme}", fontsize=9)
        ax.legend(fontsize=7)
    return _save(plt, fig, path)
