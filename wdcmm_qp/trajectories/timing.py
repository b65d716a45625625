"""Timing laws s(t): progress from 0 to 1 over [0, T].

* ``"sin2"`` (the default; the timing of the paper's research group): ``s = sin^2(pi t / (2 T))``,
  rest to rest.
* ``"quintic"``: ``s = 10 u^3 - 15 u^4 + 6 u^5``, ``u = t / T``, rest to rest with zero acceleration
  at both ends.
* ``"linear"``: ``s = t / T``, constant speed; its rate jumps from 0 to 1/T at t = 0 and back at T.

Outside [0, T] the law holds (s = 0 before, 1 after, rate 0). At t = 0 and t = T, ``side``
chooses the one-sided rate: ``+1`` the right-hand limit, ``-1`` the left-hand one.
:func:`time_scaling_acceleration` gives s''(t) the same way (``sin2`` starts and ends with
s'' = +-pi^2 / (2 T^2), a jump from rest; ``quintic`` with s'' = 0).
"""

from __future__ import annotations

import math

from ..errors import ConfigError
from ..infra.suggest import did_you_mean

TIME_SCALINGS = ("sin2", "quintic", "linear")


def check_scaling(kind: str) -> None:
    """ConfigError unless ``kind`` is a known timing law."""
    if kind not in TIME_SCALINGS:
        raise ConfigError(f"unknown time scaling {kind!r}{did_you_mean(kind, TIME_SCALINGS)}; known: "
                          f"{list(TIME_SCALINGS)}",
                          name="scaling", value=kind)


def time_scaling(kind: str, t: float, T: float, side: int = 1) -> tuple[float, float]:
    """s(t) and s'(t) [1/s] of the named law on [0, T] (held outside; ``side`` at the ends)."""
    if t < 0.0 or (t == 0.0 and side < 0):
        return 0.0, 0.0
    if t > T or (t == T and side > 0):
        return 1.0, 0.0
    if kind == "sin2":
        return math.sin(math.pi * t / (2 * T)) ** 2, math.pi / (2 * T) * math.sin(math.pi * t / T)
    u = t / T
    if kind == "quintic":
        return 10 * u**3 - 15 * u**4 + 6 * u**5, (30 * u**2 - 60 * u**3 + 30 * u**4) / T
    return u, 1.0 / T


def time_scaling_acceleration(kind: str, t: float, T: float, side: int = 1) -> float:
    """s''(t) [1/s^2] of the named law on [0, T] (0 outside; ``side`` chooses the limit at the ends)."""
    if t < 0.0 or (t == 0.0 and side < 0) or t > T or (t == T and side > 0):
        return 0.0
    if kind == "sin2":
        return math.pi**2 / (2 * T * T) * math.cos(math.pi * t / T)
    if kind == "quintic":
        u = t / T
        return (60 * u - 180 * u**2 + 120 * u**3) / (T * T)
    return 0.0


def inverse_time_scaling(kind: str, s: float, T: float) -> float:
    """The time t in [0, T] [s] at which the law reaches progress ``s`` in [0, 1] (the laws are increasing)."""
    s = min(max(s, 0.0), 1.0)
    if kind == "sin2":
        return 2 * T / math.pi * math.asin(math.sqrt(s))
    if kind == "linear":
        return s * T
    lo, hi = 0.0, T  # quintic: bisection to the last bit
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if time_scaling(kind, mid, T)[0] < s:
            lo = mid
        else:
            hi = mid
    return hi
