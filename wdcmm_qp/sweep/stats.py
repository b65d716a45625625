"""Small statistics the sweep summary reads off the metric grids (ratios, trends, fold changes)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from ..infra.numbers import fmt_number as fmt


def ratio(a: Any, b: Any) -> float | None:
    if not isinstance(a, (int, float)) or not isinstance(b, (int, float)) or isinstance(a, bool):
        return None
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return None
    return float(a) / float(b)


def rank_corr(x: np.ndarray, y: np.ndarray) -> float | None:
    """Spearman rank correlation of finite pairs (None with fewer than 3 pairs or a constant side)."""
    m = np.isfinite(x) & np.isfinite(y)
    if m.sum() < 3:
        return None
    rx = np.argsort(np.argsort(x[m])).astype(float)
    ry = np.argsort(np.argsort(y[m])).astype(float)
    if rx.std() == 0 or ry.std() == 0:
        return None
    return float(np.corrcoef(rx, ry)[0, 1])


def median(vals: Iterable[float | None]) -> float | None:
    v = [x for x in vals if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else None


def median_span(rows: np.ndarray) -> float | None:
    """Median over the rows of max/min across each row (rows with two or more finite values, all > 0)."""
    spans = []
    for row in rows:
        fin = row[np.isfinite(row)]
        if fin.size >= 2 and np.all(fin > 0):
            spans.append(float(fin.max() / fin.min()))
    return median(spans)


def trend_word(rho: float | None, span: float | None = None) -> str:
    if span is not None and span < 1.05:
        return "flat (within 5 %)"
    if rho is None:
        return "no clear trend"
    if rho > 0.8:
        return "rises"
    if rho < -0.8:
        return "falls"
    if abs(rho) < 0.3:
        return "shows no monotone trend"
    return "rises, not monotonically" if rho > 0 else "falls, not monotonically"


def pick(values: Sequence[float], target: float) -> float:
    return min(values, key=lambda v: abs(v - target))


def factor(f: float | None) -> str:
    return "n/a" if f is None else f"{f:.3f}" if f < 10 else fmt(f)


def fold(f: float | None) -> str:
    """'rises 12-fold' / 'falls 3.4-fold' / 'is unchanged' for a ratio new/old."""
    if f is None or not math.isfinite(f) or f <= 0:
        return "changes by an undefined factor"
    if abs(f - 1) < 0.05:
        return "is unchanged, within 5 %"
    return f"rises {fmt(f)}-fold" if f > 1 else f"falls {fmt(1 / f)}-fold"
