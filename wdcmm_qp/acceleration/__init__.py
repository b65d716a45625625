"""Acceleration-level WDCMM: the law resolves q-ddot, the simulation integrates (p, wheel angles, q-dot).

* :mod:`.kinematics_term`: ``J-dot q-dot`` from CasADi (directional derivative).
* :mod:`.spec`: what an acceleration-level formulation declares (gains, limits), validated.
* :mod:`.law`: the commanded acceleration and the law in closed form (eq. (4) at a shifted task velocity).
* :mod:`.qp_law`: the law as an exact QP with a box on q-ddot and velocity limits on q-dot + q-ddot dt.
* :mod:`.make`: the law a formulation declares.

The second-order run (continuous or sampled control) is :mod:`wdcmm_qp.acc_simulation`, a layer
above these laws (it builds runs with :mod:`wdcmm_qp.config`).

The experiment comparing it with the velocity level is :mod:`wdcmm_qp.experiments.acceleration`.

Derivation: ``formulations/acc_derivation.md``.

Part of the library core: may import errors, formulation, kinematics, resolution and qp; never the
run engines (config, simulator) or the applications (docs/architecture.md).
"""

import importlib
import warnings
from typing import Any

from ..acc_spec import ACCELERATION_LAWS, Gains
from .kinematics_term import AccelerationKinematics
from .law import ClosedFormAccelerationLaw, commanded_acceleration, wdcmm_acceleration
from .make import make_acceleration_law
from .qp_law import AccelerationQPLaw, acceleration_box, build_acceleration_qp


def __getattr__(name: str) -> Any:
    # The old home of the second-order run, kept for one release (the run engine imports this
    # package, so the package names it only here, on first use).
    if name == "simulate_acceleration":
        warnings.warn("wdcmm_qp.acceleration.simulate_acceleration moved to wdcmm_qp.acc_simulation "
                      "(also wdcmm_qp.simulate_acceleration)", DeprecationWarning, stacklevel=2)
        return importlib.import_module("wdcmm_qp.acc_simulation").simulate_acceleration
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ACCELERATION_LAWS", "AccelerationKinematics", "AccelerationQPLaw", "ClosedFormAccelerationLaw", "Gains",
           "acceleration_box", "build_acceleration_qp", "commanded_acceleration", "make_acceleration_law",
           "wdcmm_acceleration"]
