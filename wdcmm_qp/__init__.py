"""wdcmm-qp: coordinated motion planning of wheeled mobile manipulators.

The WDCMM scheme (paper eq. (4)) in closed form and as an exact weighted least-squares QP,
symbolic kinematics with CasADi (checked against Pinocchio), interchangeable QP solvers, and the
paper's experiments reproduced.

Layout. The library core is the top-level modules -- :mod:`.robot` (URDF arm + platform),
:mod:`.kinematics` (g, J, w, xi with CasADi), :mod:`.formulation` (the TOML files), :mod:`.config`
(the one validated run configuration), :mod:`.laws`
and :mod:`.resolution` (eq. (2)/(4) in closed form), :mod:`.qp` (eq. (4) as a QP, its limits and
solver backends), :mod:`.trajectories` (desired end-effector motions), :mod:`.simulator`,
:mod:`.result`, :mod:`.metrics`, :mod:`.errors` -- with the shared infrastructure of :mod:`.infra`
(files and JSON, worker processes, number formatting). Built on it, and never imported by it: :mod:`.paper` (the paper's
section IV reproduced), :mod:`.experiments` (the constrained experiment), :mod:`.sweep`
(parameter sweeps), :mod:`.bench` (the solver benchmark), and the command line (:mod:`.cli`,
:mod:`.commands`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .infra.lazy import lazy_exports
from .version import __version__

if TYPE_CHECKING:
    from .acc_simulation import simulate_acceleration
    from .config import RunConfig, SolverOptions, make_run_config
    from .controller import AccelerationLimit, Controller, JointPositionLimit, Parameters, Step, VelocityLimit
    from .errors import ConfigError, ModelError, OutputError, SimulationError, SolverError, WdcmmError
    from .formulation import Formulation, available_formulations, load_formulation
    from .kinematics import Kinematics, KinematicState
    from .laws import ClosedFormLaw, make_law, wdcmm_velocity
    from .mpc.controller import PredictiveController
    from .qp.damper import ManipulabilityDamper
    from .result import SimulationResult
    from .robot import Platform, Robot, load_robot
    from .simulator import simulate, simulate_adaptive
    from .tasks import CircleTask, Task, VTask, make_task  # deprecated aliases of the trajectory names
    from .trajectories import (
        CallableTrajectory,
        CircleTrajectory,
        Reference,
        SampledTrajectory,
        Trajectory,
        VTrajectory,
        WaypointTrajectory,
        from_callable,
        from_csv,
        from_samples,
        from_waypoints,
        make_trajectory,
    )

_LAZY: dict[str, tuple[str, ...]] = {
    ".config": ("RunConfig", "SolverOptions", "make_run_config"),
    ".controller": ("AccelerationLimit", "Controller", "JointPositionLimit", "Parameters", "Step", "VelocityLimit"),
    ".errors": ("ConfigError", "ModelError", "OutputError", "SimulationError", "SolverError", "WdcmmError"),
    ".formulation": ("Formulation", "available_formulations", "load_formulation"),
    ".kinematics": ("Kinematics", "KinematicState"),
    ".laws": ("ClosedFormLaw", "make_law", "wdcmm_velocity"),
    ".qp.damper": ("ManipulabilityDamper",),
    ".mpc.controller": ("PredictiveController",),
    ".result": ("SimulationResult",),
    ".robot": ("Platform", "Robot", "load_robot"),
    ".simulator": ("simulate", "simulate_adaptive"),
    ".acc_simulation": ("simulate_acceleration",),
    ".tasks": ("CircleTask", "Task", "VTask", "make_task"),
    ".trajectories": ("CallableTrajectory", "CircleTrajectory", "Reference", "SampledTrajectory", "Trajectory",
                      "VTrajectory", "WaypointTrajectory", "from_callable", "from_csv", "from_samples",
                      "from_waypoints", "make_trajectory"),
}
"""Where each public name lives: imported on first use, so that a module of the package (the command
line, a worker process) does not import the whole library to start."""
__getattr__, __dir__ = lazy_exports(globals(), __name__, _LAZY)


__all__ = [
    "__version__", "WdcmmError", "ConfigError", "ModelError", "OutputError", "SimulationError",
    "SolverError", "Formulation", "load_formulation", "available_formulations", "Kinematics",
    "KinematicState", "ClosedFormLaw", "make_law", "wdcmm_velocity", "SimulationResult", "Platform",
    "Robot", "load_robot", "simulate", "simulate_acceleration", "simulate_adaptive",
    "Trajectory", "Reference", "CircleTrajectory", "VTrajectory",
    "WaypointTrajectory", "SampledTrajectory", "CallableTrajectory", "make_trajectory", "from_callable",
    "from_waypoints", "from_samples", "from_csv", "CircleTask", "VTask", "Task", "make_task",
    "Controller", "Parameters", "Step", "VelocityLimit", "JointPositionLimit", "AccelerationLimit",
    "ManipulabilityDamper", "PredictiveController", "RunConfig", "SolverOptions", "make_run_config",
]
