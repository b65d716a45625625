"""A trajectory from samples (t, x, y, z), interpolated by a cubic spline; CSV reading and writing.

The samples are interpolated with scipy's ``CubicSpline`` (not-a-knot ends), which is C2, so the
desired velocity is the spline's derivative and has no jumps. A path with corners is given by
listing the sample times where the velocity may jump (``velocity_jumps``): the spline is split there
into independent pieces, and those times become breakpoints.

CSV format: one sample per line, ``t, x, y, z`` ([s], [m]); an optional header line (e.g.
``t,x,y,z``) and lines starting with ``#`` are skipped. Times start at 0 and increase strictly.
"""

from __future__ import annotations

import bisect
import csv
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, OutputError
from ..infra.suggest import checked_keywords
from .base import AbsoluteTrajectory, Accelerator, Evaluator

MIN_SAMPLES = 4


@checked_keywords
@dataclass(frozen=True, kw_only=True)
class SampledTrajectory(AbsoluteTrajectory):
    """Through world samples r(t_i) [m] at times t_i [s] (t_0 = 0, strictly increasing).

    Attributes:
        t: sample times [s], at least 4.
        points: (x, y, z) at each time [m].
        velocity_jumps: sample times in (0, D) where the velocity may jump (the spline is split there) [s].
        source: the CSV file the samples were read from, if any (recorded only).
        duration: the last sample time [s] (set from ``t``).
    """

    t: tuple[float, ...]
    points: tuple[tuple[float, float, float], ...]
    velocity_jumps: tuple[float, ...] = ()
    source: str | None = None
    duration: float = field(default=0.0, init=False)
    name: str = field(default="samples", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        t, pts = check_samples(self.t, self.points, where=self.source or "samples")
        self._set("t", tuple(t.tolist()))
        self._set("points", tuple(tuple(p) for p in pts.tolist()))
        self._set("duration", float(t[-1]))
        corners = []
        for c in self.velocity_jumps:
            i = int(np.argmin(np.abs(t - float(c))))
            if not (0 < i < len(t) - 1) or abs(t[i] - float(c)) > 1e-9 * t[-1]:
                raise ConfigError(f"corner time {c!r} s is not an inner sample time", name="velocity_jumps", value=c)
            corners.append(i)
        self._set("velocity_jumps", tuple(float(t[i]) for i in sorted(set(corners))))
        self._set("_cuts", [0, *sorted(set(corners)), len(t) - 1])

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return self.velocity_jumps

    def _absolute_evaluator(self) -> Evaluator:
        from scipy.interpolate import CubicSpline

        t, pts, cuts = np.array(self.t), np.array(self.points), self._cuts  # type: ignore[attr-defined]
        pieces = [CubicSpline(t[a:b + 1], pts[a:b + 1], axis=0) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
        derivs = [p.derivative() for p in pieces]
        inner = list(self.velocity_jumps)

        def ev(tt: float, side: int) -> tuple[np.ndarray, np.ndarray]:
            k = (bisect.bisect_right if side > 0 else bisect.bisect_left)(inner, tt)
            return pieces[k](tt), derivs[k](tt)

        return ev

    def _absolute_accelerator(self) -> Accelerator:
        """The second derivative of each spline piece (continuous inside a piece: the spline is C2)."""
        from scipy.interpolate import CubicSpline

        t, pts, cuts = np.array(self.t), np.array(self.points), self._cuts  # type: ignore[attr-defined]
        second = [CubicSpline(t[a:b + 1], pts[a:b + 1], axis=0).derivative(2)
                  for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
        inner = list(self.velocity_jumps)

        def acc(tt: float, side: int) -> np.ndarray:
            k = (bisect.bisect_right if side > 0 else bisect.bisect_left)(inner, tt)
            return np.asarray(second[k](tt))

        return acc

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        d.pop("_cuts", None)
        t, pts = d.pop("t"), d.pop("points")
        digest = hashlib.sha256(np.array([t, *np.array(pts).T.tolist()]).tobytes()).hexdigest()[:16]
        d.update(n_samples=len(t), t_range=[t[0], t[-1]], first_point=pts[0], last_point=pts[-1],
                 samples_sha256=digest)
        return d


def check_samples(t: Any, points: Any, *, where: str = "samples") -> tuple[np.ndarray, np.ndarray]:
    """Validated (N,) times and (N, 3) points, or a ConfigError naming the bad value and its index."""
    try:
        tt = np.array([float(v) for v in t], dtype=float)
        pp = np.array([[float(v) for v in p] for p in points], dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: times and points must be numbers: {exc}", name="samples", value=where) from None
    if pp.ndim != 2 or pp.shape[1] != 3 or len(pp) != len(tt):
        raise ConfigError(f"{where}: need N times and N points (x, y, z); got {len(tt)} times and points of "
                          f"shape {pp.shape}", name="samples", value=pp.shape)
    if len(tt) < MIN_SAMPLES:
        raise ConfigError(f"{where}: a spline needs at least {MIN_SAMPLES} samples, got {len(tt)}",
                          name="samples", value=len(tt))
    for i in range(len(tt)):
        if not (math.isfinite(tt[i]) and np.all(np.isfinite(pp[i]))):
            raise ConfigError(f"{where}: sample {i} is not finite: t = {float(tt[i])!r}, point = {pp[i].tolist()}",
                              name="samples", value=[float(tt[i]), *pp[i].tolist()])
    if tt[0] != 0.0:
        raise ConfigError(f"{where}: the first sample time must be 0 s, got {float(tt[0])!r}", name="t",
                          value=float(tt[0]))
    bad = np.flatnonzero(np.diff(tt) <= 0)
    if len(bad):
        i = int(bad[0])
        raise ConfigError(f"{where}: times must increase strictly; sample {i + 1} has t = {float(tt[i + 1])!r} s after "
                          f"t = {float(tt[i])!r} s", name="t", value=float(tt[i + 1]))
    return tt, pp


MAX_LINE = 4096
"""The longest line of a trajectory CSV [characters] (four numbers need under 100)."""


def read_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(times (N,), points (N, 3)) from a CSV file of ``t, x, y, z`` rows (validated).

    Raises:
        ConfigError: the file cannot be read (not a regular file, over 64 MiB, not UTF-8, a line over
            :data:`MAX_LINE` characters), a row is not 4 numbers, or the samples are bad.
    """
    from ..infra.inputs import read_input_text

    p = Path(path)
    text = read_input_text(p, what="trajectory CSV", max_line=MAX_LINE)
    rows: list[list[float]] = []
    try:
        numbered = list(enumerate(csv.reader(text.splitlines()), start=1))
    except csv.Error as exc:
        raise ConfigError(f"{p}: not CSV: {exc}", name="task", value=str(p)) from None
    for lineno, row in numbered:
        if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
            continue
        try:
            vals = [float(v) for v in row]
        except ValueError:
            if not rows and all(not _is_number(v) for v in row):
                continue  # a header line
            raise ConfigError(f"{p}:{lineno}: not a row of numbers t, x, y, z: {','.join(row)!r}",
                              name="task", value=row) from None
        if len(vals) != 4:
            raise ConfigError(f"{p}:{lineno}: expected 4 values t, x, y, z, got {len(vals)}", name="task", value=row)
        rows.append(vals)
    a = np.array(rows, dtype=float).reshape(-1, 4)
    return check_samples(a[:, 0], a[:, 1:], where=str(p))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def write_csv(path: str | Path, t: Any, points: Any) -> Path:
    """Write samples as a ``t,x,y,z`` CSV with a header, every float in full precision (round-trips exactly)."""
    tt, pp = np.asarray(t, dtype=float), np.asarray(points, dtype=float)
    p = Path(path)
    lines = ["t,x,y,z"] + [",".join(repr(float(v)) for v in (ti, *pi)) for ti, pi in zip(tt, pp, strict=True)]
    try:
        p.write_text("\n".join(lines) + "\n")
    except OSError as exc:
        raise OutputError(f"cannot write samples to {str(p)!r}: {exc}") from exc
    return p
