"""Robot files that describe real robots: mount, freeze, prismatic and mimic joints, URDF wheels,
the ground-plane check, climbing fixed joints, and the error without the ``robots`` extra.

References: Pinocchio on the URDF (for a mimic joint: the same URDF without the mimic tag, its
Jacobian columns combined by the chain rule), never our kinematics.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from wdcmm_qp import Kinematics, load_robot
from wdcmm_qp.errors import ConfigError, ModelError

ARM = """<robot name="t">
  <link name="floor"/><link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tool"/>
  <link name="wl"><collision><geometry><cylinder radius="0.1" length="0.03"/></geometry></collision></link>
  <link name="wr"><collision><geometry><cylinder radius="0.1" length="0.03"/></geometry></collision></link>
  <joint name="lift" type="fixed"><parent link="floor"/><child link="base"/><origin xyz="0 0 0.1"/></joint>
  <joint name="wheel_l" type="continuous"><parent link="base"/><child link="wl"/>
    <origin xyz="-0.05 0.25 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit velocity="6" effort="1"/></joint>
  <joint name="wheel_r" type="continuous"><parent link="base"/><child link="wr"/>
    <origin xyz="-0.05 -0.25 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit velocity="5" effort="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="l1"/><origin xyz="0.1 0 0.3" rpy="0 0.2 0"/>
    <axis xyz="0 0 1"/><limit lower="0" upper="0.4" velocity="0.1" effort="1"/></joint>
  <joint name="j1" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0.05 0.2" rpy="0.3 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="1.5" effort="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0" rpy="0 0 0.4"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="2" effort="1"/>MIMIC</joint>
  <joint name="j3" type="revolute"><parent link="l3"/><child link="tool"/><origin xyz="0.25 0 0.02"/>
    <axis xyz="1 0 0"/><limit lower="-3" upper="3" velocity="2" effort="1"/></joint>
</robot>
"""
MIMIC = '<mimic joint="j1" multiplier="-1.5" offset="0.2"/>'


def write(tmp_path: Path, urdf: str, toml: str) -> Path:
    (tmp_path / "arm.urdf").write_text(urdf)
    (tmp_path / "rob.toml").write_text('urdf = "arm.urdf"\n' + toml)
    return tmp_path / "rob.toml"


def pin_arm(path: Path, q: dict[str, float], ee: str = "tool") -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Pinocchio: ee position in the URDF root frame and its linear Jacobian column per joint."""
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    x = pin.neutral(model)
    for name, v in q.items():
        x[model.joints[model.getJointId(name)].idx_q] = v
    fid = model.getFrameId(ee)
    pin.computeJointJacobians(model, data, x)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
    cols = {n: J[:, model.joints[model.getJointId(n)].idx_v] for n in q}
    return data.oMf[fid].translation.copy(), cols


def test_urdf_wheels_prismatic_and_mimic_against_pinocchio(tmp_path: Path) -> None:
    rob = load_robot(write(tmp_path, ARM.replace("MIMIC", MIMIC), 'base_frame = "floor"\nee_frame = "tool"\n'
                           '[platform]\nwheels = ["wheel_l", "wheel_r"]\n'))
    assert rob.coordinates == ("wheel_l", "wheel_r", "slide", "j1", "j3")
    assert (rob.platform.wheel_radius, rob.platform.half_axle, rob.platform.offset) == pytest.approx((0.1, 0.25, 0.05))
    assert tuple(rob.wheel_velocity) == (6.0, 5.0)
    assert rob.prismatic.tolist() == [True, False, False]
    kin = Kinematics(rob)
    plain = tmp_path / "plain.urdf"
    plain.write_text(ARM.replace("MIMIC", ""))
    rng = np.random.default_rng(3)
    for _ in range(30):
        s, a1, a3 = rng.uniform(0, 0.4), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3)
        f, cols = pin_arm(plain, {"slide": s, "j1": a1, "j2": -1.5 * a1 + 0.2, "j3": a3})
        J = np.column_stack([cols["slide"], cols["j1"] - 1.5 * cols["j2"], cols["j3"]])
        p = np.r_[0.0, 0.0, 0.0, s, a1, a3]
        assert np.abs(kin.position(p) - f).max() <= 1e-12
        assert np.abs(kin.arm_jacobian(p) - J).max() <= 1e-12


def test_freeze_and_mount(tmp_path: Path) -> None:
    rob = load_robot(write(tmp_path, ARM.replace("MIMIC", MIMIC),
                           'base_frame = "base"\nee_frame = "tool"\nfreeze = { j1 = 0.7, slide = 0.1 }\n'
                           'mount = { xyz = [0.1, -0.2, 0.6], rpy = [0.1, -0.2, 0.3] }\n'))
    assert rob.coordinates == ("phi_l", "phi_r", "j3")  # j2 mimics a frozen joint: frozen too
    kin = Kinematics(rob)
    M = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), np.array([0.1, -0.2, 0.6]))
    lift = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1]))  # floor -> base in the URDF
    for a3 in (-2.0, 0.3, 2.9):
        f, _ = pin_arm(tmp_path / "arm.urdf", {"slide": 0.1, "j1": 0.7, "j2": -1.5 * 0.7 + 0.2, "j3": a3})
        ref = M.act(lift.actInv(f))  # the URDF root is floor; the chain starts at base
        assert np.abs(kin.position(np.r_[0.0, 0.0, 0.0, a3]) - ref).max() <= 1e-12


@pytest.mark.parametrize(("toml", "match"), [
    ('base_frame = "base"\nee_frame = "tool"\n[platform]\nwheels = ["wheel_l", "wheel_r"]\n',
     r"C \(base_frame 'base'\) is not on the ground plane.*0.1 m.*mount"),
    ('base_frame = "floor"\nee_frame = "tool"\nfreeze = { j9 = 0.0 }\n', "freeze names 'j9'"),
    ('base_frame = "floor"\nee_frame = "tool"\nfreeze = { slide = 0.5 }\n', r"within the joint's limits \[0.0, 0.4\]"),
    ('base_frame = "floor"\nee_frame = "tool"\n[platform]\nwheels = ["wheel_l", "j1"]\n', "j1"),
    ('base_frame = "floor"\nee_frame = "tool"\n[platform]\nwheels = ["wheel_r", "wheel_l"]\n', "left"),
    ('base_frame = "floor"\nee_frame = "tool"\nmount = { xyz = [0, 0] }\n', "mount.xyz"),
    ('base_frame = "floor"\nee_frame = "tool"\n[home]\nslide = 0.2\n', "home must give every coordinate"),
    ('base_frame = "floor"\nee_frame = "tool"\n[home]\nslide = 0.5\nj1 = 0\nj2 = 0\nj3 = 0\n', "'slide'"),
    ('base_frame = "l2"\nee_frame = "l1"\n', "not below base_frame 'l2'.*revolute joint 'j1'"),
    ('urdf = { package = "no-such-package-xyz", path = "a.urdf" }\nbase_frame = "floor"\nee_frame = "tool"\n',
     "not installed: pip install 'wdcmm-qp\\[robots\\]'"),
])
def test_bad_robot_files(tmp_path: Path, toml: str, match: str) -> None:
    path = write(tmp_path, ARM.replace("MIMIC", ""), "")
    path.write_text(toml if toml.startswith("urdf") else 'urdf = "arm.urdf"\n' + toml)
    with pytest.raises(ModelError, match=match):
        load_robot(path)


def test_mimic_of_a_joint_off_the_chain(tmp_path: Path) -> None:
    urdf = ARM.replace("MIMIC", '<mimic joint="wheel_l"/>')
    with pytest.raises(ModelError, match="joint 'j2' mimics 'wheel_l'.*freeze"):
        load_robot(write(tmp_path, urdf, 'base_frame = "floor"\nee_frame = "tool"\n'))


def test_rep103_base_frame_climbs_fixed_joints() -> None:
    """UR5's base is a child of base_link (turned by pi): the chain climbs that fixed joint."""
    rob = load_robot("ur5_on_base")
    assert rob.chain[0].name == "mount" and rob.chain[1].name == "base_link-base_fixed_joint (inverted)"
    assert rob.base_frame == "base" and rob.ee_frame == "tool0" and rob.n_arm == 6


def test_check_state_names_the_joint() -> None:
    rob = load_robot("tiago")
    home = np.array(rob.home)
    rob.check_state(home)
    home[1] = -0.5
    with pytest.raises(ConfigError, match=r"'arm_1_joint' = -0.5 rad is outside its URDF limits \[0, 2.74889\]"):
        rob.check_state(home)
    assert math.isinf(load_robot("wmsdm").wheel_velocity[0])


def test_a_mimic_joint_before_its_leader(tmp_path: Path) -> None:
    """j1 follows j2, which comes after it on the chain."""
    urdf = ARM.replace("MIMIC", "").replace(
        '<limit lower="-2" upper="2" velocity="1.5" effort="1"/></joint>',
        '<limit lower="-2" upper="2" velocity="1.5" effort="1"/><mimic joint="j2" multiplier="0.5"/></joint>')
    rob = load_robot(write(tmp_path, urdf, 'base_frame = "floor"\nee_frame = "tool"\n'))
    assert rob.coordinates[2:] == ("slide", "j2", "j3")
    plain = tmp_path / "plain.urdf"
    plain.write_text(ARM.replace("MIMIC", ""))
    f, cols = pin_arm(plain, {"slide": 0.2, "j1": 0.5 * 0.8, "j2": 0.8, "j3": -0.4})
    p = np.r_[0.0, 0.0, 0.0, 0.2, 0.8, -0.4]
    kin = Kinematics(rob)
    assert np.abs(kin.position(p) - f).max() <= 1e-12
    J = np.column_stack([cols["slide"], 0.5 * cols["j1"] + cols["j2"], cols["j3"]])
    assert np.abs(kin.arm_jacobian(p) - J).max() <= 1e-12


def test_a_joint_cycle_is_refused(tmp_path: Path) -> None:
    urdf = """<robot name="c"><link name="a"/><link name="b"/><link name="e"/>
      <joint name="ab" type="revolute"><parent link="a"/><child link="b"/>
        <limit lower="-1" upper="1" velocity="1"/></joint>
      <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>
      <joint name="be" type="fixed"><parent link="b"/><child link="e"/></joint></robot>"""
    with pytest.raises(ModelError, match="form a cycle"):
        load_robot(write(tmp_path, urdf, 'base_frame = "a"\nee_frame = "e"\n'))
