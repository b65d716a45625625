"""The one signature every solver backend implements.

A backend is created once per run for a problem size ``n`` and reused at every control step, so
backends that can keep a solver workspace update it in place and warm-start from the previous
solution. ``solve`` never raises for a solver failure: it returns a :class:`QPSolution` whose
``success`` is False; the caller (the QP law) decides what to do. A problem a backend does not
support (general C rows, a singular H; see the ``supports_*`` class attributes) or a malformed one
(shapes, NaN or inf in H, f, C) is such a failure too, refused before the solver sees it, never
answered wrongly.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import ConfigError
from ..problem import QPProblem
from ..validate import quick_defect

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
        dual_box, dual_rows: the solver's multipliers of the bounds (n,) and of the C rows (m,),
            where the backend returns them (else None), in the sign convention of
            :mod:`~wdcmm_qp.qp.certificate` (``H x + f + dual_box + C^T dual_rows = 0``, > 0 at an
            upper, < 0 at a lower side). Informative only: the project certifies x itself
            (:meth:`QPProblem.certificate`).
    """

    x: np.ndarray | None
    success: bool
    status: str
    iterations: int | None = None
    setup_time: float = 0.0
    solve_time: float = 0.0
    dual_box: np.ndarray | None = field(default=None, kw_only=True)
    dual_rows: np.ndarray | None = field(default=None, kw_only=True)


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
        supports_constraints: the backend takes general rows ``lc <= C x <= uc``.
        supports_semidefinite: the backend solves problems with a singular (positive
            semidefinite) H; otherwise such a problem is refused (see :func:`singular_hessian`).
        default_settings: settings the backend applies unless overridden (documented per backend).
    """

    name: str = "base"
    exact: bool = False
    supports_warm_start: bool = False
    supports_constraints: bool = False
    supports_semidefinite: bool = False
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
        refused = self.refusal(problem)
        if refused is not None:
            return QPSolution(None, False, refused)
        try:
            sol = self._solve(problem)
        except Exception as exc:  # a backend bug or solver exception is a failed solve
            return QPSolution(None, False, f"exception: {type(exc).__name__}: {exc}")
        if sol.x is not None and not np.all(np.isfinite(sol.x)):
            sol.success = False
            sol.status = f"{sol.status} (non-finite x)"
        return sol

    def refusal(self, problem: QPProblem) -> str | None:
        """Why this backend refuses ``problem`` (malformed, or asks for what it does not
        support), or None."""
        bad = quick_defect(problem)
        if bad is not None:
            return f"invalid problem: {bad[0]}"
        if problem.C is not None and problem.C.shape[0] and not self.supports_constraints:
            return f"unsupported: solver {self.name!r} does not support general constraint rows (C)"
        if not self.supports_semidefinite:
            why = singular_hessian(problem.H)
            if why is not None:
                return f"unsupported: solver {self.name!r} needs a positive definite H; {why}"
        return None

    @abstractmethod
    def _solve(self, problem: QPProblem) -> QPSolution: ...

    def reset(self) -> None:  # noqa: B027 - optional hook, stateless backends keep the no-op
        """Forget the workspace and the warm-start point (next solve sets up from scratch)."""

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "exact": self.exact, "warm_start": self.warm_start,
                "settings": {k: (v if not isinstance(v, float) or math.isfinite(v) else str(v))
                             for k, v in self.settings.items()}}


#: H counts as singular when its smallest eigenvalue is <= SINGULAR_RTOL * its largest (n = 9:
#: the level at which float64 cannot tell it from a semidefinite matrix, ~n eps).
SINGULAR_RTOL = 1e-14


def singular_hessian(H: np.ndarray) -> str | None:
    """Why H is not (numerically) positive definite, or None [an eigvalsh, ~10 us at n = 9]."""
    if H.size == 0:
        return None
    ev = np.linalg.eigvalsh(H)
    lo, hi = float(ev[0]), float(ev[-1])
    if hi <= 0.0 or lo <= SINGULAR_RTOL * hi:
        kind = "indefinite" if lo < -SINGULAR_RTOL * max(hi, 0.0) or hi <= 0.0 else "singular (semidefinite)"
        return f"H is {kind}: eigenvalues in [{lo:.3g}, {hi:.3g}]"
    return None


def timed(fn: Any, *args: Any, **kw: Any) -> tuple[Any, float]:
    """(fn(*args, **kw), wall time [s])."""
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t0
