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
