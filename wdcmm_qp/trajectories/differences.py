"""Fourth-order finite differences on a smooth stretch [a, b], for accelerations that are not analytic.

:func:`stretch_derivative` differentiates a function of time that is smooth on [a, b] (and may
jump at a and b) without evaluating it outside [a, b]: the central five-point stencil where
``[t - 2h, t + 2h]`` fits, else the one-sided stencil into the stretch (5 points for a first
derivative, 6 for a second one). Truncation error O(h^4 |f^(5)|) resp. O(h^4 |f^(6)|); rounding
about ``eps |f| / h`` resp. ``eps |f| / h^2`` (1e-13 and 1e-10 for metre-sized paths at h = 1e-3 s).
A stretch shorter than ``8 h`` uses ``h = (b - a) / 8``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: (offsets in units of h, weights * 12 h^order) of each stencil.
_CENTRAL = {1: ((-2, -1, 1, 2), (1.0, -8.0, 8.0, -1.0)), 2: ((-2, -1, 0, 1, 2), (-1.0, 16.0, -30.0, 16.0, -1.0))}
_FORWARD = {1: ((0, 1, 2, 3, 4), (-25.0, 48.0, -36.0, 16.0, -3.0)),
            2: ((0, 1, 2, 3, 4, 5), (45.0, -154.0, 214.0, -156.0, 61.0, -10.0))}


def stretch_derivative(f: Callable[[float], np.ndarray], t: float, a: float, b: float, *, h: float,
                       order: int = 1) -> np.ndarray:
    """``d^order f / dt^order`` at t in [a, b], from values of f on [a, b] only (module docstring).

    Args:
        f: ``t [s] -> value`` (array), smooth on [a, b].
        t: where [s], a <= t <= b. a, b: the stretch [s], a < b.
        h: step [s] (reduced to (b - a) / 8 on a short stretch).
        order: 1 or 2.
    """
    h = min(h, (b - a) / 8.0)
    if t - 2 * h >= a and t + 2 * h <= b:
        offsets, weights = _CENTRAL[order]
        sign = 1.0
    elif t - 2 * h < a:
        offsets, weights = _FORWARD[order]
        sign = 1.0
    else:  # the backward stencil: the forward one mirrored (odd derivatives change sign)
        offsets, weights = _FORWARD[order]
        offsets = tuple(-o for o in offsets)
        sign = -1.0 if order == 1 else 1.0

    def at(s: float) -> np.ndarray:
        return np.asarray(f(min(max(s, a), b)), dtype=float)  # rounding must not leave the stretch

    total = sum(w * at(t + o * h) for o, w in zip(offsets, weights, strict=True))
    return np.asarray(sign * total / (12.0 * h**order))
