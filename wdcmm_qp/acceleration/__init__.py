"""Acceleration-level WDCMM: the law resolves q-ddot, the simulation integrates (p, wheel angles, q-dot).

* :mod:`.kinematics_term`: ``J-dot q-dot`` from CasADi (directional derivative).
* :mod:`.spec`: what an acceleration-level formulation declares (gains, limits), validated.
* :mod:`.law`: the commanded acceleration and the law in closed form (eq. (4) at a shifted task velocity).
* :mod:`.qp_law`: the law as an exact QP with a box on q-ddot and velocity limits on q-dot + q-ddot dt.
* :mod:`.simulation`: the second-order run (continuous or sampled control).

The experiment comparing it with the velocity level is :mod:`wdcmm_qp.experiments.acceleration`.

Derivation: ``formulations/acc_derivation.md``.

Part of the library core: may import the core (errors, formulation, kinematics, resolution, qp,
trajectories, simulator); never the applications.
"""

from .kinematics_term import AccelerationKinematics
from .law import ClosedFormAccelerationLaw, commanded_acceleration, make_acceleration_law, wdcmm_acceleration
from .qp_law import AccelerationQPLaw, acceleration_box, build_acceleration_qp
from .simulation import simulate_acceleration
from .spec import ACCELERATION_LAWS, Gains

__all__ = ["ACCELERATION_LAWS", "AccelerationKinematics", "AccelerationQPLaw", "ClosedFormAccelerationLaw", "Gains",
           "acceleration_box", "build_acceleration_qp", "commanded_acceleration", "make_acceleration_law",
           "simulate_acceleration", "wdcmm_acceleration"]
