"""The Controller's compiled weighted QP with the manipulability damper's row
(:mod:`wdcmm_qp.kernels.damper_kernel`) against its numpy path (the simulator's QP law)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.qp.damper import MARGIN
from wdcmm_qp.qp.eq4 import metric

EPS = float(np.finfo(float).eps)
TH0 = np.array(w.CircleTask(duration=8.0).theta0)
FLOOR, GAIN = 0.9, 1.0


def _pair(robot: w.Robot, eta: float, **kw: object) -> tuple[w.Controller, w.Controller]:
    opts = dict(parameters=w.Parameters(nu=6.0, eta=eta), solver="daqp", damper=w.ManipulabilityDamper(FLOOR, GAIN),
                limits=[w.VelocityLimit(wheel=4.0, joint=0.3)], **kw)
    fast, slow = w.Controller(robot, **opts), w.Controller(robot, compiled=False, **opts)  # type: ignore[arg-type]
    assert fast.path == "kernel" and slow.path == "numpy"
    return fast, slow


@pytest.mark.parametrize("eta", [0.0, 1e-2])
def test_weighted_damper_steps_are_the_numpy_steps(robot, kin, eta):
    """300 random states, w_arm(0) drawn around w_arm so that the row binds at about half of them:
    the compiled step is the numpy step to 1e-9 relative (or 10 eps cond(M)), certified where numpy
    certifies it, the row active at the same steps (no eq. (4) certificate there), and it holds."""
    fast, slow = _pair(robot, eta)
    rng = np.random.default_rng(5)
    worst, active, compiled = 0.0, 0, 0
    for k in range(300):
        p = np.r_[rng.normal(size=2), rng.uniform(-math.pi, math.pi), TH0 + rng.uniform(-0.6, 0.6, robot.n_arm)]
        q = np.r_[0.0, 0.0, p[3:]]
        ks = kin.evaluate(p)
        r_d = ks.position + rng.normal(scale=0.3 if k % 2 else 1e-3, size=3)
        fast.reset(), slow.reset()
        w0 = ks.w_arm * rng.uniform(0.95, 1.1)
        fast.law.damper.w_arm0 = slow.law.damper.w_arm0 = w0
        a, b = fast.step_to(p, q, r_d, np.zeros(3)), slow.step_to(p, q, r_d, np.zeros(3))
        if a.info.get("compiled") != 1.0:
            continue
        compiled += 1
        assert a.certified and b.certified, k
        row_active = math.isnan(b.info["cert_sensitivity"])
        assert math.isnan(a.info["cert_sensitivity"]) == row_active, k
        active += row_active
        lower = -GAIN * (ks.w_arm - (FLOOR + MARGIN) * w0)
        assert ks.xi_arm @ a.qdot >= lower - 1e-9 * (1.0 + abs(lower))
        assert a.info["cert_row_violation"] <= 1e-9
        kappa = float(np.linalg.cond(metric(ks.J, eta=eta, Lambda=fast.formulation.Lambda_diag(robot.n_q))))
        rel = float(np.max(np.abs(a.qdot - b.qdot))) / max(1.0, float(np.max(np.abs(b.qdot))))
        worst = max(worst, rel / max(1e-9, 10 * EPS * kappa))
    assert worst <= 1.0, worst
    assert compiled >= 250 and 50 <= active <= compiled - 50, (compiled, active)


def test_a_run_with_the_damper_is_stepped_as_numpy_steps_it(robot, kin):
    """200 steps of the circle from the paper's start: each state of the compiled controller's own
    closed loop is stepped by the numpy controller given the same previous velocity and w_arm(0)
    (the first step's w_arm, set by each), to 1e-9 relative or 10 eps cond(M)."""
    task = w.CircleTask(duration=2.0)
    fast, slow = _pair(robot, 0.01)
    p = task.initial_p(robot.n_arm)
    ref = task.reference(kin.evaluate(p).position)
    worst = 0.0
    for k in range(200):
        r_d, v_d = ref(0.01 * k)
        q = np.r_[0.0, 0.0, p[3:]]
        slow.qdot_prev = fast.qdot_prev
        a, b = fast.step_to(p, q, r_d, v_d), slow.step_to(p, q, r_d, v_d)
        assert a.info["compiled"] == 1.0 and a.certified and b.certified
        kappa = float(np.linalg.cond(metric(kin.evaluate(p).J, eta=0.01, Lambda=fast.formulation.Lambda_diag(8))))
        rel = float(np.max(np.abs(a.qdot - b.qdot))) / max(1.0, float(np.max(np.abs(b.qdot))))
        worst = max(worst, rel / max(1e-9, 10 * EPS * kappa))
        p = p + 0.01 * kin.platform_rates(p[2], a.qdot)
    assert worst <= 1.0, worst
    assert fast.law.damper.w_arm0 == slow.law.damper.w_arm0


def test_a_kernel_that_stops_early_hands_the_step_to_numpy(robot, kin):
    """DAQP limited to one iteration stops inside the kernel: the step is numpy's (here its fallback)."""
    fast = w.Controller(robot, solver="daqp", damper=w.ManipulabilityDamper(FLOOR, GAIN), fallback="zero",
                        limits=[w.VelocityLimit(wheel=0.5, joint=0.02)], settings={"iter_limit": 1})
    assert fast.path == "kernel"
    rng = np.random.default_rng(3)
    stopped = 0
    for _ in range(20):
        p = np.r_[rng.normal(size=2), rng.uniform(-math.pi, math.pi), TH0 + rng.normal(size=6)]
        r_d = kin.evaluate(p).position + rng.normal(scale=0.3, size=3)
        s = fast.step_to(p, np.r_[0.0, 0.0, p[3:]], r_d, np.zeros(3))
        fast.reset()
        if fast._engine.last_return() != 0:
            stopped += 1
            assert s.info.get("compiled", 0.0) != 1.0 and not s.certified
    assert stopped > 0


def test_a_compiled_run_with_the_damper_steps_as_the_law(robot, kin):
    """A weighted QP formulation with limits and a damper (floor 0.9) runs as the compiled
    ``qpd_rk4`` loop; every 10th recorded velocity is the numpy law's at the recorded state with
    the recorded previous velocity and w_arm(0) (1e-9 relative or 10 eps cond(M)); every step is
    certified, the row holds to 1e-9 and the floor at every sample."""
    from wdcmm_qp.formulation import load_formulation
    from wdcmm_qp.qp import make_qp_law

    base = load_formulation("wdcmm_qp_limits")
    form = base.with_params(name="weighted_damper", tables={**base.tables, "damper": {"floor": FLOOR, "gain": GAIN}})
    task = w.CircleTask(duration=10.0)
    r = w.simulate(robot, form, task)
    assert r.params["kernel"]["loop"] == "qpd_rk4"
    assert np.all(r.extra["cert_ok"] == 1.0) and np.max(r.extra["cert_row_violation"]) <= 1e-9
    assert np.min(r.w_arm / r.w_arm[0]) >= FLOOR
    law = make_qp_law(form, robot.n_q, robot=robot)
    law.damper.w_arm0 = float(r.w_arm[0])
    ref = task.reference(kin.evaluate(np.r_[r.pose[0], r.q[0, 2:]]).position)
    worst = 0.0
    for k in range(0, len(r.t), 10):
        p = np.r_[r.pose[k], r.q[k, 2:]]
        ks = kin.evaluate(p)
        r_d, v_d = ref(float(r.t[k]))
        x = law(ks, v_d + form.lambda_p * (r_d - ks.position), q=r.q[k], qdot_prev=None if k == 0 else r.qdot[k - 1])
        kappa = float(np.linalg.cond(metric(ks.J, eta=form.eta, Lambda=form.Lambda_diag(robot.n_q))))
        rel = float(np.max(np.abs(r.qdot[k] - x))) / max(1.0, float(np.max(np.abs(x))))
        worst = max(worst, rel / max(1e-9, 10 * EPS * kappa))
    assert worst <= 1.0, worst
