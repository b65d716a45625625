"""Exception hierarchy of wdcmm-qp.

Every error the library raises on purpose derives from :class:`WdcmmError`, so a caller can
catch one class. Subclasses carry what failed (the bad value, the failed problem, the partial
result) as attributes, not only in the message.
"""

from __future__ import annotations

from typing import Any


class WdcmmError(Exception):
    """Root of every error raised by wdcmm-qp."""


class ConfigError(WdcmmError, ValueError):
    """A parameter, name, file or option is invalid (raised before any work is done).

    Attributes:
        name: the parameter or option that is wrong (``None`` if not a single one).
        value: the offending value.
    """

    def __init__(self, message: str, *, name: str | None = None, value: Any = None) -> None:
        super().__init__(message)
        self.name = name
        self.value = value


class ModelError(WdcmmError):
    """A robot description (URDF, frame names, platform geometry) cannot be used."""


class OutputError(WdcmmError, OSError):
    """An output directory or file cannot be written."""


class SolverError(WdcmmError):
    """A QP solve failed, or returned a non-finite or bound-violating solution.

    The message ends with what built the problem, from its ``meta`` (formulation, nu, eta, stage),
    so a failure in a sweep says which cell it was.

    Attributes:
        problem: the problem that failed (whatever the solver layer built; inspectable).
        solver: the solver name.
        status: the solver's status string, if it gave one.
    """

    def __init__(
        self, message: str, *, problem: Any = None, solver: str | None = None, status: str | None = None
    ) -> None:
        meta = getattr(problem, "meta", None) or {}
        built = ", ".join(f"{k} = {meta[k]!r}" for k in ("formulation", "nu", "eta", "stage") if k in meta)
        super().__init__(f"{message} [{built}]" if built else message)
        self.problem = problem
        self.solver = solver
        self.status = status


class SimulationError(WdcmmError):
    """A simulation stopped early (non-finite velocity, failed step, ...).

    Attributes:
        result: the :class:`~wdcmm_qp.result.SimulationResult` recorded up to the failure,
            so nothing that was computed is lost.
        step: index of the step that failed.
        time: simulated time of the failure [s].
    """

    def __init__(self, message: str, *, result: Any = None, step: int | None = None,
                 time: float | None = None) -> None:
        super().__init__(message)
        self.result = result
        self.step = step
        self.time = time


class NonFiniteMetrics(SimulationError):
    """A run reached its end, but a metric is NaN or infinite: its values left the range of doubles
    (e.g. a gain of 1e300, or positions of 1e300 m whose squares overflow). ``result`` holds the run."""


class PlanError(SimulationError):
    """A whole-task plan (:mod:`wdcmm_qp.planning`) did not converge or is infeasible; no run is written.

    Attributes:
        status: the NLP solver's return status (ipopt's ``return_status``, e.g. ``"Infeasible_Problem_Detected"``).
        iterations: the solver's iteration count.
        solve_time: wall time of the solve [s].
    """

    def __init__(self, message: str, *, status: str, iterations: int | None = None,
                 solve_time: float | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.iterations = iterations
        self.solve_time = solve_time
