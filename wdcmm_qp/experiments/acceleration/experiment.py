"""``run_acceleration_experiment``: velocity level vs acceleration level on the paper's paths.

Runs tasks x variants (:mod:`.runs`) on a process pool, then writes ``experiment.json`` (rows,
gains, limits, settings), ``report.md`` (the table, :mod:`.report`) and the figures
(:mod:`.figures`), next to every run's ``<run>.npz`` / ``<run>.json``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...errors import ConfigError
from ...infra.files import atomic_write_text, ensure_out_dir, write_json
from ...infra.parallel import available_cores, process_pool
from ...infra.progress import run_with_progress
from ...infra.suggest import did_you_mean
from .runs import ACC_MAX, DEFAULT_TASKS, DEFAULT_VARIANTS, JOINT_VMAX, TASKS, VARIANTS, WHEEL_VMAX, AccRunSpec, run_one


@dataclass
class AccelerationExperiment:
    """The rows (table order), the output folder, the wall time [s] and the files written."""

    rows: list[dict[str, Any]]
    out_dir: Path
    wall_time_s: float
    files: list[Path] = field(default_factory=list)


def _select(value: list[str] | None, known: dict[str, Any], default: tuple[str, ...], what: str) -> list[str]:
    if value is None:
        return list(default)
    bad = [v for v in value if v not in known]
    if bad or not value or len(set(value)) != len(value):
        hint = did_you_mean(bad[0], known) if bad else ""
        raise ConfigError(f"{what} must be distinct names among {list(known)}, got {value!r}{hint}", name=what,
                          value=value)
    return list(value)


def experiment_specs(tasks: list[str], variants: list[str], solver: str) -> list[AccRunSpec]:
    """The runs of the selection, in table order (task, variant)."""
    return [AccRunSpec(t, v, solver if VARIANTS[v][3] else None) for t in tasks for v in variants]


def gains_of(variants: list[str]) -> dict[str, dict[str, float]]:
    """The ``[acceleration]`` gains of the acceleration-level variants among ``variants`` (stated in the report)."""
    from ...formulation import load_formulation

    return {VARIANTS[v][1]: dict(load_formulation(VARIANTS[v][1]).tables["acceleration"])
            for v in variants if VARIANTS[v][2]}


def run_acceleration_experiment(out_dir: str | Path = "results/acc_experiment", *, tasks: list[str] | None = None,
                                variants: list[str] | None = None, solver: str = "daqp", dt: float = 0.01,
                                workers: int | None = None, figures: bool = True,
                                progress: bool = True) -> AccelerationExperiment:
    """Run tasks x variants (default: circle and V x the four variants of :data:`~.runs.DEFAULT_VARIANTS`).

    Args:
        out_dir: output folder.
        tasks: among :data:`~.runs.TASKS` (``circle``, ``v``, ``v_corners``).
        variants: among :data:`~.runs.VARIANTS`.
        solver: the QP solver of the QP variants.
        dt: step [s]. workers: processes (default: the available cores).
        figures: write the PNG figures.
        progress: a progress bar of the runs on stderr.

    Raises:
        ConfigError: unknown task, variant or solver; bad dt or workers (before any run).
        OutputError: the folder cannot be written.
    """
    from ...qp.backends import make_backend

    workers = available_cores() if workers is None else workers
    make_backend(solver, 8)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise ConfigError(f"dt must be a finite positive step [s], got {dt!r}", name="dt", value=dt)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}", name="workers", value=workers)
    chosen = _select(variants, VARIANTS, DEFAULT_VARIANTS, "variants")
    specs = experiment_specs(_select(tasks, TASKS, DEFAULT_TASKS, "tasks"), chosen, solver)
    out = ensure_out_dir(out_dir)
    t0 = time.perf_counter()
    with process_pool(min(workers, len(specs))) as pool:
        rows = run_with_progress(pool, run_one, [(s, str(out), dt) for s in specs], desc="acc-experiment",
                                 enabled=progress)
    wall = time.perf_counter() - t0
    doc: dict[str, Any] = {
        "rows": rows, "wall_time_s": wall, "workers": workers, "solver": solver, "dt_s": dt,
        "gains": gains_of(chosen),
        "limits": {"wheel_velocity_rad_s": WHEEL_VMAX, "joint_velocity_rad_s": JOINT_VMAX,
                   "acceleration_rad_s2": ACC_MAX},
    }
    exp = AccelerationExperiment(rows, out, wall)
    if figures:
        from .figures import make_figures

        exp.files += make_figures(rows, out)
        doc["figures"] = [p.name for p in exp.files]
    from .report import report

    exp.files.append(write_json(out / "experiment.json", doc, indent=2))
    exp.files.append(atomic_write_text(out / "report.md", report(doc)))
    return exp
