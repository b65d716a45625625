"""Helpers of the direct backends: cheap setting type checks, fast bound sanitising."""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import TYPE_CHECKING, Any

import numpy as np

from ...errors import ConfigError

if TYPE_CHECKING:
    from ..problem import QPProblem

#: Kinds a setting may have: "bool" (True/False or 0/1), "int" (>= 0), "float" (finite or +inf,
#: >= 0; an int is fine), "real" (any finite float, sign free), or a tuple of accepted values.
Kind = str | tuple[Any, ...]

#: Status of a solve refused because some lb > ub (or a bound is NaN). Checked by the backends
#: themselves: with such a box ProxQP 0.8.0 reports PROXQP_SOLVED for a point violating a bound,
#: and OSQP 1.1's ``update`` prints a validation error but leaves the OLD bounds in place (the
#: Python wrapper drops the return code), so the next solve silently solves the previous problem.
INFEASIBLE_BOUNDS = "infeasible bounds: lb > ub (or NaN, lb = +inf, ub = -inf)"
#: Status of a solve refused because some lc > uc (or a row bound is NaN, lc = +inf, uc = -inf).
INFEASIBLE_ROWS = "infeasible row bounds: lc > uc (or NaN, lc = +inf, uc = -inf)"


class InfeasibleBounds(Exception):
    """Raised by :func:`box_bounds` / :func:`row_bounds`; carries the status to report."""


def _ok(value: Any, kind: Kind) -> bool:
    if isinstance(kind, tuple):
        return value in kind
    if kind == "bool":
        return isinstance(value, bool) or (isinstance(value, Integral) and int(value) in (0, 1))
    if isinstance(value, bool):  # True is an Integral: refuse it where a number is meant
        return False
    if kind == "int":
        return isinstance(value, Integral) and int(value) >= 0
    if kind == "float":
        return isinstance(value, Real) and not math.isnan(float(value)) and float(value) >= 0.0
    if kind == "real":
        return isinstance(value, Real) and math.isfinite(float(value))
    raise AssertionError(f"unknown setting kind {kind!r}")  # pragma: no cover


def check_setting_types(solver: str, settings: dict[str, Any], kinds: dict[str, Kind]) -> None:
    """Raise ConfigError for the first setting whose value does not have its kind."""
    for key, value in settings.items():
        kind = kinds.get(key)
        if kind is not None and not _ok(value, kind):
            want = f"one of {list(kind)}" if isinstance(kind, tuple) else {
                "bool": "a bool", "int": "an int >= 0", "float": "a number >= 0",
                "real": "a finite number"}[kind]
            raise ConfigError(f"solver {solver!r}: setting {key!r} must be {want}, got {value!r}",
                              name=f"settings.{key}", value=value)


_FULL: dict[tuple[int, float], np.ndarray] = {}


def _full(n: int, value: float) -> np.ndarray:
    """A new array of n copies of value (copying a cached template is ~8x faster than np.full)."""
    t = _FULL.get((n, value))
    if t is None:
        t = _FULL[(n, value)] = np.full(n, value)
    return t.copy()


def box_bounds(lb: np.ndarray | None, ub: np.ndarray | None, n: int, big: float
               ) -> tuple[np.ndarray, np.ndarray] | None:
    """Full-length (lo, up) with +-inf and anything beyond +-big replaced by +-big, or None when
    no bound is finite (every lo <= -big and every up >= big).

    The same sanitising as :func:`~.base.sanitize_bounds` (a test checks it), in fewer numpy
    calls: at n = 8 this is ~4 us instead of ~11 us, which is of the order of a whole DAQP solve.
    New arrays every call (solvers may keep pointers into them).

    Raises:
        InfeasibleBounds: some lb > ub, a NaN, an lb >= big or an ub <= -big (which would
            otherwise read as an absent bound).
    """
    lo = _full(n, -big) if lb is None else np.minimum(np.maximum(lb, -big), big)
    up = _full(n, big) if ub is None else np.minimum(np.maximum(ub, -big), big)
    top, bottom = lo.max(), up.min()
    if not ((lo <= up).all() and top < big and bottom > -big):  # NaN fails too
        raise InfeasibleBounds(INFEASIBLE_BOUNDS)
    if top <= -big and bottom >= big:
        return None
    return lo, up


def row_bounds(lc: np.ndarray | None, uc: np.ndarray | None, m: int, big: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lo, up, eq) for m constraint rows: the bounds sanitised like :func:`box_bounds` (always
    full arrays) and the mask of equality rows (lo == up). New arrays every call.

    Raises:
        InfeasibleBounds: some lc > uc, a NaN, an lc >= big or a uc <= -big.
    """
    lo = _full(m, -big) if lc is None else np.minimum(np.maximum(lc, -big), big)
    up = _full(m, big) if uc is None else np.minimum(np.maximum(uc, -big), big)
    if m and not ((lo <= up).all() and lo.max() < big and up.min() > -big):
        raise InfeasibleBounds(INFEASIBLE_ROWS)
    return lo, up, lo == up


Box = tuple[np.ndarray, np.ndarray]
Rows = tuple[np.ndarray, np.ndarray, np.ndarray]


def problem_bounds(problem: QPProblem, big: float) -> tuple[Box | None, Rows | None]:
    """The problem's box (:func:`box_bounds`) and constraint rows (:func:`row_bounds`, None when
    it has no rows), sanitised for a solver whose infinity is ``big``.

    Raises:
        InfeasibleBounds: as :func:`box_bounds` and :func:`row_bounds`.
    """
    m = 0 if problem.C is None else problem.C.shape[0]
    box = box_bounds(problem.lb, problem.ub, problem.n, big)
    return box, (row_bounds(problem.lc, problem.uc, m, big) if m else None)


def stacked_bounds(box: Box | None, rows: Rows | None) -> Box | None:
    """(lo, up) of the stacked constraints ``[I; C]`` (the box's rows first, then C's), or None when
    there is neither."""
    if rows is None:
        return box
    if box is None:
        return rows[0], rows[1]
    return np.concatenate([box[0], rows[0]]), np.concatenate([box[1], rows[1]])
