"""mink on the diff-drive problem (the peer of the bench and benchmarks/controller_step.py).

The checks are independent of mink's own rows: the model's end effector against
``Kinematics.evaluate``, a step's velocity mapped back to wheel speeds through
``Kinematics.platform_rates`` (the platform map T(phi) of the robot model).
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.bench import mink_peer, peers

# DAQP's default primal tolerance on G dq <= h is 1e-6 (dq = v dt, dt = 0.01 s, a wheel row's
# entries 1/r ~ 10 1/m): a bound can be exceeded by up to 1e-6 / dt = 1e-4 [rad/s].
BOX_TOL = 1e-4


@pytest.fixture(scope="module")
def robot() -> w.Robot:
    pytest.importorskip("mink")
    return w.load_robot()


def _wheel_speeds(kin: w.Kinematics, phi: float, v: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares wheel speeds of the base velocity v[:3] = (x_C', y_C', phi') and the residual [m/s]."""
    T = np.column_stack([kin.platform_rates(phi, e)[:3] for e in np.eye(2 + kin.n)[:2]])
    wheels, *_ = np.linalg.lstsq(T, v[:3], rcond=None)
    return wheels, float(np.linalg.norm(T @ wheels - v[:3]))


def test_urdf_gets_an_inertial_on_every_link(robot):
    root = ET.fromstring(mink_peer.urdf_with_inertials(robot))
    links = root.findall("link")
    assert len(links) == 8
    for link in links:
        mass = link.find("inertial/mass")
        assert mass is not None and float(mass.get("value")) > 0, link.get("name")
    assert root.find("mujoco/compiler").get("fusestatic") == "false"


def test_model_is_the_arm_on_a_planar_base(robot):
    import mujoco

    model = mink_peer.mink_model(robot)
    assert model.nq == model.nv == 3 + robot.n_arm
    assert [model.joint(i).name for i in range(3)] == ["base_x", "base_y", "base_yaw"]
    data = mujoco.MjData(model)
    kin = w.Kinematics(robot)
    rng = np.random.default_rng(3)
    for _ in range(20):
        p = np.r_[rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 1 + robot.n_arm)]
        data.qpos[:] = p
        mujoco.mj_kinematics(model, data)
        got = data.xpos[model.body(robot.ee_frame).id]
        np.testing.assert_allclose(got, kin.evaluate(p).position, rtol=0, atol=1e-12)


def test_one_step_keeps_the_no_slip_equality_and_the_box(robot):
    loop = mink_peer.MinkCircle(robot, wheel=4.0, joint=0.3)
    kin = w.Kinematics(robot)
    bound = np.r_[4.0, 4.0, np.full(robot.n_arm, 0.3)]
    loop.q = loop.q + np.r_[0.0, 0.0, 0.4, np.linspace(-0.2, 0.3, robot.n_arm)]  # a heading != 0
    g = loop.ee_position()
    r_d = g + np.array([0.8, -0.5, 0.2])  # far: the step is bound by the box
    v = loop.solve(r_d, np.zeros(3))
    wheels, residual = _wheel_speeds(kin, float(loop.q[2]), v)
    assert residual < 1e-9  # the lateral slip of C, [m/s]
    speeds = np.abs(np.r_[wheels, v[3:]])
    assert np.all(speeds <= bound + BOX_TOL)
    assert np.any(speeds >= bound - 1e-6)  # a bound is active: the check above is not vacuous
    loop.advance()
    assert np.dot(loop.ee_position() - g, r_d - g) > 0  # it moved toward the target


def test_diff_drive_column_reports_mink(robot):
    res = peers.diff_drive_comparison(robot, steps=40)
    mk, ours = res["mink"], res["ours"]
    assert mk["n"] == ours["n"] == 40 and mk["version"] == mink_peer.mink_version()
    assert mk["ratio"]["median"] == pytest.approx(mk["median_us"] / ours["median_us"])
    assert mk["max_no_slip_residual_m_s"] < 1e-9 and mk["max_box_excess_rad_s"] < BOX_TOL
    assert mk["final_position_error_m"] < 1e-3  # the first 0.4 s of the circle are well inside the box
    pk = res["pink"]
    if "skipped" not in pk:  # pink on the same problem keeps the same equality and box
        assert pk["n"] == 40 and pk["max_no_slip_residual_m_s"] < 1e-9 and pk["max_box_excess_rad_s"] < BOX_TOL
        assert pk["final_position_error_m"] < 1e-3
    text = "\n".join(peers.diff_drive_lines(res))
    assert f"| mink {mk['version']} |" in text and "Ratio mink / wdcmm-qp" in text


def test_without_mink_the_column_says_so(robot, monkeypatch):
    monkeypatch.setitem(sys.modules, "mink", None)  # import mink -> ImportError
    assert mink_peer.mink_version() is None
    res = peers.diff_drive_comparison(robot, steps=10)
    assert "mink is not installed" in res["mink"]["skipped"] and "ratio" not in res["mink"]
    assert res["ours"]["n"] == 10
    assert any(line.startswith("mink: skipped (mink is not installed") for line in peers.diff_drive_lines(res))


def test_a_urdf_whose_joints_are_not_the_arm_is_refused(robot):
    panda = w.load_robot("panda_on_base")  # the URDF has finger joints the robot file does not move
    with pytest.raises(w.ModelError, match="joints besides the base"):
        mink_peer.mink_model(panda)
