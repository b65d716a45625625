"""The one signature every solver backend implements.

A backend is created once per run for a problem size ``n`` and reused at every control step, so
backends that can keep a solver workspace update it in place and warm-start from the previous
solution. ``solve`` never raises for a solver failure: it returns a :class:`QPSolution` whose
``success`` is False; the caller (the QP law) decides what to do.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import ConfigError
from ..problem import QPProblem

#: Finite stand-in for an absent bound, for backends that cannot take inf.
BIG = 1e20


@dataclass
class QPSolution:
    """Outcome of one solve.

    Attributes:
        x: the solution [rad/s], or None if the solver gave none.
        success: the solver reported success AND x is finite.
        status: the solver's own status text.
        iterations: solver iterations, where the backend reports them.
        setup_time: time to load/update the problem into the solver workspace [s].
        solve_time: time of the solve call itself [s].
    """

    x: np.ndarray | None
    success: bool
    status: str
    iterations: int | None = None
    setup_time: float = 0.0
    solve_time: float = 0.0


def sanitize_bounds(lb: np.ndarray | None, ub: np.ndarray | None, big: float = BIG
                    ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Replace +-inf (and anything beyond +-big) by +-big; drop a side that is absent everywhere."""
    out: list[np.ndarray | None] = []
    for b, sign in ((lb, -1.0), (ub, 1.0)):
        if b is None or np.all(sign * b >= big):
            out.append(None)
        else:
            out.append(np.clip(b, -big, big))
    return out[0], out[1]


class Backend(ABC):
    """A QP solver behind the project's signature.

    Class attributes:
        name: registry name.
        exact: True for active-set / direct solvers whose solution is exact to rounding; False for
            first-order / interior-point solvers that stop at a tolerance.
        supports_warm_start: the backend can reuse the previous solution.
        default_settings: settings the backend applies unless overridden (documented per backend).
    """

    name: str = "base"
    exact: bool = False
    supports_warm_start: bool = False
    default_settings: dict[str, Any] = {}
    allowed_settings: frozenset[str] | None = None  # None: not checked here (probe instead)

    def __init__(self, n: int, *, settings: dict[str, Any] | None = None, warm_start: bool = False) -> None:
        self.n = n
        self.settings = {**self.default_settings, **(settings or {})}
        if self.allowed_settings is not None:
            bad = sorted(set(self.settings) - set(self.allowed_settings))
            if bad:
                raise ConfigError(f"solver {self.name!r} does not accept settings {bad}; accepted: "
                                  f"{sorted(self.allowed_settings)}", name="settings", value=bad)
        if warm_start and not self.supports_warm_start:
            raise ConfigError(f"solver {self.name!r} does not support warm start", name="warm_start",
                              value=warm_start)
        self.warm_start = warm_start

    @property
    def tolerance(self) -> float:
        """The stated accuracy: how far a returned x may violate a bound [rad/s]."""
        for key in ("eps_abs", "primal_tol", "tol", "eps"):
            if key in self.settings and isinstance(self.settings[key], (int, float)):
                return max(float(self.settings[key]), 1e-9)
        return 1e-9 if self.exact else 1e-6

    def solve(self, problem: QPProblem) -> QPSolution:
        """Solve ``problem``; timing and status recorded, failures returned, not raised."""
        try:
            sol = self._solve(problem)
        except Exception as exc:  # a backend bug or solver exception is a failed solve
            return QPSolution(None, False, f"exception: {type(exc).__name__}: {exc}")
        if sol.x is not None and not np.all(np.isfinite(sol.x)):
            sol.success = False
            sol.status = f"{sol.status} (non-finite x)"
        return sol

    @abstractmethod
    def _solve(self, problem: QPProblem) -> QPSolution: ...

    def reset(self) -> None:  # noqa: B027 - optional hook, stateless backends keep the no-op
        """Forget the workspace and the warm-start point (next solve sets up from scratch)."""

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "exact": self.exact, "warm_start": self.warm_start,
                "settings": {k: (v if not isinstance(v, float) or math.isfinite(v) else str(v))
                             for k, v in self.settings.items()}}


def timed(fn: Any, *args: Any, **kw: Any) -> tuple[Any, float]:
    """(fn(*args, **kw), wall time [s])."""
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t0
