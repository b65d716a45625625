"""Controller.step_batch: N states in one call equal N single steps of the numpy path."""

from __future__ import annotations

import math

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.errors import ConfigError


def _states(robot: w.Robot, kin: w.Kinematics, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    P = np.c_[rng.normal(size=(n, 2)), rng.uniform(-math.pi, math.pi, (n, 1 + robot.n_arm))]
    P[::9, 4:6] = 0.0  # the arm stretched: singular
    R = np.array([kin.evaluate(p).position for p in P]) + rng.normal(scale=0.05, size=(n, 3))
    return P, R, rng.normal(scale=0.2, size=(n, 3))


@pytest.mark.parametrize("kw", [{"law": "wdcmm"}, {"law": "mvn"},
                                {"solver": "daqp", "limits": [w.VelocityLimit(wheel=4.0, joint=0.3)]},
                                {"solver": "daqp", "limits": [w.VelocityLimit(wheel=4.0, joint=0.3),
                                                              w.AccelerationLimit(2.0)], "dt": 0.01}],
                         ids=["wdcmm", "mvn", "qp_box", "qp_accel"])
def test_batch_rows_are_single_numpy_steps(robot, kin, kw):
    P, R, V = _states(robot, kin, 300, 4)
    fast = w.Controller(robot, **kw)
    slow = w.Controller(robot, compiled=False, **kw)
    rng = np.random.default_rng(5)
    for prev in (None, rng.uniform(-0.3, 0.3, (len(P), robot.n_q))):
        qd, ok = fast.step_batch(P, R, V, None if "dt" not in kw else prev)
        assert ok.mean() >= 0.9 and fast.qdot_prev is None
        for i in range(len(P)):
            slow.qdot_prev = None if ("dt" not in kw or prev is None) else prev[i]
            ys = slow.step_to(P[i], np.r_[0.0, 0.0, P[i, 3:]], R[i], V[i])
            y = ys.qdot
            assert ok[i] or not ys.certified, i  # a row uncertified here is uncertified in numpy too
            assert np.max(np.abs(qd[i] - y)) <= 1e-9 * max(1.0, float(np.max(np.abs(y)))), i


def test_batch_refuses_bad_shapes(robot):
    ctrl = w.Controller(robot, law="wdcmm")
    with pytest.raises(ConfigError, match="step_batch"):
        ctrl.step_batch(np.zeros((4, 8)), np.zeros((4, 3)), np.zeros((4, 3)))
    with pytest.raises(ConfigError, match="step_batch"):
        ctrl.step_batch(np.zeros((4, 9)), np.zeros((4, 3)), np.full((4, 3), np.nan))
    with pytest.raises(ConfigError, match="numbers"):
        ctrl.step_batch([["a"] * 9], np.zeros((1, 3)), np.zeros((1, 3)))
