"""``run_constrained_experiment``: the runs, ``experiment.json``, ``report.md`` and the figures."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...errors import ConfigError
from ...infra.files import atomic_write_text, ensure_out_dir, write_json
from ...infra.parallel import available_cores
from .metrics import NEIGHBOURS, PATH_SAMPLES
from .report import acceptance, report
from .runs import JOINT_VMAX, SCHEMES, TASKS, VARIANTS, WHEEL_VMAX, experiment_specs, run_specs, select


@dataclass
class ConstrainedExperiment:
    """The rows (one per run, in table order), the acceptance checks, the output folder, the
    wall time [s] and the files written."""

    rows: list[dict[str, Any]]
    checks: list[dict[str, Any]]
    out_dir: Path
    wall_time_s: float
    files: list[Path] = field(default_factory=list)


def check_common(solver: str, dt: float, workers: int) -> None:
    """ConfigError for an unknown solver, a bad step or worker count (before anything runs)."""
    from ...qp.backends import make_backend

    make_backend(solver, 8)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise ConfigError(f"dt must be a finite positive step [s], got {dt!r}", name="dt", value=dt)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}", name="workers", value=workers)


def run_constrained_experiment(out_dir: str | Path = "results/qp_experiment", *, tasks: list[str] | None = None,
                               schemes: list[str] | None = None, variants: list[str] | None = None,
                               solver: str = "daqp", dt: float = 0.01, workers: int | None = None,
                               figures: bool = True, progress: bool = True) -> ConstrainedExperiment:
    """Run tasks x schemes x variants (default all: 2 x 2 x 6 = 24 runs) and write the results.

    Args:
        out_dir: output folder (runs, ``experiment.json``, ``report.md``, figures).
        tasks: among :data:`~.runs.TASKS` (``circle``, ``v``). schemes: among :data:`~.runs.SCHEMES`
            (``scheme1``, ``wdcmm``). variants: among :data:`~.runs.VARIANTS` (``closed``,
            ``clipped``, ``qp``, ``priority``, ``timescaled``, ``plan``: the whole-task plan, its run
            cached in ``out_dir``, :mod:`.plan_rows`).
        solver: QP solver of the QP variants.
        dt: step [s]. workers: processes (default: the available cores).
        figures: write the PNG figures.
        progress: a progress bar of the runs on stderr.

    Raises:
        ConfigError: unknown task, scheme, variant or solver; bad dt or workers.
        OutputError: the folder cannot be written.
    """
    workers = available_cores() if workers is None else workers
    check_common(solver, dt, workers)
    specs = experiment_specs(select(tasks, TASKS, "tasks"), select(schemes, SCHEMES, "schemes"),
                             select(variants, VARIANTS, "variants"), solver)
    out = ensure_out_dir(out_dir)
    t0 = time.perf_counter()
    rows = run_specs(specs, out, dt, workers, progress=progress)
    wall = time.perf_counter() - t0
    checks = acceptance(rows)
    doc: dict[str, Any] = {
        "rows": rows, "acceptance": checks, "wall_time_s": wall, "workers": workers, "solver": solver, "dt_s": dt,
        "limits": {"wheel_velocity_rad_s": WHEEL_VMAX, "joint_velocity_rad_s": JOINT_VMAX},
        "path_distance": {"samples": PATH_SAMPLES, "neighbours": NEIGHBOURS},
        "path_sampling_error_m": {r["task_key"]: r["path_sampling_error_m"] for r in rows
                                  if "path_sampling_error_m" in r},
    }
    exp = ConstrainedExperiment(rows, checks, out, wall)
    if figures:
        from .figures import make_figures

        exp.files += make_figures(rows, out)
        doc["figures"] = [p.name for p in exp.files]
    exp.files.append(write_json(out / "experiment.json", doc, indent=2))
    exp.files.append(atomic_write_text(out / "report.md", report(doc)))
    return exp


__all__ = ["ConstrainedExperiment", "check_common", "run_constrained_experiment"]
