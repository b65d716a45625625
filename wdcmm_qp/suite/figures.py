"""The suite's figure grids (matplotlib, Agg): one panel per trajectory (rows) and robot (columns),
one line per formulation, from the time series kept in the cell records; the success criterion's
bound dashed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..infra.files import atomic_savefig
from .spec import SuiteSpec

GRIDS = (("errors.png", "error_m", "|r_d - r| [m]", "max_position_error_m"),
         ("w_arm.png", "w_arm_ratio", "w_arm / w_arm(0)", "min_w_arm_ratio"))
"""(file, series, axis label, the criterion's bound drawn dashed); both on a log scale."""


def plot_grids(spec: SuiteSpec, records: dict[str, dict[str, Any]], out: Path) -> list[Path]:
    """Write :data:`GRIDS` into ``out``; the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, cols = len(spec.entries), len(spec.robots)
    colours = {f: plt.get_cmap("tab10")(i % 10) for i, f in enumerate(spec.formulations)}
    written = []
    for name, key, label, bound in GRIDS:
        level = getattr(spec.success, bound)
        fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols + 1.8, 2.0 * rows + 0.6), squeeze=False,
                                 sharex="row", constrained_layout=True)
        for i, e in enumerate(spec.entries):
            for j, robot in enumerate(spec.robots):
                ax = axes[i][j]
                for f in spec.formulations:
                    series = records.get(f"{e.id}__{f}__{robot}", {}).get("series") or {}
                    t, y = series.get("t", []), series.get(key, [])
                    pairs = [(a, b) for a, b in zip(t, y, strict=False) if b > 0]
                    if pairs:
                        ax.plot([a for a, _ in pairs], [b for _, b in pairs], color=colours[f], lw=1.0, label=f)
                if level > 0:
                    ax.axhline(level, color="k", lw=0.7, ls="--")
                ax.set_yscale("log")
                ax.set_title(f"{e.id} / {robot}", fontsize=8)
                ax.tick_params(labelsize=7)
                if j == 0:
                    ax.set_ylabel(label, fontsize=7)
                if i == rows - 1:
                    ax.set_xlabel("t [s]", fontsize=7)
        handles = [plt.Line2D([], [], color=colours[f], label=f) for f in spec.formulations]
        fig.legend(handles=handles, loc="outside right upper", fontsize=7)
        path = out / name
        atomic_savefig(fig, path, dpi=90)
        plt.close(fig)
        written.append(path)
    return written
