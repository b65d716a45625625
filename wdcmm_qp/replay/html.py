"""The interactive replay: one self-contained HTML page (plotly; plotly.js embedded, nothing fetched).

Left, the 3-D scene (:mod:`.scene`): the desired end-effector path (a wide orange band), the actual
path drawn inside it and coloured by w_arm, the platform's path on the ground, and -- at the instant
the slider shows -- the platform outline, wheels and heading and the arm as links. Right, w_arm(t)
and |r_d - r|(t) [mm] with a marker at that instant. A play button runs the instants at the run's own
pace (at most 25 shown per second).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..infra.files import atomic_path
from .scene import Scene

#: Trace colours (the browser test looks for them in the screenshot).
COLOURS = {"desired": "#ff7f0e", "arm": "#1f4fd8", "body": "#555555", "heading": "#d62728", "base": "#aaaaaa",
           "w_arm": "#2ca02c", "error": "#9467bd"}
_DYNAMIC = ("body", "wheels", "heading", "arm", "ee", "w_now", "e_now")


def _f4(a: np.ndarray) -> list[float | None]:
    """Numbers rounded to 4 decimals (0.1 mm) for the page, NaN as a gap (null)."""
    a = np.round(np.asarray(a, dtype=float), 4)
    return [None if not np.isfinite(v) else v for v in a.tolist()]


def _sig(a: np.ndarray) -> list[float | None]:
    """Numbers to 5 significant digits (w_arm, errors), NaN as a gap (null)."""
    return [float(f"{v:.5g}") if np.isfinite(v) else None for v in np.asarray(a, dtype=float).tolist()]


def _xyz(a: np.ndarray) -> dict[str, list[float | None]]:
    return {"x": _f4(a[:, 0]), "y": _f4(a[:, 1]), "z": _f4(a[:, 2])}


def _dynamic(s: Scene, k: int) -> list[dict[str, Any]]:
    """The traces that move, at shown instant k (in the order of :data:`_DYNAMIC`)."""
    ee = s.arm[k, -1:]
    return [
        {"type": "scatter3d", **_xyz(s.body[k])},
        {"type": "scatter3d", **_xyz(s.wheels[k])},
        {"type": "scatter3d", **_xyz(s.heading[k])},
        {"type": "scatter3d", **_xyz(s.arm[k])},
        {"type": "scatter3d", **_xyz(ee)},
        {"type": "scatter", "x": [float(s.t[k])], "y": _sig(s.w_now[k:k + 1])},
        {"type": "scatter", "x": [float(s.t[k])], "y": _sig(s.error_now[k:k + 1] * 1e3)},
    ]


def build_figure(s: Scene) -> dict[str, Any]:
    """The plotly figure of a scene, as a dict: static traces, the moving ones at the first instant, and one
    frame per instant. Only the layout goes through plotly's (validating, slow) objects; traces are dicts."""
    from plotly.subplots import make_subplots

    fig = make_subplots(rows=2, cols=2, column_widths=[0.66, 0.34], horizontal_spacing=0.06, vertical_spacing=0.14,
                        specs=[[{"type": "scene", "rowspan": 2}, {"type": "xy"}], [None, {"type": "xy"}]],
                        subplot_titles=("", "arm manipulability w_arm", "position error |r_d - r| [mm]"))
    _layout(fig, s)
    doc: dict[str, Any] = fig.to_plotly_json()
    doc["layout"].update(_controls(s))
    in3d = {"type": "scatter3d", "scene": "scene"}
    top, bottom = {"type": "scatter", "xaxis": "x", "yaxis": "y"}, {"type": "scatter", "xaxis": "x2", "yaxis": "y2"}
    static: list[dict[str, Any]] = [
        {**in3d, **_xyz(s.base_path), "mode": "lines", "name": "platform path (C)",
         "line": {"color": COLOURS["base"], "width": 3}},
        {**in3d, **_xyz(s.desired), "mode": "lines", "name": "desired path r_d",
         "line": {"color": COLOURS["desired"], "width": 12}},
        {**in3d, **_xyz(s.actual), "mode": "lines", "name": "actual path r (colour: w_arm)",
         "line": {"color": _sig(s.w_arm), "colorscale": "Viridis", "width": 4,
                  "colorbar": {"title": {"text": "w_arm"}, "x": -0.02, "len": 0.5}}},
        {**top, "x": _f4(s.path_t), "y": _sig(s.w_arm), "mode": "lines", "name": "w_arm(t)", "showlegend": False,
         "line": {"color": COLOURS["w_arm"], "width": 2}},
        {**bottom, "x": _f4(s.path_t), "y": _sig(s.error * 1e3), "mode": "lines", "name": "|r_d - r|(t)",
         "showlegend": False, "line": {"color": COLOURS["error"], "width": 2}},
    ]
    marker_now = {"mode": "markers", "showlegend": False, "marker": {"size": 9, "color": COLOURS["heading"]}}
    styles: list[dict[str, Any]] = [
        {**in3d, "mode": "lines", "name": "platform", "line": {"color": COLOURS["body"], "width": 6}},
        {**in3d, "mode": "lines", "name": "wheels", "showlegend": False, "line": {"color": "#222222", "width": 5}},
        {**in3d, "mode": "lines", "name": "heading", "line": {"color": COLOURS["heading"], "width": 8}},
        {**in3d, "mode": "lines+markers", "name": "arm links", "line": {"color": COLOURS["arm"], "width": 10},
         "marker": {"size": 4, "color": "#111111"}},
        {**in3d, "mode": "markers", "name": "end-effector", "showlegend": False,
         "marker": {"size": 5, "color": COLOURS["heading"]}},
        {**top, **marker_now}, {**bottom, **marker_now},
    ]
    moving = [{**st, **tr, "hoverinfo": "skip"} for st, tr in zip(styles, _dynamic(s, 0), strict=True)]
    doc["data"] = static + moving
    ids = list(range(len(static), len(static) + len(moving)))
    doc["frames"] = [{"name": str(k), "data": _dynamic(s, k), "traces": ids} for k in range(s.n_frames)]
    return doc


def _layout(fig: Any, s: Scene) -> None:
    lo, hi = s.bounds
    pad = 0.05 * max(float(np.max(hi - lo)), 0.1)
    lo, hi = lo - pad, hi + pad
    lo[2] = max(lo[2], -pad)
    span = hi - lo
    ratio = span / span.max()
    fig.update_layout(
        title={"text": s.label, "x": 0.01}, template="plotly_white", margin={"l": 10, "r": 10, "t": 90, "b": 10},
        legend={"orientation": "h", "x": 0.0, "y": 1.0, "yanchor": "bottom"}, height=720, uirevision="replay",
        scene={"xaxis": {"title": {"text": "x [m]"}, "range": [lo[0], hi[0]]},
               "yaxis": {"title": {"text": "y [m]"}, "range": [lo[1], hi[1]]},
               "zaxis": {"title": {"text": "z [m]"}, "range": [lo[2], hi[2]]},
               "aspectmode": "manual", "aspectratio": dict(zip("xyz", map(float, ratio), strict=True)),
               "camera": {"eye": {"x": 1.3, "y": -1.3, "z": 0.9}}, "uirevision": "replay"},
    )
    fig.update_xaxes(title_text="t [s]", row=2, col=2)
    fig.update_xaxes(row=1, col=2, matches="x2")


def _controls(s: Scene) -> dict[str, Any]:
    """The play/pause buttons and the time slider (plain layout entries, one slider step per instant)."""
    span_t = float(s.t[-1] - s.t[0])
    ms = max(40, int(round(1000 * span_t / max(s.n_frames - 1, 1))))
    anim = {"mode": "immediate", "frame": {"duration": 0, "redraw": True}, "transition": {"duration": 0}}
    play = {"frame": {"duration": ms, "redraw": True}, "fromcurrent": True, "transition": {"duration": 0}}
    steps = [{"method": "animate", "label": f"{s.t[k]:.2f}", "args": [[str(k)], anim]} for k in range(s.n_frames)]
    return {
        "updatemenus": [{"type": "buttons", "direction": "left", "x": 0.0, "y": -0.02, "xanchor": "left",
                         "yanchor": "top", "showactive": False,
                         "buttons": [{"label": "play", "method": "animate", "args": [None, play]},
                                     {"label": "pause", "method": "animate", "args": [[None], anim]}]}],
        "sliders": [{"active": 0, "x": 0.12, "len": 0.86, "y": -0.02, "yanchor": "top", "steps": steps,
                     "currentvalue": {"prefix": "t = ", "suffix": " s"}, "pad": {"t": 10}}],
    }


def write_html(s: Scene, path: str | Path) -> Path:
    """Write the replay page of ``s`` to ``path`` (atomically; plotly.js embedded, no network needed).

    Raises:
        OutputError: the file is refused or cannot be written.
    """
    import plotly.io as pio

    doc = build_figure(s)
    with atomic_path(path) as tmp:
        pio.write_html(doc, tmp, include_plotlyjs=True, full_html=True, auto_play=False, validate=False,
                       config={"responsive": True, "displaylogo": False})
    return Path(path)
