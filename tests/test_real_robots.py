"""The shipped real robots (TIAGo, UR5 and Panda from example-robot-data) against Pinocchio.

The reference loads the ORIGINAL published URDF with Pinocchio and composes the platform in
Pinocchio too: TIAGo's own root link on a planar joint; UR5 and Panda appended
(``pinocchio.appendModel``) to a planar platform joint at C through the mount placement, the
arm's root placed so that its ``base_frame`` sits at the mount. Nothing of our kinematics or
robot-file reading is used for the reference: the mount, frames and joint names are written here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from wdcmm_qp import Kinematics, load_robot
from wdcmm_qp.robot import package_urdf

pytest.importorskip("importlib.metadata")

ERD = "example-robot-data"


@dataclass(frozen=True)
class Case:
    name: str
    urdf: str
    base: str
    ee: str
    mount: pin.SE3 | None  # C -> arm base frame; None: the URDF's root link is C (TIAGo)
    joints: tuple[str, ...]
    d: float  # platform offset [m] of the reference model


CASES = (
    Case("tiago", "robots/tiago_description/robots/tiago.urdf", "base_footprint", "arm_tool_link", None,
         ("torso_lift_joint", *(f"arm_{i}_joint" for i in range(1, 8))), 0.0),
    Case("ur5_on_base", "robots/ur_description/urdf/ur5_robot.urdf", "base", "tool0",
         pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, math.pi), np.array([0.0, 0.0, 0.5])),
         ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
          "wrist_3_joint"), 0.1),
    Case("panda_on_base", "robots/panda_description/urdf/panda.urdf", "panda_link0", "panda_hand_tcp",
         pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5])), tuple(f"panda_joint{i}" for i in range(1, 8)), 0.1),
)


def reference_model(case: Case) -> tuple[pin.Model, int]:
    """Pinocchio model of the whole robot (planar platform + arm) and the end-effector frame id."""
    path = str(package_urdf(ERD, case.urdf)[0])
    if case.mount is None:
        model = pin.buildModelFromUrdf(path, pin.JointModelPlanar())
    else:
        arm = pin.buildModelFromUrdf(path)
        data = arm.createData()
        pin.framesForwardKinematics(arm, data, pin.neutral(arm))
        root_to_base = data.oMf[arm.getFrameId(case.base)]  # a fixed placement of the arm's root
        base = pin.Model()
        jid = base.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), "platform")
        fid = base.addFrame(pin.Frame("C", jid, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
        model = pin.appendModel(base, arm, fid, case.mount * root_to_base.inverse())
    return model, model.getFrameId(case.ee)


def random_states(robot, rng: np.random.Generator, k: int) -> np.ndarray:
    lo = np.maximum(robot.joint_lower, -math.pi)
    hi = np.minimum(robot.joint_upper, math.pi)
    return np.column_stack([rng.uniform(-5, 5, (k, 2)), rng.uniform(-math.pi, math.pi, k),
                            rng.uniform(lo, hi, (k, robot.n_arm))])


def compare(case: Case, states: int, seed: int) -> tuple[float, float]:
    rob = load_robot(case.name)
    assert tuple(j.name for j in rob.arm_joints) == case.joints
    pl = rob.platform
    kin = Kinematics(rob)
    model, fid = reference_model(case)
    data = model.createData()
    idx_q = [model.joints[model.getJointId(n)].idx_q for n in case.joints]
    idx_v = [model.joints[model.getJointId(n)].idx_v for n in case.joints]
    pv = model.joints[model.getJointId("platform" if case.mount is not None else "root_joint")].idx_v
    pq = model.joints[model.getJointId("platform" if case.mount is not None else "root_joint")].idx_q
    c = pl.wheel_radius / (2 * pl.half_axle)
    M = np.zeros((model.nv, rob.n_q))  # v = M qdot: C's velocity (v, d omega) in the platform frame, omega
    M[pv, :2] = pl.wheel_radius / 2
    M[pv + 1, :2] = (-case.d * c, case.d * c)
    M[pv + 2, :2] = (-c, c)
    for k, iv in enumerate(idx_v):
        M[iv, 2 + k] = 1.0
    assert pl.offset == case.d
    worst_g = worst_J = 0.0
    for p in random_states(rob, np.random.default_rng(seed), states):
        q = pin.neutral(model)
        q[pq:pq + 4] = (p[0], p[1], math.cos(p[2]), math.sin(p[2]))
        q[idx_q] = p[3:]
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        g_ref = data.oMf[fid].translation
        J_ref = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3] @ M
        worst_g = max(worst_g, float(np.abs(kin.position(p) - g_ref).max()))
        worst_J = max(worst_J, float(np.abs(kin.jacobian(p) - J_ref).max()))
    return worst_g, worst_J


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_position_and_jacobian_match_pinocchio(case: Case) -> None:
    """g(p) and J of every shipped real robot equal Pinocchio's on the original URDF, 1000 random states."""
    worst_g, worst_J = compare(case, 1000, seed=21)
    assert worst_g <= 1e-12, worst_g
    assert worst_J <= 1e-12, worst_J
