"""pink (Pinocchio differential IK, the optional ``peers`` extra) on the platform's diff-drive problem.

The model: the arm's URDF on a Pinocchio planar root joint at the platform's point C; tangent
coordinates v = (v_x, v_y [m/s] in the platform frame, phi' [rad/s], theta' [rad/s]).

The problem of one control step is that of :mod:`.mink_peer` (the paper's circle, dt = 0.01 s,
lambda_p = 20 1/s): a ``FrameTask`` on the end-effector (position cost 1, orientation 0, gain
lambda_p dt, the feed-forward folded into the target), a ``PostureTask`` of cost 1e-3 (pink's
skips the root joint); the no-slip condition as an equality constraint (v_y = d phi', d the
axle-to-C offset); the wheel speeds |(v_x -+ b phi') / r| <= wheel and |theta'| <= joint as a
``Limit``; ``pink.solve_ik(..., solver="daqp", limits=[box], constraints=[no_slip])``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .mink_peer import DT, LAM


def pink_version() -> str | None:
    """The installed pink version, None when pink is not installed."""
    try:
        import pink
    except ImportError:
        return None
    return str(getattr(pink, "__version__", "unknown"))


def world_velocity(phi: float, v: np.ndarray) -> np.ndarray:
    """pink's tangent velocity (platform-frame base velocity) as (x_C', y_C', phi', theta') [m/s, rad/s]."""
    c, s = np.cos(phi), np.sin(phi)
    out = np.array(v, dtype=float)
    out[0], out[1] = c * v[0] - s * v[1], s * v[0] + c * v[1]
    return out


class PinkCircle:
    """pink's closed loop on the paper's circle (module docstring); ``solve`` is one control step."""

    def __init__(self, robot: Any, task: Any = None, *, wheel: float = 4.0, joint: float = 0.3) -> None:
        import pink
        import pinocchio as pin
        from pink.limits import Limit
        from pink.tasks import FrameTask, PostureTask, Task

        from ..trajectories import CircleTrajectory

        task = task if task is not None else CircleTrajectory()
        pl = robot.platform
        r, d, b = pl.wheel_radius, pl.offset, pl.half_axle
        self.robot, self.pin, self.pink = robot, pin, pink
        self.model = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelPlanar())
        nv = self.model.nv
        q = pin.neutral(self.model)
        q[:4] = [task.xy0[0], task.xy0[1], np.cos(task.phi0), np.sin(task.phi0)]
        q[4:] = task.theta0
        self.q = q
        self.conf = pink.Configuration(self.model, self.model.createData(), q)
        bound = np.r_[wheel, wheel, np.full(nv - 3, joint)]

        class NoSlip(Task):  # type: ignore[misc]  # v_y - d phi' = 0 (J dq = 0, no error)
            def compute_error(self, configuration: Any) -> np.ndarray:
                return np.zeros(1)

            def compute_jacobian(self, configuration: Any) -> np.ndarray:
                J = np.zeros((1, nv))
                J[0, 1], J[0, 2] = 1.0, -d
                return J

            def __repr__(self) -> str:
                return "NoSlip()"

        class WheelJointBox(Limit):  # type: ignore[misc]  # |S v| <= bound, as G dq <= h
            def compute_qp_inequalities(self, configuration: Any, dt: float) -> tuple[np.ndarray, np.ndarray]:
                S = np.zeros((nv - 1, nv))
                S[0, 0], S[0, 2] = 1.0 / r, -b / r  # left wheel
                S[1, 0], S[1, 2] = 1.0 / r, b / r  # right wheel
                S[2:, 3:] = np.eye(nv - 3)
                return np.vstack([S, -S]), np.r_[bound, bound] * dt

        self.bound = bound
        self.frame = FrameTask(robot.ee_frame, position_cost=1.0, orientation_cost=0.0, gain=LAM * DT)
        posture = PostureTask(cost=1e-3)
        posture.set_target(q)
        self.tasks = [self.frame, posture]
        self.constraints, self.limits = [NoSlip()], [WheelJointBox()]
        self.target = self.conf.get_transform_frame_to_world(robot.ee_frame).copy()
        self.ref = task.reference(self.target.translation.copy())
        self.v = np.zeros(nv)

    def solve(self, r_d: np.ndarray, rdot_d: np.ndarray) -> np.ndarray:
        """One control step at ``self.q``: update the kinematics, set the target, ``solve_ik`` [v]."""
        self.conf.update(self.q)
        self.target.translation = r_d + rdot_d / LAM
        self.frame.set_target(self.target)
        self.v = self.pink.solve_ik(self.conf, self.tasks, DT, solver="daqp", limits=self.limits,
                                    constraints=self.constraints)
        return self.v

    def advance(self) -> None:
        """Integrate the last velocity over dt (outside the timed step)."""
        self.q = self.pin.integrate(self.model, self.q, self.v * DT)

    @property
    def phi(self) -> float:
        """The platform heading [rad] at ``self.q``."""
        return float(np.arctan2(self.q[3], self.q[2]))

    def world_v(self) -> np.ndarray:
        """The last velocity as (x_C', y_C', phi', theta') (:func:`world_velocity`)."""
        return world_velocity(self.phi, self.v)

    def ee_position(self) -> np.ndarray:
        """The end-effector position [m] at ``self.q``."""
        self.conf.update(self.q)
        return np.asarray(self.conf.get_transform_frame_to_world(self.robot.ee_frame).translation)


__all__ = ["PinkCircle", "pink_version", "world_velocity"]
