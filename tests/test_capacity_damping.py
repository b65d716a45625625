"""Damping weighted by capacity: Lambda = "limits" is diag(1 / velocity limit) from the formulation's own [limits]."""

from __future__ import annotations

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.cli import main
from wdcmm_qp.errors import ConfigError
from wdcmm_qp.formulation import Formulation, load_formulation

EXPECTED = np.r_[0.25, 0.25, np.full(6, 1 / 0.3)]


def test_shipped_capacity_formulation_weights_each_coordinate_by_its_limit() -> None:
    form = load_formulation("wdcmm_qp_capacity_limits")
    assert form.Lambda == "limits" and form.eta == 0.003
    assert np.array_equal(form.Lambda_diag(8), EXPECTED)


def test_lists_of_limits_per_coordinate() -> None:
    form = Formulation("f", law="qp", Lambda="limits",
                       tables={"limits": {"wheel_velocity": [4.0, 2.0],
                                          "joint_velocity": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]}})
    assert np.allclose(form.Lambda_diag(8), [0.25, 0.5, 10, 5, 1 / 0.3, 2.5, 2, 1 / 0.6], rtol=1e-15)
    with pytest.raises(ConfigError, match="6 entries, expected 3"):
        form.Lambda_diag(5)


@pytest.mark.parametrize("tables, fragment", [
    ({}, "give \\[limits\\] wheel_velocity"),
    ({"limits": {"wheel_velocity": 4.0}}, "give \\[limits\\] joint_velocity"),
    ({"limits": {"wheel_velocity": 4.0, "joint_velocity": "urdf"}}, "numbers > 0.*'urdf'"),
    ({"limits": {"wheel_velocity": [4.0, 0.0], "joint_velocity": 0.3}}, "numbers > 0"),
    ({"limits": {"wheel_velocity": True, "joint_velocity": 0.3}}, "numbers > 0"),
])
def test_without_numeric_velocity_limits_it_is_refused(tables: dict, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment) as ei:
        Formulation("f", law="qp", Lambda="limits", tables=tables)
    assert ei.value.name == "Lambda"


def test_a_closed_form_formulation_has_no_limits_to_weigh_by() -> None:
    with pytest.raises(ConfigError, match="Lambda = 'limits'"):
        load_formulation("wdcmm").with_params(Lambda="limits")
    with pytest.raises(ConfigError, match="'arm', 'limits'"):
        Formulation("f", Lambda="capacity")


def test_cli_refuses_it_in_one_line(capsys: pytest.CaptureFixture) -> None:
    assert main(["simulate", "--formulation", "wdcmm", "--param", "Lambda=limits", "--out", "/nonexistent/x"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Lambda = 'limits'" in err


def test_same_run_as_the_explicit_list(kin: w.Kinematics) -> None:
    task = w.CircleTask(duration=1.0)
    a = w.simulate("wmsdm", "wdcmm_qp_capacity_limits", task, kinematics=kin)
    form = load_formulation("wdcmm_qp_capacity_limits").with_params(Lambda=tuple(EXPECTED.tolist()))
    b = w.simulate("wmsdm", form, task, kinematics=kin)
    assert np.array_equal(a.qdot, b.qdot) and np.array_equal(a.r, b.r)


def test_controller_parameters_take_limits_from_its_velocity_limit() -> None:
    robot = w.load_robot()
    ctrl = w.Controller(robot, w.Parameters(eta=0.003, Lambda="limits"), solver="daqp",
                        limits=[w.VelocityLimit(wheel=4.0, joint=0.3)])
    assert np.array_equal(ctrl.law.Lambda, EXPECTED)
    with pytest.raises(ConfigError, match="joint_velocity"):
        w.Controller(robot, w.Parameters(Lambda="limits"), solver="daqp", limits=[w.VelocityLimit(wheel=4.0)])
