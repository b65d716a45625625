"""mink (MuJoCo differential IK, the optional ``peers`` extra) on the platform's diff-drive problem.

The model: the arm's URDF read by MuJoCo's own URDF importer (``mujoco.MjSpec.from_string``), with
the ``<inertial>`` that MuJoCo needs for moving bodies added where the URDF has none (the plant's
link inertials, :func:`wdcmm_qp.physics.mjcf.link_inertials`, and a box of ``platform_mass`` for the
mount link), static links kept (``fusestatic="false"``, so the end-effector link is a body), and a
planar base: slide joints ``base_x``, ``base_y`` (world axes) and the hinge ``base_yaw`` about z on
the mount link, whose frame is the platform's point C on the floor. Tangent coordinates
v = (x_C', y_C' [m/s], phi' [rad/s], theta' [rad/s]).

The problem of one control step (the paper's circle, dt = 0.01 s, lambda_p = 20 1/s):

* a ``FrameTask`` on the end-effector body, position cost 1, orientation cost 0, gain lambda_p dt
  (the feed-forward folded into the target, r_d + rdot_d / lambda_p); a ``PostureTask`` of cost
  1e-3 on the arm joints (0 on the base, as pink's posture task skips its root joint);
* the no-slip condition of the differential drive as an equality constraint (:class:`NoSlip`):
  the lateral velocity of C in the platform frame equals d phi' (d the axle-to-C offset);
* the box as inequalities (:class:`WheelJointBox`): the wheel speeds of the diff-drive map,
  |(v -+ b phi') / r| <= wheel (v the forward speed of C), and |theta'| <= joint;
* ``mink.solve_ik(..., solver="daqp", limits=[box], constraints=[no_slip])``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import numpy as np

from ..errors import ModelError

DT, LAM = 0.01, 20.0
#: The model's end effector must equal the project's forward kinematics to this [m].
EE_CHECK_TOLERANCE = 1e-9


def mink_version() -> str | None:
    """The installed mink version, None when mink (or MuJoCo) is not installed."""
    try:
        import mink  # noqa: F401
    except ImportError:
        return None
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("mink")
    except PackageNotFoundError:
        return "unknown"


def urdf_with_inertials(robot: Any, *, platform_mass: float | None = None) -> str:
    """The robot's URDF text with an ``<inertial>`` on every link that lacks one, no ``<visual>`` or
    ``<collision>`` (no meshes to load) and MuJoCo's ``<compiler fusestatic="false"/>`` (module
    docstring); the inertials the URDF has are kept as they are."""
    from ..physics.mjcf import link_inertials
    from ..physics.settings import PlantSettings

    settings = PlantSettings()
    mass = settings.platform_mass if platform_mass is None else platform_mass
    root = ET.parse(robot.urdf_path).getroot()
    added = dict(link_inertials(robot, settings))
    links = {str(el.get("name")): el for el in root.findall("link")}
    if robot.base_frame not in links:
        raise ModelError(f"{robot.urdf_path}: no link {robot.base_frame!r} (the robot's base_frame)")
    for name, el in links.items():
        for geom in el.findall("visual") + el.findall("collision"):  # kinematics only: no meshes to load
            el.remove(geom)
        if el.find("inertial") is not None:
            continue
        if name == robot.base_frame:  # the platform: a 0.6 x 0.4 x 0.2 m box of `mass` above C
            m, com, (a, b, c) = mass, (0.0, 0.0, 0.2), (0.6, 0.4, 0.2)
            full = (m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12, 0.0, 0.0, 0.0)
        elif name in added:
            ine = added[name]
            m, com, full = ine.mass, ine.pos, ine.full
        else:  # a massless link on a fixed joint: a small point mass keeps MuJoCo's check happy
            m, com, full = 1e-3, (0.0, 0.0, 0.0), (1e-6, 1e-6, 1e-6, 0.0, 0.0, 0.0)
        ie = ET.SubElement(el, "inertial")
        ET.SubElement(ie, "origin", xyz=" ".join(repr(float(x)) for x in com), rpy="0 0 0")
        ET.SubElement(ie, "mass", value=repr(float(m)))
        ET.SubElement(ie, "inertia", {k: repr(float(x)) for k, x in
                                      zip(("ixx", "iyy", "izz", "ixy", "ixz", "iyz"), full, strict=True)})
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(ext, "compiler", fusestatic="false", discardvisual="true", balanceinertia="true",
                  boundmass="1e-6", boundinertia="1e-9")
    return ET.tostring(root, encoding="unicode")


def mink_model(robot: Any) -> Any:
    """The compiled ``mujoco.MjModel`` of the arm on a planar base (module docstring).

    Raises:
        ModelError: MuJoCo cannot load the URDF; its moving joints are not the arm's; the end
            effector of the model differs from :class:`~wdcmm_qp.kinematics.Kinematics`
            by more than :data:`EE_CHECK_TOLERANCE` at a test state.
    """
    import mujoco

    try:
        spec = mujoco.MjSpec.from_string(urdf_with_inertials(robot))
        base = spec.body(robot.base_frame)
        for name, kind, axis in (("base_x", mujoco.mjtJoint.mjJNT_SLIDE, (1.0, 0.0, 0.0)),
                                 ("base_y", mujoco.mjtJoint.mjJNT_SLIDE, (0.0, 1.0, 0.0)),
                                 ("base_yaw", mujoco.mjtJoint.mjJNT_HINGE, (0.0, 0.0, 1.0))):
            base.add_joint(name=name, type=kind, axis=list(axis))
        model = spec.compile()
    except ValueError as exc:
        raise ModelError(f"robot {robot.name!r}: MuJoCo cannot load {robot.urdf_path}: {exc}") from None
    if model.nv != 3 + robot.n_arm:
        raise ModelError(f"robot {robot.name!r}: MuJoCo's model of {robot.urdf_path} has {model.nv - 3} joints "
                         f"besides the base, the robot file {robot.n_arm} (the mink peer needs the URDF's "
                         "moving joints to be the arm's)")
    _check_ee(robot, model)
    return model


def _check_ee(robot: Any, model: Any) -> None:
    import mujoco

    from ..kinematics import Kinematics

    n = robot.n_arm
    p = np.r_[0.3, -0.2, 0.7, np.linspace(-1.0, 1.0, n)]
    data = mujoco.MjData(model)
    data.qpos[:] = p
    mujoco.mj_kinematics(model, data)
    got = data.xpos[model.body(robot.ee_frame).id]
    want = Kinematics(robot).evaluate(p).position
    if not np.allclose(got, want, rtol=0.0, atol=EE_CHECK_TOLERANCE):
        raise ModelError(f"robot {robot.name!r}: MuJoCo's end effector {got} differs from the forward "
                         f"kinematics {want} by more than {EE_CHECK_TOLERANCE} m")


def no_slip_row(robot: Any, phi: float, nv: int) -> np.ndarray:
    """The row a of the no-slip condition a v = 0 (v the tangent velocity; module docstring)."""
    a = np.zeros(nv)
    a[0], a[1], a[2] = -np.sin(phi), np.cos(phi), -robot.platform.offset
    return a


def box_rows(robot: Any, phi: float, nv: int) -> np.ndarray:
    """Rows S with S v = (left, right wheel speed [rad/s], theta' [rad/s]) on the no-slip manifold."""
    pl = robot.platform
    r, b = pl.wheel_radius, pl.half_axle
    S = np.zeros((nv - 1, nv))
    c, s = np.cos(phi), np.sin(phi)
    S[0, :3] = c / r, s / r, -b / r
    S[1, :3] = c / r, s / r, b / r
    S[2:, 3:] = np.eye(nv - 3)
    return S


class MinkCircle:
    """mink's closed loop on the paper's circle (module docstring); ``step`` is one control step."""

    def __init__(self, robot: Any, task: Any = None, *, wheel: float = 4.0, joint: float = 0.3) -> None:
        import mink
        import mujoco

        from ..trajectories import CircleTrajectory

        task = task if task is not None else CircleTrajectory()
        self.robot, self.mink, self.mujoco = robot, mink, mujoco
        self.model = mink_model(robot)
        nv = self.model.nv
        q = np.r_[task.xy0[0], task.xy0[1], task.phi0, task.theta0]
        self.q = q
        self.conf = mink.Configuration(self.model, q)
        bound = np.r_[wheel, wheel, np.full(nv - 3, joint)]

        class NoSlip(mink.Task):  # type: ignore[misc]  # a v = 0, no error term
            def __init__(self) -> None:
                super().__init__(cost=np.zeros(1))

            def compute_error(self, configuration: Any) -> np.ndarray:
                return np.zeros(1)

            def compute_jacobian(self, configuration: Any) -> np.ndarray:
                return no_slip_row(robot, float(configuration.q[2]), nv)[None, :]

        class WheelJointBox(mink.Limit):  # type: ignore[misc]  # |S v| <= bound, as G dq <= h
            def compute_qp_inequalities(self, configuration: Any, dt: float) -> Any:
                S = box_rows(robot, float(configuration.q[2]), nv)
                return mink.Constraint(G=np.vstack([S, -S]), h=np.r_[bound, bound] * dt)

        self.bound = bound
        self.frame = mink.FrameTask(robot.ee_frame, "body", position_cost=1.0, orientation_cost=0.0,
                                    gain=LAM * DT)
        posture = mink.PostureTask(self.model, cost=np.r_[0.0, 0.0, 0.0, np.full(nv - 3, 1e-3)])
        posture.set_target(q)
        self.tasks = [self.frame, posture]
        self.constraints, self.limits = [NoSlip()], [WheelJointBox()]
        self.start = self.conf.get_transform_frame_to_world(robot.ee_frame, "body")
        self.ref = task.reference(self.start.translation().copy())
        self.v = np.zeros(nv)

    def solve(self, r_d: np.ndarray, rdot_d: np.ndarray) -> np.ndarray:
        """One control step at ``self.q``: update the kinematics, set the target, ``solve_ik`` [v]."""
        self.conf.update(self.q)
        target = self.mink.SE3.from_rotation_and_translation(self.start.rotation(), r_d + rdot_d / LAM)
        self.frame.set_target(target)
        self.v = self.mink.solve_ik(self.conf, self.tasks, DT, solver="daqp", limits=self.limits,
                                    constraints=self.constraints)
        return self.v

    def advance(self) -> None:
        """Integrate the last velocity over dt (outside the timed step)."""
        self.q = self.conf.integrate(self.v, DT)

    @property
    def phi(self) -> float:
        """The platform heading [rad] at ``self.q``."""
        return float(self.q[2])

    def world_v(self) -> np.ndarray:
        """The last velocity as (x_C', y_C', phi', theta') (mink's tangent coordinates already are)."""
        return np.array(self.v, dtype=float)

    def ee_position(self) -> np.ndarray:
        """The end-effector position [m] at ``self.q``."""
        self.conf.update(self.q)
        return np.asarray(self.conf.get_transform_frame_to_world(self.robot.ee_frame, "body").translation())


__all__ = ["EE_CHECK_TOLERANCE", "MinkCircle", "box_rows", "mink_model", "mink_version", "no_slip_row",
           "urdf_with_inertials"]
