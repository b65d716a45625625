"""The sweep's heatmaps: one PNG per metric over the nu x eta grid."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..infra.files import atomic_savefig
from .table import SweepTable

HEATMAPS: tuple[tuple[str, str, bool], ...] = (
    # (metric column, label, higher is better)
    ("max_position_error_m", "max position error [m]", False),
    ("max_abs_theta_dot_rad_s", "max |theta-dot| [rad/s]", False),
    ("saltus_theta_rad_s2", "saltus of theta-dot, max |d theta-dot / dt| [rad/s^2]", False),
    ("saltus_rad_s2", "saltus of q-dot (wheels included) [rad/s^2]", False),
    ("min_w_arm", "min w_arm = det(J_arm J_arm^T)", True),
    ("final_w", "final w = det(J J^T)", True),
)


def _edges(v: np.ndarray, log: bool) -> np.ndarray:
    x = np.log10(v) if log else np.asarray(v, dtype=float)
    if len(x) == 1:
        half = 0.5 if log else (0.5 * abs(x[0]) if x[0] != 0 else 0.5)
        e = np.array([x[0] - half, x[0] + half])
    else:
        mid = (x[1:] + x[:-1]) / 2
        e = np.r_[x[0] - (mid[0] - x[0]), mid, x[-1] + (x[-1] - mid[-1])]
    return 10.0 ** e if log else e


def _norm(a: np.ndarray):  # type: ignore[no-untyped-def]
    from matplotlib.colors import LogNorm, Normalize

    fin = a[np.isfinite(a)]
    if fin.size and np.all(fin > 0) and fin.max() / fin.min() > 10:
        return LogNorm(vmin=fin.min(), vmax=fin.max()), True
    if fin.size == 0:
        return Normalize(0, 1), False
    lo, hi = float(fin.min()), float(fin.max())
    if lo == hi:
        lo, hi = lo - 0.5 * (abs(lo) or 1), hi + 0.5 * (abs(hi) or 1)
    return Normalize(lo, hi), False


def plot_heatmaps(table: SweepTable, out: str | Path,
                  metrics: Sequence[tuple[str, str, bool]] = HEATMAPS) -> list[Path]:
    """One PNG per metric: nu (rows) x eta (log axis; eta = 0 as its own column at the left).

    Failed cells are grey with an x. Colour scale is logarithmic when the values are positive and
    span more than a decade.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out = Path(out)
    paths = []
    spec = table.spec or {}
    title_ctx = f"{spec.get('task', {}).get('name', '')} task, {spec.get('formulation', {}).get('name', '')}"
    for metric, label, higher_better in metrics:
        if metric not in table.columns:
            continue
        nus, etas, a = table.grid(metric)
        if not np.isfinite(a).any() and not table.failed:
            continue
        failed = np.zeros_like(a, dtype=bool)
        iu = {v: i for i, v in enumerate(nus)}
        ie = {v: j for j, v in enumerate(etas)}
        for r in table.failed:
            failed[iu[r["nu"]], ie[r["eta"]]] = True
        norm, logc = _norm(a)
        cmap = plt.get_cmap("viridis" if higher_better else "viridis_r").with_extremes(bad="0.8")
        zero = bool(len(etas) and etas[0] == 0.0)
        pos = etas[1:] if zero else etas
        ylog = bool(len(nus) > 2 and nus[0] > 0 and nus[-1] / nus[0] > 100)
        y_edges = _edges(nus, ylog)
        widths = ([1] if zero else []) + ([max(3, len(pos))] if len(pos) else [])
        fig = plt.figure(figsize=(2.2 + 0.55 * len(etas) + 1.2, 1.6 + 0.38 * len(nus)))
        gs = fig.add_gridspec(1, len(widths) + 1, width_ratios=[*widths, 0.25], wspace=0.08)
        axes = [fig.add_subplot(gs[0, k]) for k in range(len(widths))]
        cax = fig.add_subplot(gs[0, -1])
        mesh = None
        annotate = a.size <= 225
        fs = 6 if a.size > 64 else 7

        def cell_text(ax, x, y, v, f, cmap=cmap, norm=norm, annotate=annotate, fs=fs):  # type: ignore[no-untyped-def]
            if f:
                ax.text(x, y, "x", ha="center", va="center", fontsize=fs + 1, color="k")
            elif annotate and np.isfinite(v):
                rgba = cmap(norm(v))
                lum = 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2]
                ax.text(x, y, f"{v:.2g}", ha="center", va="center", fontsize=fs,
                        color="w" if lum < 0.5 else "k")

        ym = (np.sqrt(y_edges[1:] * y_edges[:-1]) if ylog else (y_edges[1:] + y_edges[:-1]) / 2)
        k = 0
        if zero:
            ax = axes[k]
            k += 1
            mesh = ax.pcolormesh([-0.5, 0.5], y_edges, np.ma.masked_invalid(a[:, :1]), cmap=cmap, norm=norm)
            ax.set_xticks([0.0], ["0"])
            ax.set_xlim(-0.5, 0.5)
            for i in range(len(nus)):
                cell_text(ax, 0.0, ym[i], a[i, 0], failed[i, 0])
            ax.set_ylabel("nu")
            if ylog:
                ax.set_yscale("log")
        if len(pos):
            ax = axes[k]
            sub = a[:, 1:] if zero else a
            fsub = failed[:, 1:] if zero else failed
            x_edges = _edges(pos, True)
            mesh = ax.pcolormesh(x_edges, y_edges, np.ma.masked_invalid(sub), cmap=cmap, norm=norm)
            ax.set_xscale("log")
            xm = np.sqrt(x_edges[1:] * x_edges[:-1])
            for i in range(len(nus)):
                for j in range(len(pos)):
                    cell_text(ax, xm[j], ym[i], sub[i, j], fsub[i, j])
            if ylog:
                ax.set_yscale("log")
            if zero:
                ax.tick_params(labelleft=False)
            else:
                ax.set_ylabel("nu")
        for ax in axes:
            ax.set_ylim(y_edges[0], y_edges[-1])
            if len(nus) <= 16:
                ax.set_yticks(nus, [f"{v:g}" for v in nus])
                ax.minorticks_off()
        if len(pos):
            ax = axes[-1]
            ax.set_xticks(pos, [f"{v:.2g}" for v in pos], rotation=60 if len(pos) > 4 else 0, fontsize=8)
            ax.minorticks_off()
            ax.set_xlim(x_edges[0], x_edges[-1])
            ax.set_xlabel("eta (log axis)")
        if zero:
            axes[0].set_xlabel("eta = 0" if len(pos) else "eta")
        direction = "higher is better" if higher_better else "lower is better"
        fig.suptitle(f"{label}\n{title_ctx}; {direction}" + ("; x = failed cell" if failed.any() else ""),
                     fontsize=9, y=1.02)
        if mesh is not None:
            cb = fig.colorbar(mesh, cax=cax)
            cb.set_label(("log scale" if logc else "linear scale"), fontsize=8)
        p = out / f"heatmap_{metric}.png"
        try:
            atomic_savefig(fig, p, dpi=110, bbox_inches="tight")
        finally:
            plt.close(fig)
        paths.append(p)
    return paths
