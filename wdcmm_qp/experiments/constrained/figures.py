"""Figures of the constrained experiment, drawn from the saved runs.

One panel per (task, scheme), one line per variant: position error, distance to the geometric
path, max_i abs(thetadot_i) and w_arm / w_arm(0) over time; and for the time-scaled runs the lag
t - tau(t) and the progress rate d tau / dt.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ...infra.files import atomic_savefig
from ...result import SimulationResult
from .metrics import task_path, w_arm_ratio
from .runs import JOINT_VMAX, SCHEMES, TASKS, load_run

FLOOR = 1e-12  # [m], the smallest value drawn on a log axis


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _panels(rows: list[dict[str, Any]]) -> list[tuple[str, str]]:
    keys = {(r["task_key"], r["scheme_key"]) for r in rows}
    return [(t, s) for t in TASKS for s in SCHEMES if (t, s) in keys]


def _series(rows: list[dict[str, Any]], out: Path) -> dict[str, dict[str, np.ndarray]]:
    """Per run: t, error, distance to path, max abs(thetadot), w_arm ratio (and tau, sigma when time-scaled)."""
    from ...trajectories import make_trajectory

    series = {}
    for r in rows:
        res: SimulationResult | None = load_run(out, r["run"])
        if res is None:
            continue
        path, _ = task_path(make_trajectory(r["task_key"]), res.r[0])
        s = {"t": res.t, "error": res.position_error, "distance": path.distance(res.r),
             "theta_dot": np.abs(res.qdot[:, 2:]).max(axis=1), "w_ratio": w_arm_ratio(res.w_arm)}
        if "progress_tau" in res.extra:
            s["tau"] = res.extra["progress_tau"]
            s["sigma"] = res.extra.get("progress_rate", np.full(len(res.t), np.nan))
        series[r["run"]] = s
    return series


def make_figures(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """Write the PNG figures into ``out``; their paths."""
    plt = _plt()
    series = _series(rows, out)
    panels = _panels(rows)
    files = []
    plots = (("error", "constrained_error.png", "position error [m]", True),
             ("distance", "constrained_path_distance.png", "distance to the path [m]", True),
             ("theta_dot", "constrained_theta_dot.png", "max abs(θ̇ᵢ) [rad/s]", False),
             ("w_ratio", "constrained_w_arm.png", "w_arm / w_arm(0)", True))
    for what, fname, ylab, log in plots:
        fig, axes = plt.subplots(1, len(panels), figsize=(4.8 * len(panels), 4), squeeze=False)
        for ax, (t, s) in zip(axes[0], panels, strict=True):
            for r in rows:
                if (r["task_key"], r["scheme_key"]) == (t, s) and r["run"] in series:
                    d = series[r["run"]]
                    y = np.maximum(d[what], FLOOR) if log else d[what]
                    ax.plot(d["t"], y, lw=0.9, label=r["variant"])
            if log:
                ax.set_yscale("log")
            if what == "theta_dot":
                ax.axhline(JOINT_VMAX, color="k", ls=":", lw=0.8)
            ax.set_title(f"{TASKS[t]}, {SCHEMES[s].split(' (')[0]}", fontsize=9)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(ylab)
        axes[0][0].legend(fontsize=7)
        files.append(_save(plt, fig, out / fname))
    scaled = [r for r in rows if r["run"] in series and "tau" in series[r["run"]]]
    if scaled:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
        for r in scaled:
            d = series[r["run"]]
            label = f"{r['task']}, {r['scheme'].split(' (')[0]}"
            a1.plot(d["t"], d["t"] - d["tau"], lw=0.9, label=label)
            a2.plot(d["t"], d["sigma"], lw=0.9, label=label)
        a1.set_ylabel("lag t − τ(t) [s]")
        a2.set_ylabel("progress rate dτ/dt [-]")
        for a in (a1, a2):
            a.set_xlabel("t [s]")
        a1.legend(fontsize=7)
        files.append(_save(plt, fig, out / "constrained_progress.png"))
    return files


def _save(plt: Any, fig: Any, path: Path) -> Path:
    fig.tight_layout()
    try:
        atomic_savefig(fig, path, dpi=90)  # the output rule of wdcmm_qp.infra.manifest
    finally:
        plt.close(fig)
    return path
