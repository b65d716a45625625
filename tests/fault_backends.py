"""Fault-injection backends, to test that the benchmark survives a crashing or hanging solver.

Use them through the runner's ``factories`` (``{"name": "fault_backends:AbortBackend"}``);
they are never registered as solvers.
"""

from __future__ import annotations

import os
import time

import numpy as np

from wdcmm_qp.qp.backends.base import Backend, QPSolution
from wdcmm_qp.qp.problem import QPProblem


class AbortBackend(Backend):
    """Kills its process with SIGABRT on the first solve (what a segfaulting C solver does)."""

    name = "fault_abort"

    def _solve(self, problem: QPProblem) -> QPSolution:
        os.abort()


class ExitBackend(Backend):
    """Ends its process with ``os._exit(3)`` on the first solve, without reporting anything."""

    name = "fault_exit"

    def _solve(self, problem: QPProblem) -> QPSolution:
        os._exit(3)


class HangBackend(Backend):
    """Never returns (to test the timeout)."""

    name = "fault_hang"

    def _solve(self, problem: QPProblem) -> QPSolution:
        while True:
            time.sleep(1.0)


class ExactBackend(Backend):
    """A correct dense solve of the unconstrained QP (a well-behaved fake)."""

    name = "fault_none"
    exact = True

    def _solve(self, problem: QPProblem) -> QPSolution:
        return QPSolution(np.linalg.solve(problem.H, -problem.f), True, "solved", 1)


def _box_optimum(problem: QPProblem) -> np.ndarray:
    from wdcmm_qp.bench.reference import exact_box_qp

    return exact_box_qp(problem)[0]


class BoxExactBackend(Backend):
    """The exact box-QP minimizer (the benchmark's own reference solve): always certifiable."""

    name = "fault_box_exact"
    exact = True

    def _solve(self, problem: QPProblem) -> QPSolution:
        return QPSolution(_box_optimum(problem), True, "solved", 1)


def _box(problem: QPProblem) -> tuple[np.ndarray, np.ndarray]:
    """The problem's bounds with the absent ones infinite."""
    n = problem.n
    return (np.full(n, -np.inf) if problem.lb is None else problem.lb,
            np.full(n, np.inf) if problem.ub is None else problem.ub)


class OutsideBoxBackend(Backend):
    """The exact minimizer with every coordinate at a bound pushed 1e-3 beyond it (outside the box;
    projecting it back gives the minimizer again)."""

    name = "fault_outside"

    def _solve(self, problem: QPProblem) -> QPSolution:
        x = _box_optimum(problem)
        lb, ub = _box(problem)
        tol = 1e-9 * (1 + np.abs(x))
        x = np.where(x <= lb + tol, lb - 1e-3, x)
        x = np.where(x >= ub - tol, ub + 1e-3, x)
        return QPSolution(x, True, "solved", 1)


class InteriorBackend(Backend):
    """A feasible, non-optimal answer: the exact minimizer moved 1e-4 into the box's interior on
    every coordinate (off a bound it sits on, else towards the farther bound)."""

    name = "fault_interior"

    def _solve(self, problem: QPProblem) -> QPSolution:
        x = _box_optimum(problem)
        lb, ub = _box(problem)
        step = np.where(ub - x >= x - lb, 1e-4, -1e-4)
        return QPSolution(x + step, True, "solved", 1)
