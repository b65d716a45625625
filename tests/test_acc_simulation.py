"""The second-order simulation: closed form vs QP over whole runs, the limits' promise, the reduction
to the velocity level, integrators, breakpoints, and the acceptance runs on the paper's paths (slow)."""

from __future__ import annotations

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.acc_simulation import simulate_acceleration
from wdcmm_qp.trajectories import CircleTrajectory, VTrajectory

VMAX = np.r_[4.0, 4.0, np.full(6, 0.3)]  # acc_wdcmm_qp_limits [rad/s]
AMAX = 1.0  # [rad/s^2]


@pytest.fixture(scope="module")
def short_circle():
    return CircleTrajectory(duration=5.0)


@pytest.fixture(scope="module")
def closed_form_run(kin, short_circle):
    return simulate_acceleration("wmsdm", "acc_wdcmm", short_circle, kinematics=kin)


def test_records_every_array_and_qddot(closed_form_run):
    res = closed_form_run
    n = len(res.t)
    assert n == 501 and res.extra["qddot"].shape == (n, 8)
    for name in ("q", "pose", "qdot", "r", "r_d", "w", "w_arm", "compute_time"):
        assert len(getattr(res, name)) == n
    np.testing.assert_array_equal(res.qdot[0], 0.0)  # from rest
    assert res.params["level"] == "acceleration" and res.params["control"] == "continuous"
    # the recorded acceleration is the derivative of the recorded velocity (central difference, O(dt^2))
    qdd, dt = res.extra["qddot"], res.params["dt_s"]
    central = (res.qdot[2:] - res.qdot[:-2]) / (2 * dt)
    assert np.abs(central - qdd[1:-1]).max() <= 1e-2 * np.abs(qdd).max()


def test_recorded_acceleration_is_the_law_at_the_recorded_state(kin, short_circle, closed_form_run):
    from wdcmm_qp.acceleration import AccelerationKinematics, commanded_acceleration, wdcmm_acceleration

    res, akin = closed_form_run, AccelerationKinematics(kin)
    ref = short_circle.reference(res.r[0])
    for k in (0, 123, 250, 499):
        p = np.r_[res.pose[k], res.q[k, 2:]]
        ks, drift = akin.evaluate(p, res.qdot[k])
        r_d, v_d = ref(res.t[k])
        a_d = commanded_acceleration(ref.acceleration(res.t[k]), v_d, r_d, ks.position, ks.J @ res.qdot[k],
                                     kp=400.0, kv=40.0)
        law = wdcmm_acceleration(ks.J, ks.xi, res.qdot[k], a_d - drift, nu=6.0, eta=0.01,
                                 Lambda=np.r_[0, 0, np.ones(6)], kn=10.0)
        np.testing.assert_allclose(res.extra["qddot"][k], law, rtol=0, atol=1e-12)


@pytest.mark.parametrize("form", ["deviation", "textbook"])
def test_qp_run_equals_the_closed_form_run(kin, short_circle, closed_form_run, form):
    res = simulate_acceleration("wmsdm", "acc_wdcmm_qp", short_circle, kinematics=kin, qp_form=form)
    assert np.abs(res.q - closed_form_run.q).max() <= 1e-8
    assert np.all(res.extra["cert_ok"] == 1.0)
    assert np.nanmax(res.extra["cert_eq4_distance"]) <= 1e-9


def test_limits_hold_at_every_step(kin):
    """A circle in 8 s needs more than the limits allow: the bounds are active, and every integrated
    q'' and q' (held q'': the velocity is linear between samples) lies in its box to 1e-9."""
    res = simulate_acceleration("wmsdm", "acc_wdcmm_qp_limits", CircleTrajectory(duration=8.0), kinematics=kin)
    qdd, qd, dt = res.extra["qddot"], res.qdot, res.params["dt_s"]
    assert res.params["control"] == "sampled"
    assert np.max(np.abs(qdd) - AMAX) <= 1e-9
    assert np.max(np.abs(qd) - VMAX) <= 1e-9
    np.testing.assert_allclose(qd[1:], qd[:-1] + dt * qdd[:-1], rtol=0, atol=1e-12)
    assert np.mean(np.isclose(np.abs(qdd), AMAX, rtol=0, atol=1e-9).any(axis=1)) > 0.05  # acceleration bound active
    assert np.mean(np.isclose(np.abs(qd), VMAX, rtol=0, atol=1e-9).any(axis=1)) > 0.05  # velocity bound active
    assert np.all(res.extra["cert_ok"] == 1.0) and res.events["solver_failures"] == 0


def test_given_start_velocity(kin, short_circle):
    v0 = np.r_[0.5, -0.2, 0.01, 0, 0, 0, 0, -0.02]
    res = simulate_acceleration("wmsdm", "acc_wdcmm", short_circle, kinematics=kin, qdot0=v0)
    np.testing.assert_array_equal(res.qdot[0], v0)
    assert res.metrics["max_position_error_m"] < 0.01  # the task error the start velocity causes decays


def test_reduces_to_the_velocity_level(kin):
    """k_n -> inf with K_v = k_n, K_p = lambda_p k_n (acc_derivation.md eq. (A9)): the run approaches the
    velocity-level Scheme 2 run as 1/k_n."""
    task = CircleTrajectory(duration=4.0)
    vel = w.simulate("wmsdm", "wdcmm", task, kinematics=kin, dt=0.005)
    base = w.load_formulation("acc_wdcmm")
    gaps = []
    for kn in (40.0, 80.0):
        form = base.with_params(tables={"acceleration": {"kp": 20.0 * kn, "kv": kn, "kn": kn}})
        res = simulate_acceleration("wmsdm", form, task, kinematics=kin, dt=0.005)
        gaps.append(float(np.abs(res.q - vel.q).max()))
    assert gaps[1] < 0.01 and 1.8 <= gaps[0] / gaps[1] <= 2.2, gaps


def test_adaptive_integrator_agrees_with_rk4(kin, short_circle, closed_form_run):
    res = simulate_acceleration("wmsdm", "acc_wdcmm", short_circle, kinematics=kin, integrator="DOP853")
    assert len(res.t) == len(closed_form_run.t)
    assert np.abs(res.q - closed_form_run.q).max() <= 1e-5  # RK4's truncation error at dt = 0.01 s


def test_acceleration_jump_is_a_breakpoint(kin):
    """The V's turning point (an acceleration jump): RK4 lands on it and the error stays tiny."""
    res = simulate_acceleration("wmsdm", "acc_wdcmm", VTrajectory(duration=10.0, length=1.5), kinematics=kin)
    assert res.metrics["max_position_error_m"] <= 1e-7


@pytest.mark.slow
def test_acceptance_on_the_paper_circle(kin):
    """Acceleration-level Scheme 2 on the paper's circle: max error <= 2.5e-6 m, min w_arm >= 0.5 w_arm(0);
    its QP equals it over the whole run; with limits every q'' and q' is in its box."""
    cf = simulate_acceleration("wmsdm", "acc_wdcmm", CircleTrajectory(), kinematics=kin)
    m = cf.metrics
    assert m["max_position_error_m"] <= 2.5e-6 and m["min_w_arm"] >= 0.5 * m["initial_w_arm"]
    qp = simulate_acceleration("wmsdm", "acc_wdcmm_qp", CircleTrajectory(), kinematics=kin)
    assert np.abs(qp.q - cf.q).max() <= 1e-8
    tb = simulate_acceleration("wmsdm", "acc_wdcmm_qp", CircleTrajectory(), kinematics=kin,
                               qp_form="textbook")
    assert np.abs(tb.q - cf.q).max() <= 1e-8
    lim = simulate_acceleration("wmsdm", "acc_wdcmm_qp_limits", CircleTrajectory(), kinematics=kin)
    assert np.max(np.abs(lim.extra["qddot"]) - AMAX) <= 1e-9 and np.max(np.abs(lim.qdot) - VMAX) <= 1e-9


@pytest.mark.slow
def test_acceptance_on_the_v(kin):
    cf = simulate_acceleration("wmsdm", "acc_wdcmm", VTrajectory(), kinematics=kin)
    assert cf.metrics["max_position_error_m"] <= 2.5e-6
    lim = simulate_acceleration("wmsdm", "acc_wdcmm_qp_limits", VTrajectory(), kinematics=kin)
    assert np.max(np.abs(lim.extra["qddot"]) - AMAX) <= 1e-9 and np.max(np.abs(lim.qdot) - VMAX) <= 1e-9
