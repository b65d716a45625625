"""The QP-data kernel and the QP law on its data (``simulate(..., compiled=True)`` for QP laws).

References: :func:`wdcmm_qp.qp.eq4.build_wdcmm_step` (SVDs in numpy) for x4 and the metric at
random and singular states; the uncompiled QP law on the same states; whole runs.

A note on whole runs with active limits: the constrained Scheme 2 loop amplifies rounding-level
differences (measured on the 8 s circle with ``wdcmm_qp_limits``: a 1e-13 rad change of phi0 grows
to 4e-6 rad in the uncompiled run itself at t ~ 6.5 s, where the wheel bound becomes active).
There compiled and uncompiled runs are compared step by step at the same states; whole runs are
compared where the loop is not that sensitive.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wdcmm_qp import CircleTask, ConfigError, load_formulation, simulate
from wdcmm_qp.kernels.qp_law import CompiledKinematics, CompiledQPLaw, KernelState
from wdcmm_qp.qp import make_qp_law
from wdcmm_qp.qp.eq4 import ETA_FLOOR, build_wdcmm_step

ARRAYS = ("q", "pose", "qdot", "r", "r_d", "w", "w_arm")


@pytest.mark.parametrize("eta", [0.0, 1e-6, 1e-2, 1.0])
def test_step_data_matches_numpy(robot, kin, eta):
    form = load_formulation("wdcmm_qp").with_params(eta=eta, nu=4.0)
    ck = CompiledKinematics(robot, form)
    rng = np.random.default_rng(int(eta * 1e6) + 5)
    lam = form.Lambda_diag(robot.n_q)
    states = [np.r_[rng.normal(size=2), rng.uniform(-math.pi, math.pi, 7)] for _ in range(150)]
    states += [np.r_[0.0, 0.0, 0.4, np.zeros(6)], np.r_[0.0, 0.0, 1.0, 0.3, 0.2, 0.0, 0.5, 0.0, 0.1]]
    floored = 0
    for p in states:
        ks = kin.evaluate(p)
        cs = ck.evaluate(p)
        assert isinstance(cs, KernelState)
        rp = rng.normal(size=3)
        ref = build_wdcmm_step(ks.J, ks.xi, rp, nu=4.0, eta=eta, Lambda=lam)
        x4 = cs.G @ rp + cs.n
        assert np.linalg.norm(x4 - ref.x4) <= 1e-9 * np.linalg.norm(ref.x4)
        np.testing.assert_allclose(cs.position, ks.position, rtol=0, atol=1e-14)
        assert cs.w == pytest.approx(ks.w, rel=1e-12, abs=1e-18)
        ev = np.linalg.eigvalsh(ref.M)
        if cs.degenerate:  # the numpy metric floors its spectrum here: the law uses the numpy step
            floored += 1
            trace_floor = ETA_FLOOR**2 * max(1.0, float(np.trace(ref.M)))
            assert ev[0] <= trace_floor * (1 + 1e-9)
            continue
        assert ev[0] > ETA_FLOOR**2 * max(1.0, ev[-1])
        assert np.linalg.norm(cs.M - ref.M) <= 1e-12 * np.linalg.norm(ref.M)
    # eta below the floor: every damped direction is floored; otherwise only a few states
    assert floored == len(states) if 0 < eta < ETA_FLOOR else floored <= 0.1 * len(states)


@pytest.mark.parametrize("name", ["wdcmm_qp_limits", "scheme1_qp_limits", "wdcmm_qp_accel"])
def test_law_matches_numpy_step_by_step(robot, kin, name):
    """At every recorded state of an uncompiled run, the compiled QP law gives the same qdot."""
    task = CircleTask(duration=8.0)
    run = simulate(robot, name, task, kinematics=kin)
    form = load_formulation(name)
    ck = CompiledKinematics(robot, form)
    law_c = CompiledQPLaw(form, robot.n_q, robot=robot)
    law_p = make_qp_law(form, robot.n_q, robot=robot)
    for law in (law_c, law_p):
        law.bind(dt=run.params["dt_s"])
    ref = task.reference(run.r[0])
    worst = 0.0
    n_active = 0
    for k in range(0, len(run.t), 3):
        p = np.r_[run.pose[k], run.q[k, 2:]]
        prev = run.qdot[k - 1] if k else None
        r_d, v_d = ref(float(run.t[k]))
        ks = kin.evaluate(p)
        rp = v_d + form.lambda_p * (r_d - ks.position)
        xc = law_c(ck.evaluate(p), rp, q=run.q[k], qdot_prev=prev)
        xp = law_p(ks, rp, q=run.q[k], qdot_prev=prev)
        worst = max(worst, float(np.max(np.abs(xc - xp))))
        n_active += int(math.isnan(law_c.last_info["cert_eq4_distance"]))
        assert law_c.last_info["cert_ok"] == 1.0
    assert n_active > 20  # the limits are active on part of the run
    assert worst <= 1e-9, worst


@pytest.mark.parametrize("name", ["wdcmm_qp", "scheme1_qp_limits"])
def test_whole_runs_agree(robot, kin, name):
    task = CircleTask(duration=8.0)
    a = simulate(robot, name, task, kinematics=kin, compiled=True)
    b = simulate(robot, name, task, kinematics=kin)
    assert np.array_equal(a.t, b.t) and set(a.extra) == set(b.extra) and a.events == b.events
    for k in ARRAYS:
        assert float(np.max(np.abs(getattr(a, k) - getattr(b, k)))) <= 1e-10, k
    assert a.params["law"]["kernel"]["compiled"]


@pytest.mark.parametrize("name", ["wdcmm_qp_priority_limits", "wdcmm_qp_timescaled_limits"])
def test_other_objectives_are_refused(robot, kin, name):
    with pytest.raises(ConfigError) as ei:
        simulate(robot, name, CircleTask(duration=0.1), kinematics=kin, compiled=True)
    assert ei.value.name == "compiled"
