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


class Reference:
    """g(p) and the integrated Jacobian J(p) of a case, from Pinocchio's whole-robot model."""

    def __init__(self, case: Case) -> None:
        self.rob = rob = load_robot(case.name)
        assert tuple(j.name for j in rob.arm_joints) == case.joints
        pl = rob.platform
        assert pl.offset == case.d
        self.model, self.fid = reference_model(case)
        model = self.model
        self.data = model.createData()
        self.idx_q = [model.joints[model.getJointId(n)].idx_q for n in case.joints]
        root = model.joints[model.getJointId("platform" if case.mount is not None else "root_joint")]
        self.pq, pv = root.idx_q, root.idx_v
        c = pl.wheel_radius / (2 * pl.half_axle)
        M = np.zeros((model.nv, rob.n_q))  # v = M qdot: C's velocity (v, d omega) in the platform frame, omega
        M[pv, :2] = pl.wheel_radius / 2
        M[pv + 1, :2] = (-case.d * c, case.d * c)
        M[pv + 2, :2] = (-c, c)
        for k, n in enumerate(case.joints):
            M[model.joints[model.getJointId(n)].idx_v, 2 + k] = 1.0
        self.M, self.c = M, c

    def __call__(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = pin.neutral(self.model)
        q[self.pq:self.pq + 4] = (p[0], p[1], math.cos(p[2]), math.sin(p[2]))
        q[self.idx_q] = p[3:]
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        J = pin.getFrameJacobian(self.model, self.data, self.fid, pin.LOCAL_WORLD_ALIGNED)[:3] @ self.M
        return self.data.oMf[self.fid].translation.copy(), J


def compare(case: Case, states: int, seed: int) -> tuple[float, float]:
    ref = Reference(case)
    kin = Kinematics(ref.rob)
    worst_g = worst_J = 0.0
    for p in random_states(ref.rob, np.random.default_rng(seed), states):
        g_ref, J_ref = ref(p)
        worst_g = max(worst_g, float(np.abs(kin.position(p) - g_ref).max()))
        worst_J = max(worst_J, float(np.abs(kin.jacobian(p) - J_ref).max()))
    return worst_g, worst_J


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_position_and_jacobian_match_pinocchio(case: Case) -> None:
    """g(p) and J of every shipped real robot equal Pinocchio's on the original URDF, 1000 random states."""
    worst_g, worst_J = compare(case, 1000, seed=21)
    assert worst_g <= 1e-12, worst_g
    assert worst_J <= 1e-12, worst_J


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_xi_is_the_gradient_of_pinocchios_w(case: Case) -> None:
    """xi = dw/dq (torso and arm entries, and the wheels through phi) against 4th-order central
    differences of w = det(J J^T) with Pinocchio's J."""
    ref = Reference(case)
    kin = Kinematics(ref.rob)

    def w(p: np.ndarray) -> float:
        J = ref(p)[1]
        return float(np.linalg.det(J @ J.T))

    h = 1e-4
    for p in random_states(ref.rob, np.random.default_rng(5), 5):
        grad = np.empty(len(p))
        for k in range(len(p)):
            e = np.zeros(len(p))
            e[k] = h
            grad[k] = (-w(p + 2 * e) + 8 * w(p + e) - 8 * w(p - e) + w(p - 2 * e)) / (12 * h)
        xi_ref = np.r_[-ref.c * grad[2], ref.c * grad[2], grad[3:]]
        ks = kin.evaluate(p)
        assert abs(ks.w - w(p)) <= 1e-12 * max(1.0, abs(ks.w))
        assert np.abs(ks.xi - xi_ref).max() <= 1e-8 * max(1.0, np.abs(xi_ref).max()), (ks.xi, xi_ref)
