"""The paper's figures (section IV, Figs. 2-5) as PNG files, from recorded runs.

* Fig. 2: per scheme on the circle, (a)/(c) the 3-D motion (platform path of C on the ground, arm
  stick figures at intervals, end-effector actual and desired path) and (b)/(d) w and w_arm.
* Fig. 3: theta-dot and theta over t, per scheme. Fig. 4: wheel angles and wheel speeds.
* Fig. 5: the V path under Scheme 2 - motion, theta-dot, position error, manipulability; and the
  same for Scheme 1 as an extra figure (the paper does not show it), and the circle's position
  error for both schemes.

Matplotlib is used through its object API with the Agg canvas (no pyplot, no global state).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OutputError
from ..infra.files import atomic_savefig
from ..kinematics import Kinematics
from ..result import SimulationResult
from .claims import CIRCLE_S1, CIRCLE_S2, V_S1, V_S2, frame_points_series

N_STICKS = 11  # arm stick figures drawn per 3-D motion plot
PNG_COMPRESS_LEVEL = 1
"""zlib level of the PNG files: the same pixels as the default 6, files ~5% larger, ~20 ms less a figure."""
TITLE_Y = 1.0
"""Title height of the 2-D panels (axes fraction): where matplotlib's automatic placement puts it
for axes with their ticks below; given, it skips that placement's pass over every tick label."""


def _positive(y: np.ndarray) -> np.ndarray:
    """y with its non-positive entries hidden (NaN), for a log axis."""
    return np.where(y > 0, y, np.nan)


def _figure(w: float, h: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h))  # fixed margins: constrained layout would double the drawing time
    fig.subplots_adjust(left=0.08, right=0.97, bottom=0.07, top=0.95, wspace=0.28, hspace=0.32)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: Path) -> Path:
    try:
        atomic_savefig(fig, path, dpi=100, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(f"cannot write figure {str(path)!r}: {exc}") from exc
    return path


def _motion(ax: Any, kin: Kinematics, res: SimulationResult, title: str) -> None:
    """3-D motion: C's path on the ground, arm sticks at intervals, end-effector actual/desired."""
    from matplotlib import colormaps
    from matplotlib.ticker import MaxNLocator

    pts = frame_points_series(kin, res)
    n = len(res.t)
    idx = np.unique(np.linspace(0, n - 1, N_STICKS).round().astype(int)) if n else np.array([], int)
    ax.plot(res.pose[:, 0], res.pose[:, 1], np.zeros(n), color="tab:green", lw=1.5, label="platform (C)")
    ax.plot(*res.r_d.T, color="k", ls="--", lw=1.2, label="desired path")
    ax.plot(*res.r.T, color="tab:red", lw=1.0, label="end-effector")
    cmap = colormaps["viridis"]  # stick colour: early (dark) to late (yellow)
    for j, k in enumerate(idx):
        c = cmap(j / max(1, len(idx) - 1))
        ax.plot(*pts[k].T, color=c, lw=1.2, marker="o", ms=1.8)
    allp = np.vstack([pts.reshape(-1, 3), res.r_d]) if n else np.zeros((1, 3))
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    lo[2] = min(lo[2], 0.0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(np.maximum(hi - lo, 1e-3))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.zaxis.set_major_locator(MaxNLocator(3))
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="upper left")


def _manip(ax: Any, res: SimulationResult, title: str) -> None:
    ax.semilogy(res.t, _positive(res.w), label="w = det(J J^T)")
    ax.semilogy(res.t, _positive(res.w_arm), label="w_arm = det(J_arm J_arm^T)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("manipulability [m^6]")
    ax.set_title(title, fontsize=10, y=TITLE_Y)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8)


def _series(ax: Any, t: np.ndarray, y: np.ndarray, labels: list[str], ylabel: str, title: str) -> None:
    for i in range(y.shape[1]):
        ax.plot(t, y[:, i], lw=1.1, label=labels[i])
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10, y=TITLE_Y)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=min(3, y.shape[1]))


def _theta_labels(n: int, dot: bool) -> list[str]:
    return [f"theta_{i + 1}{'-dot' if dot else ''}" for i in range(n)]


def _error(ax: Any, runs: list[tuple[SimulationResult, str]], title: str) -> None:
    for res, label in runs:
        ax.semilogy(res.t, _positive(res.position_error), lw=1.0, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position error |r_d - r| [m]")
    ax.set_title(title, fontsize=10, y=TITLE_Y)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


def figure_2(kin: Kinematics, s1: SimulationResult, s2: SimulationResult, path: Path) -> Path:
    """Fig. 2: motion and manipulability on the circle, Scheme 1 (a, b) and Scheme 2 (c, d)."""
    fig = _figure(12, 10)
    _motion(fig.add_subplot(2, 2, 1, projection="3d"), kin, s1, "(a) circle, Scheme 1: motion")
    _manip(fig.add_subplot(2, 2, 2), s1, "(b) circle, Scheme 1: manipulability")
    _motion(fig.add_subplot(2, 2, 3, projection="3d"), kin, s2, "(c) circle, Scheme 2: motion")
    _manip(fig.add_subplot(2, 2, 4), s2, "(d) circle, Scheme 2: manipulability")
    return _save(fig, path)


def figure_3(s1: SimulationResult, s2: SimulationResult, path: Path) -> Path:
    """Fig. 3: theta-dot (a, c) and theta (b, d) on the circle, Scheme 1 (top) and Scheme 2 (bottom)."""
    fig = _figure(12, 8)
    n = s1.q.shape[1] - 2
    for row, (res, sch) in enumerate(((s1, "Scheme 1"), (s2, "Scheme 2"))):
        a, b = ("a", "b") if row == 0 else ("c", "d")
        _series(fig.add_subplot(2, 2, 2 * row + 1), res.t, res.qdot[:, 2:], _theta_labels(n, True),
                "joint velocity theta-dot [rad/s]", f"({a}) circle, {sch}: theta-dot")
        _series(fig.add_subplot(2, 2, 2 * row + 2), res.t, res.q[:, 2:], _theta_labels(n, False),
                "joint angle theta [rad]", f"({b}) circle, {sch}: theta")
    return _save(fig, path)


def figure_4(s1: SimulationResult, s2: SimulationResult, path: Path) -> Path:
    """Fig. 4: wheel angles (a, c) and wheel speeds (b, d) on the circle, per scheme."""
    fig = _figure(12, 8)
    for row, (res, sch) in enumerate(((s1, "Scheme 1"), (s2, "Scheme 2"))):
        a, b = ("a", "b") if row == 0 else ("c", "d")
        _series(fig.add_subplot(2, 2, 2 * row + 1), res.t, res.q[:, :2], ["phi_l", "phi_r"],
                "wheel angle phi [rad]", f"({a}) circle, {sch}: driving-wheel angles")
        _series(fig.add_subplot(2, 2, 2 * row + 2), res.t, res.qdot[:, :2], ["phi_l-dot", "phi_r-dot"],
                "wheel speed phi-dot [rad/s]", f"({b}) circle, {sch}: driving-wheel speeds")
    return _save(fig, path)


def figure_5(kin: Kinematics, res: SimulationResult, scheme: str, path: Path) -> Path:
    """Fig. 5: the V path - (a) motion, (b) theta-dot, (c) position error, (d) w and w_arm."""
    fig = _figure(12, 10)
    n = res.q.shape[1] - 2
    _motion(fig.add_subplot(2, 2, 1, projection="3d"), kin, res, f"(a) V path, {scheme}: motion")
    _series(fig.add_subplot(2, 2, 2), res.t, res.qdot[:, 2:], _theta_labels(n, True),
            "joint velocity theta-dot [rad/s]", f"(b) V path, {scheme}: theta-dot")
    _error(fig.add_subplot(2, 2, 3), [(res, scheme)], f"(c) V path, {scheme}: position error")
    _manip(fig.add_subplot(2, 2, 4), res, f"(d) V path, {scheme}: manipulability")
    return _save(fig, path)


def figure_circle_error(s1: SimulationResult, s2: SimulationResult, path: Path) -> Path:
    """Extra: the circle's position error under both schemes (the paper states Scheme 2's maximum)."""
    fig = _figure(8, 4.5)
    _error(fig.add_subplot(1, 1, 1), [(s1, "Scheme 1"), (s2, "Scheme 2")], "circle: position error")
    return _save(fig, path)


@dataclass(frozen=True)
class FigureSpec:
    """One figure: its file stem, caption, the runs it needs, and how it is drawn."""

    name: str
    caption: str
    runs: tuple[str, ...]
    draw: Callable[[Kinematics, list[SimulationResult], Path], Path]


FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec("fig2_circle_motion_manipulability",
               "Fig. 2 - circle: motion and manipulability (Scheme 1 top, Scheme 2 bottom)",
               (CIRCLE_S1, CIRCLE_S2), lambda kin, r, p: figure_2(kin, r[0], r[1], p)),
    FigureSpec("fig3_circle_joints", "Fig. 3 - circle: theta-dot and theta (Scheme 1 top, Scheme 2 bottom)",
               (CIRCLE_S1, CIRCLE_S2), lambda kin, r, p: figure_3(r[0], r[1], p)),
    FigureSpec("fig4_circle_wheels",
               "Fig. 4 - circle: driving-wheel angles and speeds (Scheme 1 top, Scheme 2 bottom)",
               (CIRCLE_S1, CIRCLE_S2), lambda kin, r, p: figure_4(r[0], r[1], p)),
    FigureSpec("fig_circle_error", "Extra - circle: position error of both schemes",
               (CIRCLE_S1, CIRCLE_S2), lambda kin, r, p: figure_circle_error(r[0], r[1], p)),
    FigureSpec("fig5_v_scheme2", "Fig. 5 - V path, Scheme 2 (WDCMM): motion, theta-dot, error, manipulability",
               (V_S2,), lambda kin, r, p: figure_5(kin, r[0], "Scheme 2", p)),
    FigureSpec("fig5_v_scheme1", "Extra - V path, Scheme 1: the Fig. 5 counterpart (not in the paper)",
               (V_S1,), lambda kin, r, p: figure_5(kin, r[0], "Scheme 1", p)),
)


def make_figures(runs: Mapping[str, SimulationResult], kin: Kinematics, out_dir: str | Path,
                 names: Iterable[str] | None = None) -> dict[str, Path]:
    """Write the figures (all, or those ``names``) whose runs are present into ``out_dir``.

    Returns:
        {figure name: PNG path}, in :data:`FIGURES` order.

    Raises:
        OutputError: a figure cannot be written.
    """
    wanted = None if names is None else set(names)
    d = Path(out_dir)
    out: dict[str, Path] = {}
    for f in FIGURES:
        if (wanted is None or f.name in wanted) and all(r in runs for r in f.runs):
            out[f.name] = f.draw(kin, [runs[r] for r in f.runs], d / f"{f.name}.png")
    return out
