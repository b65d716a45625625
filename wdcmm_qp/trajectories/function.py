"""A trajectory from a Python callable ``f(t)``.

``f(t)`` returns the desired world position r_d(t) [m] (3 numbers), or the pair
``(r_d(t), v_d(t))`` [m], [m/s]. With the position only, the velocity is its numerical
derivative: a fourth-order central difference with step ``fd_step`` (one-sided near the ends and
the velocity jumps, so ``f`` is only called on [0, D]); its error is of order
``fd_step^4 |r_d^(5)|`` plus round-off ``1e-16 |r_d| / fd_step``, about 1e-12 m/s for paths of
metres over seconds.

Velocity jumps: list them in ``velocity_jumps``; at such a time the one-sided values are
``f`` just before and just after it (one floating-point step away).

Acceleration: a finite difference within each smooth stretch (:mod:`.differences`, step
``fd_step``): of ``v_d`` when ``f`` gives it, else the second difference of the position (error of
order ``fd_step^4 |r_d^(6)|`` plus ``1e-16 |r_d| / fd_step^2``, about 1e-10 m/s^2).
"""

from __future__ import annotations

import bisect
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..infra.suggest import checked_keywords
from .base import AbsoluteTrajectory, Accelerator, Evaluator, check_number


@checked_keywords
@dataclass(frozen=True, kw_only=True)
class CallableTrajectory(AbsoluteTrajectory):
    """The world position (and optionally velocity) given by ``function(t)`` on [0, duration].

    Attributes:
        function: ``t [s] -> r_d [m]`` or ``t -> (r_d [m], v_d [m/s])``.
        duration: D [s].
        velocity_jumps: times in (0, D) where the velocity jumps [s].
        fd_step: finite-difference step when ``function`` returns the position only [s].
    """

    function: Callable[[float], Any]
    duration: float
    velocity_jumps: tuple[float, ...] = ()
    fd_step: float = 1e-3
    name: str = field(default="callable", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not callable(self.function):
            raise ConfigError(f"function must be callable t -> position, got {self.function!r}",
                              name="function", value=self.function)
        D = check_number("duration", self.duration)
        self._set("duration", D)
        self._set("fd_step", check_number("fd_step", self.fd_step))
        try:
            jumps = sorted({check_number("velocity_jumps", float(v)) for v in self.velocity_jumps})
        except (TypeError, ValueError):
            raise ConfigError(f"velocity_jumps must be a list of times [s], got {self.velocity_jumps!r}",
                              name="velocity_jumps", value=self.velocity_jumps) from None
        if any(not 0.0 < v < D for v in jumps):
            raise ConfigError(f"velocity_jumps must lie in (0, {D:g}) s, got {jumps}", name="velocity_jumps",
                              value=jumps)
        self._set("velocity_jumps", tuple(jumps))
        knots = [0.0, *jumps, D]
        shortest = min(b - a for a, b in zip(knots[:-1], knots[1:], strict=True))
        if 8 * self.fd_step > shortest:
            raise ConfigError(f"fd_step {self.fd_step:g} s is too large for a smooth stretch of {shortest:g} s "
                              "(needs 8 fd_step at most)", name="fd_step", value=self.fd_step)
        self._set("_knots", knots)
        pairs = {self._shape_of(t) for t in sorted({0.0, D / 2, D, *jumps})}
        if len(pairs) > 1:
            raise ConfigError(f"{self.label} returns a position at some times and a (position, velocity) pair at "
                              "others", name="function", value=self.label)
        self._set("_pairs", pairs.pop())

    @property
    def label(self) -> str:
        """``module:qualname`` of the function."""
        f = self.function
        mod = str(getattr(f, "__module__", "?"))
        mod = getattr(sys.modules.get(mod), "__file__", None) or mod if mod.startswith("_wdcmm_file_") else mod
        return f"{mod}:{getattr(f, '__qualname__', type(f).__name__)}"

    def _call(self, t: float) -> tuple[np.ndarray, np.ndarray | None]:
        try:
            out = self.function(t)
        except Exception as exc:  # noqa: BLE001 - the user's function; reported with the time
            raise ConfigError(f"{self.label}(t={t!r}) raised {type(exc).__name__}: {exc}", name="function",
                              value=self.label) from exc
        try:
            if isinstance(out, tuple) and len(out) == 2:
                r, v = np.asarray(out[0], dtype=float), np.asarray(out[1], dtype=float)
            else:
                r, v = np.asarray(out, dtype=float), None
        except (TypeError, ValueError):
            r, v = np.full(0, np.nan), None
        for what, a in (("position", r), ("velocity", v)):
            if a is not None and (a.shape != (3,) or not np.all(np.isfinite(a))):
                raise ConfigError(f"{self.label}(t={t!r}) must return a position (3 finite numbers) or a pair "
                                  f"(position, velocity); its {what} is {out!r}", name="function", value=out)
        return r, v

    def _shape_of(self, t: float) -> bool:
        return self._call(t)[1] is not None

    def _absolute_evaluator(self) -> Evaluator:
        knots, jumps, h = self._knots, self._knots[1:-1], self.fd_step  # type: ignore[attr-defined]
        pairs = self._pairs  # type: ignore[attr-defined]

        def position(t: float, a: float, b: float) -> np.ndarray:
            # nudged off the ends of the stretch [a, b] when they are jumps, so f is taken on the stretch's side
            if t <= a and a in jumps:
                t = math.nextafter(a, math.inf)
            elif t >= b and b in jumps:
                t = math.nextafter(b, -math.inf)
            return self._call(t)[0]

        def ev(t: float, side: int) -> tuple[np.ndarray, np.ndarray]:
            k = (bisect.bisect_right if side > 0 else bisect.bisect_left)(jumps, t)
            a, b = knots[k], knots[k + 1]
            if pairs:
                tt = t
                if t == a and a in jumps:
                    tt = math.nextafter(a, math.inf)
                elif t == b and b in jumps:
                    tt = math.nextafter(b, -math.inf)
                r, v = self._call(tt)
                return r, v  # type: ignore[return-value]
            f = lambda s: position(s, a, b)  # noqa: E731
            if t - 2 * h >= a and t + 2 * h <= b:
                v = (f(t - 2 * h) - 8 * f(t - h) + 8 * f(t + h) - f(t + 2 * h)) / (12 * h)
            elif t - 2 * h < a:
                v = (-25 * f(t) + 48 * f(t + h) - 36 * f(t + 2 * h) + 16 * f(t + 3 * h) - 3 * f(t + 4 * h)) / (12 * h)
            else:
                v = (25 * f(t) - 48 * f(t - h) + 36 * f(t - 2 * h) - 16 * f(t - 3 * h) + 3 * f(t - 4 * h)) / (12 * h)
            return f(t), v

        return ev

    def _absolute_accelerator(self) -> Accelerator:
        from .differences import stretch_derivative

        knots, jumps, h = self._knots, self._knots[1:-1], self.fd_step  # type: ignore[attr-defined]
        pairs = self._pairs  # type: ignore[attr-defined]

        def acc(t: float, side: int) -> np.ndarray:
            k = (bisect.bisect_right if side > 0 else bisect.bisect_left)(jumps, t)
            a, b = knots[k], knots[k + 1]

            def on_stretch(s: float) -> tuple[np.ndarray, np.ndarray | None]:
                if s <= a and a in jumps:
                    s = math.nextafter(a, math.inf)
                elif s >= b and b in jumps:
                    s = math.nextafter(b, -math.inf)
                return self._call(s)

            if pairs:
                return stretch_derivative(lambda s: on_stretch(s)[1], t, a, b, h=h, order=1)  # type: ignore[arg-type, return-value]
            return stretch_derivative(lambda s: on_stretch(s)[0], t, a, b, h=h, order=2)

        return acc

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return self.velocity_jumps

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in super().to_dict().items() if not k.startswith("_")}
        d["function"] = self.label
        return d
