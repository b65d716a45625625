"""The tracking tolerance's effect: tracking-first QP runs over a list of kappa.

``[qp] tracking_tolerance = kappa`` lets eq. (4)'s metric act among the velocities that track at
most (1 + kappa) times worse than the best the limits allow (kappa = 0: strict priority). Each
kappa is one tracking-first run of the shipped formulation (its damper as shipped); the
reference is the weighted QP on the same task and scheme, and every row gives its max error as a
multiple of the reference's (the acceptance's 1.2x). Where the shipped tracking-first formulation
has no damper, two more rows show what the default damper (floor 0.5, gain 1 /s) costs: the
tracking-first QP at the shipped kappa and the weighted QP, both with it. Output:
``tolerance_sweep.json`` and the table ``tolerance_sweep.md``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...formulation import load_formulation
from ...infra.files import atomic_write_text, ensure_out_dir, write_json
from ...infra.numbers import fmt_number
from ...infra.parallel import available_cores
from ...qp.damper import ManipulabilityDamper
from .damper_sweep import _number_list
from .experiment import check_common
from .runs import SCHEMES, TASKS, VARIANTS, RunSpec, run_specs, select

KAPPAS = (0.0, 0.01, 0.1, 0.5)  # [-]
DEFAULT_DAMPER = ManipulabilityDamper().to_dict()


@dataclass
class ToleranceSweep:
    """Rows (per task and scheme: the kappa runs, the damper rows, the reference), the output
    folder, the wall time [s] and the files written."""

    rows: list[dict[str, Any]]
    out_dir: Path
    wall_time_s: float
    files: list[Path]


def sweep_specs(task: str, scheme: str, kappas: tuple[float, ...], solver: str) -> list[RunSpec]:
    """The kappa runs, the damper rows (shipped formulation without a damper only), the reference."""
    base = load_formulation(VARIANTS["priority"][1].format(s=scheme))
    shipped = base.tables.get("qp", {}).get("tracking_tolerance", 0.0)
    label = {"task": TASKS[task], "scheme": SCHEMES[scheme], "task_key": task, "scheme_key": scheme}
    specs = []
    for k in kappas:
        form = base.with_params(name=f"{base.name}_kappa{k:g}",
                                tables={**base.tables, "qp": {"objective": "tracking_first", "tracking_tolerance": k}})
        specs.append(RunSpec(task, scheme, "priority", form, f"{task}_{form.name}", solver,
                             {**label, "variant": "tracking-first QP", "variant_key": "priority", "kappa": k,
                              "damper": "damper" in base.tables}))
    weighted = load_formulation(VARIANTS["qp"][1].format(s=scheme))
    if "damper" not in base.tables:
        for b, name in ((base, "tracking-first QP"), (weighted, "weighted QP")):
            form = b.with_params(name=f"{b.name}_damped", tables={**b.tables, "damper": DEFAULT_DAMPER})
            specs.append(RunSpec(task, scheme, "damped", form, f"{task}_{form.name}", solver,
                                 {**label, "variant": f"{name}, default damper", "variant_key": "damped",
                                  "kappa": shipped if b is base else None, "damper": True}))
    specs.append(RunSpec(task, scheme, "qp", weighted.name, f"{task}_{weighted.name}", solver,
                         {**label, "variant": "weighted QP (reference)", "variant_key": "qp", "kappa": None,
                          "damper": False}))
    return specs


def run_tolerance_sweep(out_dir: str | Path = "results/tolerance_sweep", *, tasks: list[str] | None = None,
                        schemes: list[str] | None = None, kappas: tuple[float, ...] = KAPPAS, solver: str = "daqp",
                        dt: float = 0.01, workers: int | None = None, progress: bool = True) -> ToleranceSweep:
    """Tracking-first runs over ``kappas`` on each selected task and scheme (default: all four
    runs), with the references; writes the sweep's JSON and table.

    Args:
        kappas: tracking tolerances, finite numbers >= 0 [-].
        progress: a progress bar of the runs on stderr.

    Raises:
        ConfigError: unknown task, scheme or solver; a bad kappa, dt or worker count.
    """
    workers = available_cores() if workers is None else workers
    check_common(solver, dt, workers)
    kappas = _number_list("kappas", kappas, lambda v: v >= 0.0, ">= 0")
    specs = [s for t in select(tasks, TASKS, "tasks") for sc in select(schemes, SCHEMES, "schemes")
             for s in sweep_specs(t, sc, kappas, solver)]
    out = ensure_out_dir(out_dir)
    t0 = time.perf_counter()
    rows = run_specs(specs, out, dt, workers, progress=progress, desc="tolerance sweep")
    wall = time.perf_counter() - t0
    refs = {(r["task_key"], r["scheme_key"]): r.get("max_position_error_m") for r in rows if r["variant_key"] == "qp"}
    for r in rows:
        ref, err = refs[(r["task_key"], r["scheme_key"])], r.get("max_position_error_m")
        r["error_ratio_to_weighted"] = err / ref if err is not None and ref else None
    doc = {"rows": rows, "wall_time_s": wall, "workers": workers, "solver": solver, "dt_s": dt,
           "kappas": list(kappas), "default_damper": DEFAULT_DAMPER}
    files = [write_json(out / "tolerance_sweep.json", doc, indent=2),
             atomic_write_text(out / "tolerance_sweep.md", sweep_table(doc))]
    return ToleranceSweep(rows, out, wall, files)


def sweep_table(doc: dict[str, Any]) -> str:
    """The sweep as markdown: one table per task and scheme."""
    lines = ["# The tracking tolerance's effect (tracking-first QP)", "",
             f"dt = {doc['dt_s']} s, solver `{doc['solver']}`, wall time {fmt_number(doc['wall_time_s'], 's')} "
             f"on {doc['workers']} worker process(es). kappa: each constrained step tracks at most (1 + kappa) "
             "times worse than the best the limits allow; ratio: max error / the weighted QP's.", ""]
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in doc["rows"]:
        groups.setdefault((r["task"], r["scheme"]), []).append(r)
    head = ["variant", "kappa [-]", "damper", "max err [m]", "ratio [-]", "RMS err [m]", "min w_arm / w_arm(0)",
            "max bound viol. [rad/s]", "sec. fail.", "fail.", "wall [s]"]
    for (task, scheme), rows in groups.items():
        lines += [f"## {task}, {scheme}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rows:
            cells = [r["variant"], fmt_number(r.get("kappa")), "yes" if r.get("damper") else "no",
                     fmt_number(r.get("max_position_error_m")), fmt_number(r.get("error_ratio_to_weighted")),
                     fmt_number(r.get("rms_position_error_m")), fmt_number(r.get("min_w_arm_ratio"), digits=4),
                     fmt_number(r.get("max_bound_violation_rad_s"), digits=2),
                     fmt_number(r.get("secondary_failures")), fmt_number(r.get("solver_failures")),
                     fmt_number(r.get("wall_s"))]
            lines.append("| " + " | ".join(cells) + " |")
            if r.get("error"):
                lines.append(f"| ↳ stopped: {r['error'][:160]} |" + " |" * (len(head) - 1))
        lines.append("")
    return "\n".join(lines)
