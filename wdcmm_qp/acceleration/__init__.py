"""Acceleration-level WDCMM: the law resolves q-ddot, the simulation integrates (p, wheel angles, q-dot).

* :mod:`.kinematics_term`: ``J-dot q-dot`` from CasADi (directional derivative).

Derivation: ``formulations/acc_derivation.md``.

Part of the library core: may import the core (errors, formulation, kinematics, resolution, qp,
trajectories, simulator); never the applications.
"""

from .kinematics_term import AccelerationKinematics

__all__ = ["AccelerationKinematics"]
