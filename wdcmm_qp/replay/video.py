"""The replay as a moving picture: a GIF (matplotlib's pillow writer) or an MP4 (ffmpeg).

The same content as the page (:mod:`.html`), drawn with matplotlib: the 3-D scene on the left, w_arm(t)
and |r_d - r|(t) on the right with a marker at the shown instant; the actual path is coloured by w_arm.
"""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OutputError
from ..infra.files import atomic_path
from ..infra.progress import tick
from .html import COLOURS
from .scene import Scene
from .source import ffmpeg_exe


def _axes(s: Scene) -> tuple[Any, Any, Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.6, 5.4), dpi=80)  # 768 x 432 pixels (even, as H.264 wants); no pyplot state
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 3, (1, 2), projection="3d")
    aw, ae = fig.add_subplot(2, 3, 3), fig.add_subplot(2, 3, 6)
    lo, hi = s.bounds
    pad = 0.05 * max(float(np.max(hi - lo)), 0.1)
    lo, hi = lo - pad, hi + pad
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(max(lo[2], -pad), hi[2]),
           xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
    ax.set_box_aspect(tuple(hi - [lo[0], lo[1], max(lo[2], -pad)]))
    ax.view_init(elev=25, azim=-50)
    ax.plot(*s.base_path.T, color=COLOURS["base"], lw=1, label="platform path (C)")
    ax.plot(*s.desired.T, color=COLOURS["desired"], lw=5, alpha=0.7, label="desired path r_d")
    seg = np.stack([s.actual[:-1], s.actual[1:]], axis=1)
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    lc = Line3DCollection(seg, cmap="viridis", linewidths=1.5, label="actual path r (colour: w_arm)")
    lc.set_array(s.w_arm[:-1])
    ax.add_collection(lc)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title(s.label, fontsize=9)
    aw.plot(s.path_t, s.w_arm, color=COLOURS["w_arm"])
    aw.set_title("arm manipulability w_arm", fontsize=9)
    ae.plot(s.path_t, s.error * 1e3, color=COLOURS["error"])
    ae.set(xlabel="t [s]")
    ae.set_title("position error |r_d - r| [mm]", fontsize=9)
    fig.tight_layout()
    cax = fig.add_axes((0.02, 0.18, 0.012, 0.4))
    fig.colorbar(lc, cax=cax)
    cax.set_title("w_arm", fontsize=8)
    cax.tick_params(labelsize=7)
    return fig, ax, aw, ae


class _Frames:
    """The figure drawn once without its moving parts; each instant then redraws only those (blitting)."""

    def __init__(self, s: Scene) -> None:
        self.s = s
        self.fig, ax, aw, ae = _axes(s)
        kw = {"animated": True}
        self.body, = ax.plot([], [], [], color=COLOURS["body"], lw=2, **kw)
        self.wheels, = ax.plot([], [], [], color="#222222", lw=1.5, **kw)
        self.heading, = ax.plot([], [], [], color=COLOURS["heading"], lw=2.5, **kw)
        self.arm, = ax.plot([], [], [], color=COLOURS["arm"], lw=3, marker="o", ms=3, mfc="#111111",
                            mec="#111111", **kw)
        self.w_now, = aw.plot([], [], "o", color=COLOURS["heading"], **kw)
        self.e_now, = ae.plot([], [], "o", color=COLOURS["heading"], **kw)
        self.clock = ax.text2D(0.75, 0.02, "", transform=ax.transAxes, **kw)
        canvas = self.fig.canvas
        canvas.draw()
        self.background = canvas.copy_from_bbox(self.fig.bbox)  # type: ignore[attr-defined]
        self.size = canvas.get_width_height()

    def rgb(self, k: int) -> np.ndarray:
        """The picture at shown instant k, (height, width, 3) uint8."""
        s, canvas = self.s, self.fig.canvas
        canvas.restore_region(self.background)  # type: ignore[attr-defined]
        for line, pts in ((self.body, s.body[k]), (self.wheels, s.wheels[k]), (self.heading, s.heading[k]),
                          (self.arm, s.arm[k])):
            line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        self.w_now.set_data([s.t[k]], [s.w_now[k]])
        self.e_now.set_data([s.t[k]], [s.error_now[k] * 1e3])
        self.clock.set_text(f"t = {s.t[k]:.2f} s")
        for a in (self.body, self.wheels, self.heading, self.arm, self.w_now, self.e_now, self.clock):
            a.axes.draw_artist(a)
        return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()  # type: ignore[attr-defined]

    def close(self) -> None:
        self.fig.clear()


def _write_gif(frames: _Frames, tmp: Path, fps: float) -> None:
    """Pillow's GIF writer, every frame on the palette of the first (lines stay crisp, colours steady)."""
    from PIL import Image

    first = Image.fromarray(frames.rgb(0)).quantize(colors=255, dither=Image.Dither.NONE)
    rest = []
    for k in range(1, frames.s.n_frames):
        rest.append(Image.fromarray(frames.rgb(k)).quantize(palette=first, dither=Image.Dither.NONE))
        tick(k + 1)  # frames drawn, for a command's progress bar
    first.save(tmp, format="GIF", save_all=True, append_images=rest, duration=int(round(1000 / fps)), loop=0)


def _write_mp4(frames: _Frames, tmp: Path, fps: float, exe: str) -> None:
    """H.264 through ffmpeg, raw RGB frames on its standard input."""
    w, h = frames.size
    cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-r",
           f"{fps:g}", "-i", "-", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-f", "mp4", str(tmp)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdin is not None
    try:
        for k in range(frames.s.n_frames):
            proc.stdin.write(frames.rgb(k).tobytes())
            tick(k + 1)  # frames drawn, for a command's progress bar
        proc.stdin.close()
    except BrokenPipeError:
        pass
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    if proc.wait() != 0:
        raise OutputError(f"ffmpeg ({exe}) could not write the MP4: {' '.join(err.split())[:300]}")


def write_video(s: Scene, path: str | Path, *, fps: float | None = None) -> Path:
    """Write the replay of ``s`` as a GIF or MP4 (by the suffix of ``path``), atomically.

    Args:
        fps: shown instants per second (default: the run's own pace, between 5 and 25).

    Raises:
        OutputError: the file is refused or cannot be written, or (MP4) no ffmpeg is found.
    """
    p = Path(path)
    span = float(s.t[-1] - s.t[0])
    rate = fps if fps is not None else float(np.clip((s.n_frames - 1) / span if span > 0 else 10.0, 5, 25))
    mp4 = p.suffix.lower() == ".mp4"
    exe = ffmpeg_exe() if mp4 else ""
    frames = _Frames(s)
    try:
        with atomic_path(p) as tmp:
            if mp4:
                _write_mp4(frames, tmp, rate, exe)
            else:
                _write_gif(frames, tmp, rate)
    finally:
        frames.close()
    return p
