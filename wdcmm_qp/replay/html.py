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
    return _gaps(np.round(np.asarray(a, dtype=float), 4))


def _gaps(a: np.ndarray) -> list[float | None]:
    ok = np.isfinite(a)
    if ok.all():
        return a.tolist()  # type: ignore[no-any-return]
    out = a.astype(object)
    out[~ok] = None
    return out.tolist()  # type: ignore[no-any-return]


def _sig(a: np.ndarray) -> list[float | None]:
    """Numbers to 5 significant digits (w_arm, errors), NaN as a gap (null)."""
    a = np.asarray(a, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        digits = 4 - np.floor(np.log10(np.abs(np.where(a == 0, 1.0, a))))
        scale = 10.0 ** np.where(np.isfinite(digits), digits, 0)
        return _gaps(np.round(a * scale) / scale)


def _xyz(a: np.ndarray) -> dict[str, list[float | None]]:
    r = np.round(np.asarray(a, dtype=float), 4)
    return {"x": _gaps(r[:, 0]), "y": _gaps(r[:, 1]), "z": _gaps(r[:, 2])}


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
    """The plotly figure of a scene, as a plain dict (plotly's validating objects take about a second here):
    static traces, the moving ones at the first instant, and one frame per instant."""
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
    ids = list(range(len(static), len(static) + len(moving)))
    return {"data": static + moving, "layout": {**_layout(s), **_controls(s)},
            "frames": [{"name": str(k), "data": _dynamic(s, k), "traces": ids} for k in range(s.n_frames)]}


_TEMPLATE: dict[str, Any] = {}


def _template() -> dict[str, Any]:
    """plotly's ``plotly_white`` look, as layout JSON (built once per process)."""
    if not _TEMPLATE:
        import plotly.io as pio

        _TEMPLATE.update(pio.templates["plotly_white"].to_plotly_json())
    return _TEMPLATE


def _layout(s: Scene) -> dict[str, Any]:
    """The scene (left, 62 % of the width) and the two time plots (right), axis ranges fixed over the run."""
    lo, hi = s.bounds
    pad = 0.05 * max(float(np.max(hi - lo)), 0.1)
    lo, hi = lo - pad, hi + pad
    lo[2] = max(lo[2], -pad)
    ratio = (hi - lo) / (hi - lo).max()
    right = [0.68, 1.0]

    def axis(name: str, k: int) -> dict[str, Any]:
        return {"title": {"text": f"{name} [m]"}, "range": [float(lo[k]), float(hi[k])]}

    def title(text: str, y: float) -> dict[str, Any]:
        return {"text": text, "x": 0.84, "y": y, "xref": "paper", "yref": "paper", "xanchor": "center",
                "yanchor": "bottom", "showarrow": False, "font": {"size": 16}}

    return {
        "template": _template(), "title": {"text": s.label, "x": 0.01}, "height": 720, "uirevision": "replay",
        "margin": {"l": 10, "r": 10, "t": 90, "b": 10},
        "legend": {"orientation": "h", "x": 0.0, "y": 1.0, "yanchor": "bottom"},
        "scene": {"domain": {"x": [0.0, 0.62], "y": [0.0, 1.0]}, "xaxis": axis("x", 0), "yaxis": axis("y", 1),
                  "zaxis": axis("z", 2), "aspectmode": "manual",
                  "aspectratio": dict(zip("xyz", map(float, ratio), strict=True)),
                  "camera": {"eye": {"x": 1.3, "y": -1.3, "z": 0.9}}, "uirevision": "replay"},
        "xaxis": {"anchor": "y", "domain": right, "matches": "x2"},
        "yaxis": {"anchor": "x", "domain": [0.57, 1.0], "exponentformat": "e"},
        "xaxis2": {"anchor": "y2", "domain": right, "title": {"text": "t [s]"}},
        "yaxis2": {"anchor": "x2", "domain": [0.0, 0.43], "exponentformat": "e"},
        "annotations": [title("arm manipulability w_arm", 1.0), title("position error |r_d - r| [mm]", 0.43)],
    }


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
