"""Limits on the work one command may start: steps of a run, cells of a sweep, one solver call.

A typo such as ``--dt 1e-9`` or ``--nu lin:0:1:1000000`` would otherwise start days of work. Both
counts are computed before anything runs and refused above a cap, with the count in the message;
the cap is lifted explicitly (``max_steps=None`` / ``--max-steps 0``, ``max_cells=None`` /
``--max-cells 0``).
"""

from __future__ import annotations

import math
from typing import Any

from .errors import ConfigError

MAX_STEPS = 1_000_000
"""Default cap on the steps (duration / dt) of one run: about 15-60 min of a closed-form or QP law."""

MAX_CELLS = 10_000
"""Default cap on the cells (simulations) of one sweep."""

MAX_TIME_FACTOR = 3
"""A time-scaled run stops at this multiple of the trajectory's duration if its path is unfinished."""

SOLVER_TIME_LIMIT_S = 1.0
"""Wall-clock cap on one QP solver call [s], set for the solvers that take one (OSQP, Clarabel):
over 20 times the slowest call the benchmark measured on the paper's QPs (45 ms, OSQP, on a loaded
2-core machine)."""

PROXQP_MAX_ITER = 1000
"""Cap on ProxQP's outer (proximal) iterations of one call; ProxQP has no time limit. Its own
default, 10,000 outer x 1,500 inner iterations, let a call with data near 1e300 run 140 s; the
paper's QPs take at most 17 iterations in all (benchmark, both QP forms)."""

PROXQP_MAX_ITER_IN = 100
"""Cap on ProxQP's inner iterations per outer one: at most 1000 x 100 = 1e5 iterations, ~1 s at n = 8."""


def check_cap(cap: Any, name: str) -> int | None:
    """A cap as given to the API: an integer >= 1 or ``None`` (no cap); 0 from the CLI means ``None``.

    Raises:
        ConfigError: anything else.
    """
    if cap is None or (cap == 0 and not isinstance(cap, bool) and isinstance(cap, int)):
        return None
    if isinstance(cap, bool) or not isinstance(cap, int) or cap < 1:
        raise ConfigError(f"{name} must be an integer >= 1, or None / 0 for no cap, got {cap!r}", name=name,
                          value=cap)
    return cap


def check_step_count(duration: float, dt: float, max_steps: int | None = MAX_STEPS) -> int:
    """The number of steps ``duration / dt`` [s / s] of a run, refused beyond ``max_steps``.

    Raises:
        ConfigError: the count is not a finite number (``dt`` too small for any cap), or exceeds
            ``max_steps``; the message gives the count and how to lift the cap.
    """
    cap = check_cap(max_steps, "max_steps")
    try:
        n = float(duration) / float(dt)
    except (OverflowError, ZeroDivisionError):
        n = math.inf
    if not math.isfinite(n):
        raise ConfigError(f"dt = {dt!r} s is too small for a {duration!r} s run: duration / dt is not a finite "
                          "number of steps", name="dt", value=dt)
    if cap is not None and n > cap:
        raise ConfigError(f"a run of {duration:g} s at dt = {dt:g} s takes {n:.4g} steps, more than the cap of "
                          f"{cap}; use a larger dt or a shorter run, or lift the cap (--max-steps N, 0 for none)",
                          name="dt", value=dt)
    return max(1, int(round(n)))


def check_cell_count(n_nu: int, n_eta: int, max_cells: int | None = MAX_CELLS) -> int:
    """The number of cells ``n_nu * n_eta`` of a sweep, refused beyond ``max_cells``.

    Raises:
        ConfigError: more cells than the cap; the message gives the count and how to lift the cap.
    """
    cap = check_cap(max_cells, "max_cells")
    n = n_nu * n_eta
    if cap is not None and n > cap:
        raise ConfigError(f"the sweep has {n_nu} nu x {n_eta} eta = {n} cells, more than the cap of {cap}; "
                          "use coarser grids, or lift the cap (--max-cells N, 0 for none)", name="max_cells",
                          value=n)
    return n
