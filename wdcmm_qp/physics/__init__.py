"""The robot on a physics engine (optional extra ``physics``: MuJoCo).

* :mod:`.settings`: the validated ``[plant]`` table (no MuJoCo needed);
* :mod:`.mjcf`: the MJCF model generated from the robot's URDF and robot file;
* :mod:`.plant`: :class:`~.plant.MujocoPlant`, the plant interface of :mod:`wdcmm_qp.plants` on it.

The core never imports this package; :func:`wdcmm_qp.plants.make_plant` imports :mod:`.plant` when
the plant ``"mujoco"`` is asked for, and turns a missing MuJoCo into a
:class:`~wdcmm_qp.errors.ConfigError` that says what to install.
"""

from .settings import PlantSettings, load_plant_file, plant_settings

__all__ = ["PlantSettings", "load_plant_file", "plant_settings"]
