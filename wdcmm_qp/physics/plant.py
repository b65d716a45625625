"""The MuJoCo plant: the generated model (:mod:`.mjcf`) stepped under held velocity commands.

It implements the plant interface of :mod:`wdcmm_qp.plants`: :meth:`MujocoPlant.apply` holds the
commanded ``qdot = [phi_l', phi_r', theta']`` [rad/s] on the velocity actuators for one control
period; :meth:`MujocoPlant.measure` reads back the platform pose of C (the chassis frame), the
heading (unwrapped), the joint angles, the plant's own joint velocities, its end-effector site and
what the kinematic model assumes away: the wheels' longitudinal slip, the axle midpoint's lateral
speed, and the chassis' tilt and height.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from ..errors import ConfigError, ModelError, SimulationError
from ..kinematics import Kinematics
from ..plants import Measurement
from ..robot import Robot
from .mjcf import EE_CHECK_TOLERANCE, arm_joint_names, mimic_joints, mjcf
from .settings import PlantSettings, plant_settings


class MujocoPlant:
    """The robot as a MuJoCo model, reset to the initial state and checked against the kinematics.

    Args:
        robot: the robot (URDF chain and platform).
        settings: the ``[plant]`` values (:class:`PlantSettings` or a table).
        kinematics: the robot's kinematics, for the initial check (built if not given).

    Raises:
        ConfigError: bad settings. ModelError: MuJoCo refuses the generated model.
    """

    name = "mujoco"

    def __init__(self, robot: Robot, settings: PlantSettings | dict[str, Any] | None = None, *,
                 kinematics: Kinematics | None = None) -> None:
        self.robot = robot
        self.settings = plant_settings(settings)
        self.kin = kinematics if kinematics is not None else Kinematics(robot)
        self.xml = mjcf(robot, self.settings)
        try:
            self.model = mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as exc:
            raise ModelError(f"MuJoCo refuses the model generated for {robot.name!r}: {exc}") from None
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._free = int(m.joint("chassis").qposadr[0])
        names = ["wheel_left", "wheel_right", *arm_joint_names(robot)]
        self._qadr = np.array([int(m.joint(nm).qposadr[0]) for nm in names])
        self._vadr = np.array([int(m.joint(nm).dofadr[0]) for nm in names])
        self._mimic = [(int(m.joint(f).qposadr[0]), int(m.joint(ld).qposadr[0]), mult, off)
                       for f, ld, mult, off in mimic_joints(robot)]
        self._chassis = m.body("chassis").id
        self._wheels = [m.body("wheel_left").id, m.body("wheel_right").id]
        self._ee = m.site("ee").id
        self._mid = m.site("axle_mid").id
        self._phi = 0.0
        self.ee_check_m = math.nan

    def describe(self) -> dict[str, Any]:
        """JSON-ready facts of the plant (its settings and the initial end-effector check)."""
        return {"name": self.name, "settings": self.settings.to_dict(), "ee_check_m": self.ee_check_m,
                "mujoco": mujoco.__version__}

    def reset(self, p0: np.ndarray) -> None:
        """Put the robot at rest at ``p0 = [x_C, y_C, phi, theta]`` (wheel angles 0) and check that the
        model's end effector equals the forward kinematics there (:data:`EE_CHECK_TOLERANCE`).

        Raises:
            ModelError: the check fails (the model is not the robot the laws plan for).
        """
        p0 = np.asarray(p0, dtype=float)
        n = self.robot.n_arm
        if p0.shape != (3 + n,) or not np.all(np.isfinite(p0)):
            raise ConfigError(f"initial state p0 must be {3 + n} finite numbers, got {p0.tolist()!r}",
                              name="p0", value=p0.tolist())
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        phi = float(p0[2])
        a = self._free
        d.qpos[a:a + 7] = [p0[0], p0[1], 0.0, math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2)]
        d.qpos[self._qadr] = np.r_[0.0, 0.0, p0[3:]]
        for follower, leader, mult, off in self._mimic:
            d.qpos[follower] = mult * d.qpos[leader] + off
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)
        self._phi = phi
        gap = float(np.linalg.norm(d.site_xpos[self._ee] - self.kin.position(p0)))
        self.ee_check_m = gap
        if not gap <= EE_CHECK_TOLERANCE:
            raise ModelError(f"the MuJoCo model's end effector is {gap:.3e} m from the forward kinematics at the "
                             f"initial state (tolerance {EE_CHECK_TOLERANCE:g} m): the generated model does not "
                             f"match robot {self.robot.name!r}")

    def apply(self, qdot: np.ndarray, duration: float) -> None:
        """Hold the velocity command ``qdot`` [rad/s] for ``duration`` [s] (a whole number of timesteps).

        Raises:
            ConfigError: ``duration`` is not a whole number of physics timesteps.
            SimulationError: the physics became unstable, or the chassis tilted past ``max_tilt``.
        """
        ts = self.settings.timestep
        k = int(round(duration / ts))
        if k < 1 or abs(k * ts - duration) > 1e-9 * duration:
            raise ConfigError(f"control period {duration} s is not a whole number of physics timesteps "
                              f"({ts} s)", name="control_dt", value=duration)
        d = self.data
        t0 = float(d.time)  # MuJoCo resets the data (and its time) when it detects an instability
        bad = int(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
        d.ctrl[:] = qdot
        said: list[str] = []
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(said.append)  # MuJoCo's own warnings: into the error, not a log file
        try:
            mujoco.mj_step(self.model, d, nstep=k)
        finally:
            mujoco.set_mju_user_warning(previous)
        if said or int(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number) != bad or not (
                np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            why = f": {' '.join(said[0].split())}" if said else ""
            raise SimulationError(f"the MuJoCo simulation became unstable between t = {t0:.6g} and "
                                  f"{t0 + duration:.6g} s{why}")
        tilt = math.acos(min(1.0, max(-1.0, float(d.xmat[self._chassis][8]))))
        if tilt > self.settings.max_tilt:
            raise SimulationError(f"the platform tipped over at t = {d.time:.6g} s: tilt {math.degrees(tilt):.1f} deg "
                                  f"> max_tilt {math.degrees(self.settings.max_tilt):.1f} deg")

    def measure(self) -> Measurement:
        """The plant's state now: the pose of C and heading (unwrapped), joints, velocities, end effector."""
        m, d = self.model, self.data
        R = d.xmat[self._chassis].reshape(3, 3)
        heading = math.atan2(R[1, 0], R[0, 0])
        self._phi += (heading - self._phi + math.pi) % (2 * math.pi) - math.pi
        pos = d.xpos[self._chassis]
        p = np.r_[pos[0], pos[1], self._phi, d.qpos[self._qadr[2:]]]
        q = d.qpos[self._qadr].copy()
        qdot = d.qvel[self._vadr].copy()
        vel = np.zeros(6)
        r = self.robot.platform.wheel_radius
        slip = np.zeros(2)
        for i, body in enumerate(self._wheels):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, vel, 0)
            slip[i] = r * qdot[i] - float(vel[3:] @ R[:, 0])  # rolling speed - centre's forward speed [m/s]
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self._mid, vel, 0)
        lateral = float(vel[3:] @ R[:, 1])
        tilt = math.acos(min(1.0, max(-1.0, float(R[2, 2]))))
        return Measurement(p=p, q=q, qdot=qdot, ee=d.site_xpos[self._ee].copy(),
                           extra={"wheel_slip": slip, "axle_lateral_speed": lateral, "tilt": tilt,
                                  "platform_z": float(pos[2])})


__all__ = ["MujocoPlant"]
