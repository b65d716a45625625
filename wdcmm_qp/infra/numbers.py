"""How numbers are written in reports, tables and messages: one rule everywhere.

``fmt_number(0.000123)`` -> ``"0.000123"``, ``fmt_number(2.06e-10, "m")`` -> ``"2.06e-10 m"``,
``fmt_number(12)`` -> ``"12"``, ``fmt_number(None)`` -> ``"n/a"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def fmt_number(x: Any, unit: str = "", *, digits: int = 3, missing: str = "n/a") -> str:
    """``x`` with ``digits`` significant digits (``%g`` style), then ``unit`` if given.

    Integers are written in full, booleans as ``true``/``false``; ``None``, NaN and +-inf, and
    anything that is not a number, as ``missing`` (without the unit). Strings pass through.
    """
    if isinstance(x, str):
        return x
    if isinstance(x, (bool, np.bool_)):
        s = "true" if x else "false"
    elif isinstance(x, (int, np.integer)):
        s = str(int(x))
    elif isinstance(x, (float, np.floating)) and math.isfinite(float(x)):
        s = f"{float(x):.{digits}g}"
    else:
        return missing
    return f"{s} {unit}" if unit else s


def fmt_percent(x: float | None, *, digits: int = 0, missing: str = "n/a") -> str:
    """A fraction as a percentage (``0.834`` -> ``"83%"``)."""
    if x is None or not math.isfinite(float(x)):
        return missing
    return f"{100 * float(x):.{digits}f}%"
