"""Figures of the acceleration experiment, drawn from the saved runs: one PNG per task, one line per
variant, four panels over time: position error, max_i abs(thetadot_i), max_i abs(thetaddot_i) and
w_arm / w_arm(0)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ...infra.files import atomic_savefig
from ...result import SimulationResult
from .runs import accelerations

FLOOR = 1e-12  # [m], the smallest value drawn on a log axis


def make_figures(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """``acc_<task>.png`` per task; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    for task in dict.fromkeys(r["task"] for r in rows):
        fig, ax = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
        for r in rows:
            path = out / f"{r['run']}.npz"
            if r["task"] != task or not path.is_file():
                continue
            res = SimulationResult.load(path)
            qdd, _ = accelerations(res)
            ax[0].semilogy(res.t, np.maximum(res.position_error, FLOOR), label=r["label"])
            ax[1].plot(res.t, np.abs(res.qdot[:, 2:]).max(axis=1))
            ax[2].semilogy(res.t, np.maximum(np.abs(qdd[:, 2:]).max(axis=1), FLOOR))
            ax[3].plot(res.t, res.w_arm / res.w_arm[0])
        for a, label in zip(ax, ("position error [m]", "max abs(thetadot) [rad/s]", "max abs(thetaddot) [rad/s^2]",
                                 "w_arm / w_arm(0)"), strict=True):
            a.set_ylabel(label)
            a.grid(True, alpha=0.3)
        ax[0].legend(fontsize=7)
        ax[-1].set_xlabel("t [s]")
        fig.suptitle(f"{task}: velocity level vs acceleration level")
        fig.tight_layout()
        p = out / f"acc_{task}.png"
        atomic_savefig(fig, p, dpi=110)
        plt.close(fig)
        files.append(p)
    return files
