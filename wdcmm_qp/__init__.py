"""wdcmm-qp: coordinated motion planning of wheeled mobile manipulators.

The WDCMM scheme (paper eq. (4)) in closed form and as an exact weighted least-squares QP,
symbolic kinematics with CasADi (checked against Pinocchio), interchangeable QP solvers, and the
paper's experiments reproduced.

Layout. The library core is the top-level modules -- :mod:`.robot` (URDF arm + platform),
:mod:`.kinematics` (g, J, w, xi with CasADi), :mod:`.formulation` (the TOML files), :mod:`.laws`
(eq. (2)/(4) in closed form), :mod:`.qp` (eq. (4) as a QP, its limits and solver backends),
:mod:`.tasks` (reference trajectories), :mod:`.simulator`, :mod:`.result`, :mod:`.metrics`,
:mod:`.errors` -- with the shared infrastructure of :mod:`.infra` (files and JSON, worker
processes, number formatting). Built on it, and never imported by it: :mod:`.paper` (the paper's
section IV reproduced), :mod:`.experiments` (the constrained experiment), :mod:`.sweep`
(parameter sweeps), :mod:`.bench` (the solver benchmark), and the command line (:mod:`.cli`,
:mod:`.commands`).
"""

from __future__ import annotations

__version__ = "0.1.0"

from .errors import ConfigError, ModelError, OutputError, SimulationError, SolverError, WdcmmError
from .formulation import Formulation, available_formulations, load_formulation
from .kinematics import Kinematics, KinematicState
from .laws import ClosedFormLaw, make_law, wdcmm_velocity
from .result import SimulationResult
from .robot import Platform, Robot, load_robot
from .simulator import simulate
from .tasks import CircleTask, Task, VTask, make_task

__all__ = [
    "__version__", "WdcmmError", "ConfigError", "ModelError", "OutputError", "SimulationError",
    "SolverError", "Formulation", "load_formulation", "available_formulations", "Kinematics",
    "KinematicState", "ClosedFormLaw", "make_law", "wdcmm_velocity", "SimulationResult", "Platform",
    "Robot", "load_robot", "simulate", "CircleTask", "VTask", "Task", "make_task",
]
