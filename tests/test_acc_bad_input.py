"""Bad input to the acceleration level: typed ConfigErrors naming the value, before any step."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.acc_simulation import simulate_acceleration
from wdcmm_qp.trajectories import CircleTrajectory

GAINS = {"kp": 400.0, "kv": 40.0, "kn": 10.0}


def acc_form(law: str = "acc_wdcmm", **tables):
    return w.Formulation("bad", law=law, tables={"acceleration": dict(GAINS), **tables})


@pytest.mark.parametrize("key", ["kp", "kv", "kn"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf, "10", True, None])
def test_gains_must_be_finite_and_positive(key, value):
    with pytest.raises(w.ConfigError, match=re.escape(f"[acceleration] {key} must be a finite number > 0")) as err:
        w.Formulation("bad", law="acc_wdcmm", tables={"acceleration": {**GAINS, key: value}})
    assert err.value.name == f"acceleration.{key}"


def test_gain_table_keys():
    with pytest.raises(w.ConfigError, match="unknown \\[acceleration\\] keys \\['kd'\\]"):
        acc_form(acceleration={**GAINS, "kd": 1.0})
    with pytest.raises(w.ConfigError, match="missing \\['kn'\\]"):
        acc_form(acceleration={"kp": 1.0, "kv": 1.0})
    with pytest.raises(w.ConfigError, match="needs an \\[acceleration\\] table"):
        w.Formulation("bad", law="acc_wdcmm")


def test_tables_and_limits_the_law_does_not_take():
    with pytest.raises(w.ConfigError, match="'limits' is not used: law 'acc_wdcmm' reads"):
        acc_form(limits={"acceleration": 1.0})  # the closed form has no limits
    with pytest.raises(w.ConfigError, match="'damper' is not used: law 'acc_qp' reads"):
        acc_form("acc_qp", damper={"floor": 0.5})
    with pytest.raises(w.ConfigError, match="not available at the acceleration level"):
        acc_form("acc_qp", limits={"joint_position": {"gain": 5.0}})


@pytest.mark.parametrize("bound", [0, 0.0, [1, 1, 0, 1, 1, 1, 1, 1]])
def test_zero_acceleration_bound_is_infeasible(bound):
    with pytest.raises(w.ConfigError, match="acceleration = 0") as err:
        acc_form("acc_qp", limits={"acceleration": bound})
    assert err.value.name == "limits.acceleration"


def test_negative_acceleration_bound(kin):
    form = acc_form("acc_qp", solver={"name": "daqp"}, limits={"acceleration": -1.0})
    with pytest.raises(w.ConfigError, match="acceleration must be > 0"):
        simulate_acceleration("wmsdm", form, CircleTrajectory(duration=1.0), kinematics=kin)


def test_lambda_p_is_not_an_acceleration_parameter(tmp_path):
    path = tmp_path / "f.toml"
    path.write_text('law = "acc_wdcmm"\n[parameters]\nnu = 6.0\nlambda_p = 20.0\n'
                    '[acceleration]\nkp = 1.0\nkv = 1.0\nkn = 1.0\n')
    with pytest.raises(w.ConfigError, match="unknown parameters \\['lambda_p'\\].*kp, kv"):
        w.load_formulation(path)


@pytest.mark.parametrize("qdot0, fragment", [
    (np.zeros(7), "shape (7,)"), (np.zeros((2, 8)), "shape (2, 8)"), ([0.0] * 7 + [math.nan], "finite"),
    (["a"] * 8, "8 numbers"),
])
def test_mismatched_start_velocity(kin, tools, qdot0, fragment):
    spy = tools.SpyKinematics(kin)
    with pytest.raises(w.ConfigError, match=fragment.replace("(", "\\(").replace(")", "\\)")) as err:
        simulate_acceleration("wmsdm", "acc_wdcmm", CircleTrajectory(), kinematics=spy, qdot0=qdot0)
    assert err.value.name == "qdot0" and spy.calls == 0


def test_start_velocity_outside_the_limits(kin, tools):
    spy = tools.SpyKinematics(kin)
    v0 = np.r_[0.0, 0.0, 0.31, np.zeros(5)]
    with pytest.raises(w.ConfigError, match="qdot0\\[2\\] = 0.31 rad/s lies outside its velocity limit 0.3"):
        simulate_acceleration("wmsdm", "acc_wdcmm_qp_limits", CircleTrajectory(), kinematics=spy, qdot0=v0)
    assert spy.calls == 0


def test_control_and_integrator(kin):
    with pytest.raises(w.ConfigError, match="hold only for sampled control"):
        simulate_acceleration("wmsdm", "acc_wdcmm_qp_limits", CircleTrajectory(), kinematics=kin, control="continuous")
    with pytest.raises(w.ConfigError, match="rk4"):
        simulate_acceleration("wmsdm", "acc_wdcmm_qp_limits", CircleTrajectory(), kinematics=kin, integrator="RK45")
    with pytest.raises(w.ConfigError, match="unknown control"):
        simulate_acceleration("wmsdm", "acc_wdcmm", CircleTrajectory(), kinematics=kin, control="held")
    with pytest.raises(w.ConfigError, match="dt must be"):
        simulate_acceleration("wmsdm", "acc_wdcmm", CircleTrajectory(), kinematics=kin, dt=0.0)


def test_options_for_the_closed_form_and_unknown_qp_form(kin):
    with pytest.raises(w.ConfigError, match="apply to QP formulations"):
        simulate_acceleration("wmsdm", "acc_wdcmm", kinematics=kin, law_options={"solver": "daqp"})
    with pytest.raises(w.ConfigError, match="unknown QP form"):
        simulate_acceleration("wmsdm", "acc_wdcmm_qp", kinematics=kin, qp_form="normal")
