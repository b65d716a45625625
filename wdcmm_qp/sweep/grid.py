"""Grids of the sweep: the text syntax (``0,3,6``, ``lin:A:B:N``, ``log:A:B:N``) and the defaults."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np

from ..errors import ConfigError

DEFAULT_NU = "lin:0:11:12"
"""Default nu grid: 0, 1, ..., 11 (12 values, the paper's nu = 6 included)."""
DEFAULT_ETA = "0,log:1e-5:1:11"
"""Default eta grid: 0 and 11 values from 1e-5 to 1 (half-decade steps; the paper's 0.01 included)."""

_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")
_INT = re.compile(r"^\d+$")


def _number(tok: str, name: str, text: str) -> float:
    tok = tok.strip()
    if not _NUMBER.match(tok):
        raise ConfigError(f"{name}: {tok!r} in {text!r} is not a number", name=name, value=text)
    v = float(tok)
    if not math.isfinite(v):
        raise ConfigError(f"{name}: {tok!r} in {text!r} is not a finite number", name=name, value=text)
    return v


def _range(item: str, name: str, text: str, max_count: int) -> list[float]:
    parts = item.split(":")
    kind = parts[0].strip().lower()
    if len(parts) != 4:
        raise ConfigError(f"{name}: range {item!r} in {text!r} must be {kind}:START:STOP:COUNT",
                          name=name, value=text)
    a = _number(parts[1], name, text)
    b = _number(parts[2], name, text)
    n_txt = parts[3].strip()
    if not _INT.match(n_txt) or int(n_txt) < 1:
        raise ConfigError(f"{name}: range {item!r} in {text!r}: COUNT must be an integer >= 1, got {n_txt!r}",
                          name=name, value=text)
    n = int(n_txt)
    if n > max_count:
        raise ConfigError(f"{name}: range {item!r} in {text!r} has {n} values, more than the cap of {max_count} "
                          "(--max-cells)", name=name, value=text)
    if a > b or (a == b) != (n == 1):
        raise ConfigError(f"{name}: range {item!r} in {text!r}: need START < STOP with COUNT >= 2 "
                          "(or START = STOP with COUNT = 1)", name=name, value=text)
    if kind == "lin":
        vals = np.linspace(a, b, n)
    else:
        if a <= 0:
            raise ConfigError(f"{name}: log range {item!r} in {text!r} needs START > 0", name=name, value=text)
        vals = 10.0 ** np.linspace(math.log10(a), math.log10(b), n)
        vals[0], vals[-1] = a, b
    return [float(v) for v in vals]


#: Most values one ``lin:``/``log:`` range may have when no cap is given.
MAX_RANGE = 10_000_000


def parse_values(text: str | float | Sequence[float], name: str = "value", *,
                 max_count: int | None = None) -> tuple[float, ...]:
    """Parse a grid (``"0,3,6"``, ``"lin:0:12:13"``, ``"0,log:1e-4:1e-1:6"``, or a sequence of numbers).

    Returns the values sorted ascending.

    Args:
        max_count: refuse a range of more values than this before building it (default :data:`MAX_RANGE`).

    Raises:
        ConfigError: empty text or item, malformed number or range, NaN/inf, a negative value,
            a duplicate, or a range beyond ``max_count``; the message quotes the bad text.
    """
    max_count = MAX_RANGE if max_count is None else max_count
    vals: list[float] = []
    if isinstance(text, str):
        if not text.strip():
            raise ConfigError(f"{name}: empty grid {text!r}", name=name, value=text)
        for item in text.split(","):
            it = item.strip()
            if not it:
                raise ConfigError(f"{name}: empty item in {text!r}", name=name, value=text)
            head = it.split(":", 1)[0].strip().lower()
            if ":" in it:
                if head not in ("lin", "log"):
                    raise ConfigError(f"{name}: unknown range kind {head!r} in {text!r}; use lin:A:B:N or "
                                      "log:A:B:N", name=name, value=text)
                vals.extend(_range(it, name, text, max_count))
            else:
                vals.append(_number(it, name, text))
    else:
        seq = [text] if isinstance(text, (int, float, np.number)) else list(text)
        if not seq:
            raise ConfigError(f"{name}: empty grid", name=name, value=text)
        for v in seq:
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number)) \
                    or not math.isfinite(float(v)):
                raise ConfigError(f"{name}: {v!r} in {seq!r} is not a finite number", name=name, value=text)
            vals.append(float(v))
    neg = [v for v in vals if v < 0]
    if neg:
        raise ConfigError(f"{name} must be >= 0; got {neg[0]!r} in {text!r}", name=name, value=text)
    out = sorted(vals)
    dup = sorted({a for a, b in zip(out, out[1:], strict=False) if a == b})
    if dup:
        raise ConfigError(f"{name}: duplicate value {dup[0]!r} in {text!r}", name=name, value=text)
    return tuple(out)


def format_grid(values: Sequence[float]) -> str:
    """A short, exact text for a grid (``0,1e-05,...``), as accepted by :func:`parse_values`."""
    return ",".join(repr(float(v)) for v in values)
