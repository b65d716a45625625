"""Solvers of the structured predictive QP (:mod:`.qp`), each keeping its workspace between replans,
and the project's own certificate of what they return.

* ``piqp``: PIQP's proximal interior-point method with its multistage KKT factorisation
  (``kkt_solver = "sparse_multistage"``: the block-tridiagonal structure of the shooting QP) and
  without its Ruiz equilibration (``preconditioner_iter = 0``), set up once on the fixed pattern
  and updated with the new numbers at each replan (docs/mpc.md: measured against its sparse
  LDL^T, OSQP and Clarabel).
* ``osqp``: OSQP (ADMM) on the stacked rows ``[Aeq; Ain; I_u]``, warm-started from the previous
  solution, its pattern fixed (``update(Px=, Ax=)``).

A solve is *certified* only by :func:`certify`: finite, equality residual and floor rows within
:data:`EQ_TOL`, the box within :data:`BOX_TOL`; the solver's status is reported beside it, never
taken as proof.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..errors import ConfigError
from .qp import QPData

#: Largest accepted residual of a shooting defect or floor row [m, rad, w_arm units].
EQ_TOL = 1e-8
#: Largest accepted box violation of the step [rad/s] (the applied control is then clipped into the box).
BOX_TOL = 1e-7
SOLVERS = ("piqp", "osqp")


@dataclass
class Solution:
    """A solve: step ``d``, whether the solver said solved, its status and iterations, and the
    project's residuals (``eq``: max |Aeq d - beq|, ``floor``: max (lin - Ain d)+, ``box``: max box
    violation) and verdict ``certified``."""

    d: np.ndarray
    solved: bool
    status: str
    iterations: int
    eq: float
    floor: float
    box: float
    certified: bool


def certify(data: QPData, d: np.ndarray, solved: bool, status: str, iterations: int) -> Solution:
    """Check ``d`` against the QP's own rows (module docstring)."""
    if d.shape != data.q.shape or not np.all(np.isfinite(d)):
        return Solution(d, solved, status, iterations, math.inf, math.inf, math.inf, False)
    eq = float(np.max(np.abs(data.Aeq @ d - data.beq), initial=0.0))
    floor = float(np.max(data.lin - data.Ain @ d, initial=0.0))
    box = float(max(np.max(data.lb - d, initial=0.0), np.max(d - data.ub, initial=0.0), 0.0))
    ok = eq <= EQ_TOL and floor <= EQ_TOL and box <= BOX_TOL
    return Solution(d, solved, status, iterations, eq, max(floor, 0.0), box, ok)


class PiqpSolver:
    """PIQP with the multistage KKT solver (module docstring)."""

    name = "piqp"

    def __init__(self, *, max_iter: int, settings: dict[str, Any] | None = None) -> None:
        import piqp

        self._piqp = piqp
        self.max_iter = max_iter
        self.settings = {"eps_abs": 1e-10, "eps_rel": 1e-10, "preconditioner_iter": 0,
                         "kkt_solver": "sparse_multistage", **(settings or {})}
        self._solver: Any = None

    def _new(self, data: QPData) -> Any:
        s = self._piqp.SparseSolver()
        s.settings.max_iter = self.max_iter
        for k, v in self.settings.items():
            if not hasattr(s.settings, k):
                raise ConfigError(f"unknown PIQP setting {k!r}", name=f"settings.{k}", value=v)
            if k == "kkt_solver":
                v = getattr(self._piqp.KKTSolver, str(v), None)
                if v is None:
                    raise ConfigError(f"unknown PIQP kkt_solver {self.settings[k]!r}; known: "
                                      f"{list(self._piqp.KKTSolver.__members__)}", name="settings.kkt_solver",
                                      value=self.settings[k])
            setattr(s.settings, k, v)
        if data.lin.size:
            s.setup(data.P, data.q, data.Aeq, data.beq, data.Ain, data.lin, np.full(data.lin.size, np.inf), data.lb,
                    data.ub)
        else:
            s.setup(data.P, data.q, data.Aeq, data.beq, x_l=data.lb, x_u=data.ub)
        return s

    def solve(self, data: QPData) -> Solution:
        if self._solver is None:
            self._solver = self._new(data)
        else:
            rows = {"G": data.Ain, "h_l": data.lin} if data.lin.size else {}
            self._solver.update(P=data.P, c=data.q, A=data.Aeq, b=data.beq, x_l=data.lb, x_u=data.ub, **rows)
        status = self._solver.solve()
        info = self._solver.result.info
        return certify(data, np.array(self._solver.result.x), status == self._piqp.PIQP_SOLVED,
                       str(status).rsplit(".", 1)[-1], int(info.iter))


class OsqpSolver:
    """OSQP with warm start and a fixed pattern (module docstring)."""

    name = "osqp"

    def __init__(self, *, max_iter: int, settings: dict[str, Any] | None = None) -> None:
        import osqp

        self._osqp = osqp
        self.max_iter = max_iter
        self.settings = {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True, "verbose": False,
                         **(settings or {})}
        self._solver: Any = None
        self._eye: sp.csc_matrix | None = None

    def _stack(self, data: QPData) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray]:
        if self._eye is None:
            cols = np.flatnonzero(np.isfinite(data.lb) | np.isfinite(data.ub))
            self._box_cols = cols
            self._eye = sp.csc_matrix((np.ones(cols.size), (np.arange(cols.size), cols)),
                                      shape=(cols.size, data.q.size))
        A = sp.vstack([data.Aeq, data.Ain, self._eye], format="csc")
        c = self._box_cols
        lo = np.r_[data.beq, data.lin, data.lb[c]]
        hi = np.r_[data.beq, np.full(data.lin.size, np.inf), data.ub[c]]
        return A, lo, hi

    def solve(self, data: QPData) -> Solution:
        A, lo, hi = self._stack(data)
        if self._solver is None:
            s = self._osqp.OSQP()
            s.setup(data.P, data.q, A, lo, hi, max_iter=self.max_iter, **self.settings)
            self._solver = s
        else:
            self._solver.update(Px=data.P.data, q=data.q, Ax=A.data, l=lo, u=hi)
        res = self._solver.solve(raise_error=False)
        status = str(res.info.status)
        return certify(data, np.array(res.x, dtype=float), status == "solved", status, int(res.info.iter))


def make_solver(name: str, *, max_iter: int, settings: dict[str, Any] | None = None) -> PiqpSolver | OsqpSolver:
    """The solver ``name`` of :data:`SOLVERS`."""
    if name == "piqp":
        return PiqpSolver(max_iter=max_iter, settings=settings)
    if name == "osqp":
        return OsqpSolver(max_iter=max_iter, settings=settings)
    raise ConfigError(f"unknown predictive QP solver {name!r}; known: {list(SOLVERS)}", name="mpc.solver", value=name)
