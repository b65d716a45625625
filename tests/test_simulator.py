"""Simulator: Scheme 2 accuracy on the paper's circle, the recorded arrays, save/load, the scipy
integrators, and a law failing mid-run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wdcmm_qp import CircleTask, ClosedFormLaw, SimulationError, SimulationResult, load_formulation, simulate

SHORT = CircleTask(duration=1.0, radius=0.1)


@pytest.fixture(scope="module")
def short_run(robot, kin):
    return simulate(robot, "wdcmm", SHORT, kinematics=kin, compiled=False)  # the Python loop, as law= runs


def test_scheme2_circle_max_error(circle_scheme2, record_property):
    """Paper section IV-A: Scheme 2 (nu = 6, eta = 0.01) on the circle, max position error < 2.5e-6 m
    (measured ~3.9e-7 m at dt = 0.01 s, RK4)."""
    task, res = circle_scheme2
    err = res.position_error
    record_property("scheme2_circle_max_position_error_m", float(err.max()))
    assert res.complete
    assert res.t[-1] == pytest.approx(30.0)
    assert err.max() < 2.5e-6, err.max()
    assert res.metrics["max_position_error_m"] == pytest.approx(err.max())
    # the task was performed: a circle of radius 1.2 m was drawn and closed
    assert np.ptp(res.r[:, 0]) == pytest.approx(2.4, abs=1e-5)
    np.testing.assert_allclose(res.r[-1], res.r[0], atol=2.5e-6)


def test_result_arrays(circle_scheme2):
    task, res = circle_scheme2
    N = 3001
    expected = {"t": (N,), "q": (N, 8), "pose": (N, 3), "qdot": (N, 8), "r": (N, 3), "r_d": (N, 3),
                "w": (N,), "w_arm": (N,), "compute_time": (N,)}
    arrays = res.arrays()
    for name, shape in expected.items():
        assert name in arrays, name
        assert arrays[name].shape == shape, (name, arrays[name].shape)
        assert np.all(np.isfinite(arrays[name])), name
    np.testing.assert_allclose(res.t, np.linspace(0, 30, N), rtol=0, atol=1e-12)
    # the initial state is the task's
    np.testing.assert_allclose(res.pose[0], [0.0, 0.0, 7 * math.pi / 8], atol=0)
    np.testing.assert_allclose(res.q[0], np.r_[0.0, 0.0, task.theta0], atol=0)
    np.testing.assert_allclose(res.r[0], res.r_d[0], atol=0)
    assert np.all(res.w > 0) and np.all(res.w_arm > 0)
    assert np.all(res.compute_time > 0)
    p = res.params
    assert p["formulation"]["name"] == "wdcmm" and p["task"]["name"] == "circle"
    assert p["dt_s"] == pytest.approx(0.01) and p["integrator"] == "rk4"


def test_recorded_r_is_g_of_recorded_state(circle_scheme2, kin):
    _, res = circle_scheme2
    for k in range(0, len(res.t), 250):
        p = np.r_[res.pose[k], res.q[k, 2:]]
        np.testing.assert_allclose(res.r[k], kin.position(p), rtol=0, atol=1e-14)


@pytest.fixture(scope="module")
def fine_run(robot, kin):
    """SHORT under RK4 at dt = 0.0025 s: the reference trajectory for the integrator tests."""
    return simulate(robot, "wdcmm", SHORT, kinematics=kin, dt=0.0025)


def test_rk4_is_fourth_order(robot, kin, short_run, fine_run):
    """Halving dt (0.02 -> 0.01 s) divides the state error by ~2^4 = 16 (measured ~17.7)."""
    coarse = simulate(robot, "wdcmm", SHORT, kinematics=kin, dt=0.02)
    assert len(coarse.t) == 51 and len(short_run.t) == 101 and len(fine_run.t) == 401
    e_coarse = np.abs(coarse.q - fine_run.q[::8]).max()
    e_short = np.abs(short_run.q - fine_run.q[::4]).max()
    assert e_short < 1e-5  # SHORT is fast (1 s circle, wheels up to ~9.5 rad/s): ~3.5e-6 rad at dt = 0.01
    assert 12 < e_coarse / e_short < 24, (e_coarse, e_short)


def test_dt_not_dividing_duration(robot, kin):
    res = simulate(robot, "mvn", SHORT, kinematics=kin, dt=0.03)
    assert len(res.t) == 34  # 33 steps of 1/33 s
    assert res.t[-1] == pytest.approx(1.0)
    assert res.params["dt_s"] == pytest.approx(1 / 33) and res.params["dt_requested_s"] == 0.03


def test_save_load_round_trip(short_run, tmp_path):
    npz, js = short_run.save(tmp_path / "runs", "short")
    assert npz.name == "short.npz" and js.name == "short.json"
    back = SimulationResult.load(npz)
    for name, arr in short_run.arrays().items():
        np.testing.assert_array_equal(back.arrays()[name], arr, err_msg=name)
    assert set(back.arrays()) == set(short_run.arrays())
    doc = json.loads(js.read_text())
    assert doc["name"] == "short" and "version" in doc
    assert doc["params"]["formulation"]["eta"] == 0.01
    assert doc["metrics"]["max_position_error_m"] == pytest.approx(short_run.position_error.max())
    assert back.params == json.loads(json.dumps(doc["params"]))
    assert back.metrics["max_position_error_m"] == pytest.approx(short_run.metrics["max_position_error_m"])
    with np.load(npz) as z:
        assert {"t", "q", "pose", "qdot", "r", "r_d", "w", "w_arm"} <= set(z.files)


@pytest.mark.parametrize(("method", "rtol"), [("RK45", 1e-8), ("DOP853", 1e-10)])
def test_scipy_integrator(robot, kin, short_run, fine_run, method, rtol):
    """The adaptive scipy integrators, recorded on the same grid, agree with the fine RK4 reference
    better than RK4 at dt = 0.01 s does."""
    res = simulate(robot, "wdcmm", SHORT, kinematics=kin, integrator=method, rtol=rtol, atol=1e-12)
    assert res.complete
    assert res.params["integrator"] == method and res.params["rtol"] == rtol
    assert res.t.shape == short_run.t.shape
    np.testing.assert_allclose(res.t, short_run.t, atol=1e-12)
    assert res.position_error.max() < 1e-5
    e_scipy = np.abs(res.q - fine_run.q[::4]).max()
    e_rk4 = np.abs(short_run.q - fine_run.q[::4]).max()
    assert e_scipy < 1e-7 < e_rk4, (e_scipy, e_rk4)
    assert np.abs(res.qdot - fine_run.qdot[::4]).max() < 1e-5


class FailingLaw:
    """Delegates to a real law, counts calls, and returns NaN from call number ``fail_at`` on."""

    def __init__(self, inner, fail_at: int) -> None:
        self.inner = inner
        self.fail_at = fail_at
        self.calls = 0
        self.last_info: dict = {}

    def __call__(self, ks, r_prime, *, q=None, qdot_prev=None):
        self.calls += 1
        self.last_info = {"calls": self.calls}
        out = self.inner(ks, r_prime, q=q, qdot_prev=qdot_prev)
        return out * np.nan if self.calls >= self.fail_at else out


@pytest.mark.parametrize(("fail_at", "recorded"), [(41, 10), (43, 11)])
def test_nan_law_raises_with_partial_result(robot, kin, short_run, fail_at, recorded):
    """RK4 calls the law 4 times per step, the first call at the recorded state: failing at call
    41 = 4*10+1 is the record of step 10 (10 rows kept), at call 43 a stage of step 10 (11 rows)."""
    law = FailingLaw(ClosedFormLaw(load_formulation("wdcmm"), robot.n_q), fail_at)
    with pytest.raises(SimulationError) as ei:
        simulate(robot, "wdcmm", SHORT, kinematics=kin, law=law)
    err = ei.value
    assert "non-finite" in str(err)
    assert err.step == 10
    assert err.time == pytest.approx(0.1 if fail_at == 41 else 0.105)
    res = err.result
    assert isinstance(res, SimulationResult)
    assert not res.complete and "error" in res.events
    assert res.t.shape == (recorded,) and res.q.shape == (recorded, 8) and res.qdot.shape == (recorded, 8)
    assert res.r.shape == (recorded, 3) and res.w.shape == (recorded,)
    assert np.all(np.isfinite(res.qdot))
    # what was recorded is what the real law gave: identical to the undisturbed run
    np.testing.assert_array_equal(res.qdot, short_run.qdot[:recorded])
    np.testing.assert_array_equal(res.q, short_run.q[:recorded])
    # the law's last_info was recorded at every recorded state (its record-time call number)
    np.testing.assert_array_equal(res.extra["calls"], 4 * np.arange(recorded) + 1)


def test_nan_law_with_scipy_integrator(robot, kin):
    law = FailingLaw(ClosedFormLaw(load_formulation("wdcmm"), robot.n_q), 5)
    with pytest.raises(SimulationError) as ei:
        simulate(robot, "wdcmm", SHORT, kinematics=kin, law=law, integrator="RK45")
    res = ei.value.result
    assert isinstance(res, SimulationResult) and not res.complete
    # the adaptive path records on the grid after integrating: nothing was recorded yet
    assert res.t.shape == (0,) and res.q.shape == (0, 8) and res.r.shape == (0, 3)
    assert ei.value.time is not None and 0 <= ei.value.time < 0.1


def test_robot_by_name_and_default_task(robot):
    res = simulate("wmsdm", "mvn", CircleTask(duration=0.2), dt=0.05)
    assert res.params["robot"]["name"] == robot.name
    assert len(res.t) == 5
