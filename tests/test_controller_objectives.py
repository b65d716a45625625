"""The Controller's compiled tracking-first and time-scaled steps (:mod:`wdcmm_qp.compiled_objectives`)
against its numpy path (the simulator's laws) along a short circle, with the damper.

Each state of the compiled controller's own closed loop is stepped by a ``compiled=False``
controller given the same previous velocity and the same damper w_arm(0); the bounds are the
compiled run tests' per-step bounds (tests/test_kernel_priority.py, tests/test_kernel_ts.py)."""

from __future__ import annotations

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.qp.backends import make_backend
from wdcmm_qp.qp.eq4 import metric
from wdcmm_qp.qp.priority import MU_LP, tracking_stage
from wdcmm_qp.resolution import wdcmm_velocity

EPS = float(np.finfo(float).eps)
DT = 0.01
LIMITS = [w.VelocityLimit(wheel=4.0, joint=0.3)]
TASK = w.CircleTask(duration=1.5)
SCHEMES = {"scheme2": 0.01, "scheme1": 0.0}


def _pair(robot, objective, eta, **kw):
    prm = w.Parameters(nu=6.0, eta=eta)
    fast = w.Controller(robot, prm, solver="daqp", objective=objective, limits=LIMITS,
                        damper=w.ManipulabilityDamper(0.5, 1.0), **kw)
    # the reference asks DAQP for the compiled stages' primal_tol (tests/test_kernel_priority.py)
    slow = w.Controller(robot, prm, solver="daqp", objective=objective, limits=LIMITS,
                        damper=w.ManipulabilityDamper(0.5, 1.0), compiled=False,
                        settings={"primal_tol": 1e-12} if objective == "tracking_first" else None, **kw)
    assert fast.path == "kernel" and slow.path == "numpy"
    return fast, slow


def _advance(kin, p, q, qdot):
    p = p + DT * kin.platform_rates(p[2], qdot)
    return p, np.r_[q[:2] + DT * qdot[:2], p[3:]]


def _tf_bound(robot, ctrl, ks, rp, q, prev):
    """``max(1e-9, eps cond(H1_FF))``: H1_FF the tracking stage's Hessian on the coordinates free at
    its solution (tests/test_kernel_priority.py's ``_reference_steps``)."""
    law = ctrl.law
    x4 = wdcmm_velocity(ks.J, ks.xi, rp, nu=law.nu, eta=law.eta, Lambda=law.Lambda)
    lb, ub, _ = law.box(q, prev)
    prob = tracking_stage(ks.J, x4, lb, ub, law._damper_row(ks))
    d = np.asarray(make_backend("daqp", robot.n_q, settings={"primal_tol": 1e-12}).solve(prob).x)
    free = (d > prob.lb + 1e-12) & (d < prob.ub - 1e-12)
    return max(1e-9, EPS * float(np.linalg.cond(prob.H[np.ix_(free, free)])) if free.any() else 1e-9)


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


@pytest.mark.parametrize("kappa", [0.1, 0.0], ids=["tolerance_0.1", "strict"])
@pytest.mark.parametrize("scheme", SCHEMES)
def test_tracking_first_steps_are_the_numpy_steps(robot, kin, scheme, kappa):
    """step_to and step along the circle: the same velocity (per-step bound of :func:`_tf_bound`),
    status, certificate facts and damper w_arm(0); every step taken in C, the limits binding."""
    fast, slow = _pair(robot, "tracking_first", SCHEMES[scheme], tracking_tolerance=kappa)
    p = TASK.initial_p(robot.n_arm)
    q = np.r_[0.0, 0.0, p[3:]]
    ref = TASK.reference(kin.evaluate(p).position)
    statuses = set()
    for k in range(int(TASK.duration / DT)):
        r_d, v_d = ref(k * DT)
        prev = fast.qdot_prev
        ks = kin.evaluate(p)
        rp = v_d + 20.0 * (r_d - ks.position)
        a = fast.step_to(p, q, r_d, v_d) if k % 2 else fast.step(p, q, rp)
        slow.qdot_prev = prev
        b = slow.step(p, q, rp)
        assert a.info["compiled"] == 1.0 and a.certified and b.certified, k
        assert _rel(a.qdot, b.qdot) <= _tf_bound(robot, slow, ks, rp, q, prev), k
        for key in ("solver_status", "cert_ok", "fallback_used", "box_relaxed"):
            assert a.info[key] == b.info[key], (k, key)
        assert a.info["bound_violation"] <= 1e-9 and a.info["cert_stationarity"] <= slow.law.stationarity_tol
        assert abs(a.info["tracking_loss"] - b.info["tracking_loss"]) <= 1e-8, k
        assert set(b.info) <= set(a.info) | {"solver_iterations"}
        statuses.add(a.info["solver_status"])
        p, q = _advance(kin, p, q, a.qdot)
    assert "optimal" in statuses  # the stages were solved, not only eq. (4) taken
    assert fast.law.damper.w_arm0 == slow.law.damper.w_arm0 == kin.evaluate(TASK.initial_p(robot.n_arm)).w_arm


@pytest.mark.parametrize("scheme", SCHEMES)
def test_time_scaled_steps_are_the_numpy_steps(robot, kin, scheme):
    """step_scaled along the circle's path, its progress integrated: the same velocity and progress
    rate within 1e-9 relative where the stages were solved, 1e-12 where x4(1) is feasible, or the
    progress stage's certified accuracy ``(stat_C + stat_Py + eps) / (MU_LP lambda_min(M))``
    where that is larger (tests/test_kernel_ts.py)."""
    fast, slow = _pair(robot, "time_scaled", SCHEMES[scheme])
    p = TASK.initial_p(robot.n_arm)
    q = np.r_[0.0, 0.0, p[3:]]
    ref = TASK.reference(kin.evaluate(p).position)
    tau, solved, sigmas = 0.0, 0, []
    for k in range(int(TASK.duration / DT)):
        r_d, tangent = ref.path(tau)
        ks = kin.evaluate(p)
        fb = 20.0 * (r_d - ks.position)
        prev = fast.qdot_prev
        a, sa = fast.step_scaled(p, q, tangent, fb)
        slow.qdot_prev = prev
        b, sb = slow.step_scaled(p, q, tangent, fb)
        assert a.info["compiled"] == 1.0 and a.certified and b.certified, k
        assert a.info["solver_status"] == b.info["solver_status"], k
        lam = float(np.linalg.eigvalsh(metric(ks.J, eta=slow.law.eta, Lambda=slow.law.Lambda))[0])
        stat = a.info["cert_stationarity"] + b.info["cert_stationarity"] + EPS
        done = b.info["solver_status"] != "closed form feasible"
        bound = max(1e-9, stat / (MU_LP * lam)) if done else 1e-12
        assert _rel(a.qdot, b.qdot) <= bound and abs(sa - sb) <= bound, k
        assert a.info["progress_rate"] == sa
        solved += done
        sigmas.append(sa)
        tau += sa * DT
        p, q = _advance(kin, p, q, a.qdot)
    assert solved > 0 and min(sigmas) < 1.0  # the limits bind: the path was slowed
    assert fast.law.damper.w_arm0 == slow.law.damper.w_arm0


def test_a_flagged_step_is_the_numpy_step(robot, kin):
    """A step the kernel does not settle (here an empty box: the previous wheel speed 10 rad/s,
    the acceleration bound 0.01 rad/s a step, the wheel box 4 rad/s) is the numpy law's, with its facts."""
    lim = [*LIMITS, w.AccelerationLimit(1.0)]
    kw = dict(solver="daqp", limits=lim, dt=DT, damper=w.ManipulabilityDamper(0.5, 1.0), fallback="clip")
    p = TASK.initial_p(robot.n_arm)
    q = np.r_[0.0, 0.0, p[3:]]
    prev = np.r_[10.0, 0.0, np.zeros(robot.n_arm)]
    r_d, v_d = TASK.reference(kin.evaluate(p).position)(0.0)
    tangent = v_d
    for objective in ("tracking_first", "time_scaled"):
        fast = w.Controller(robot, objective=objective, **kw)
        slow = w.Controller(robot, objective=objective, compiled=False, **kw)
        assert fast.path == "kernel"
        fast.qdot_prev = slow.qdot_prev = prev
        if objective == "tracking_first":
            a, b = fast.step_to(p, q, r_d, v_d), slow.step_to(p, q, r_d, v_d)
        else:
            fb = 20.0 * (r_d - kin.evaluate(p).position)
            a, b = fast.step_scaled(p, q, tangent, fb)[0], slow.step_scaled(p, q, tangent, fb)[0]
        assert "compiled" not in a.info and a.info["solver_status"] == b.info["solver_status"]
        assert np.array_equal(a.qdot, b.qdot) and a.certified == b.certified


@pytest.mark.parametrize("objective", ["tracking_first", "time_scaled"])
def test_reset_takes_a_new_w_arm0(robot, kin, objective):
    """reset() forgets w_arm(0): the next step takes it at its own state, as a new numpy controller's
    first step; without reset() the first state's is kept."""
    fast, _ = _pair(robot, objective, 0.01)
    p0 = TASK.initial_p(robot.n_arm)
    p1 = p0 + np.r_[0.0, 0.0, 0.0, np.full(robot.n_arm, 0.2)]
    fb, tan = np.array([0.05, -0.02, 0.01]), np.array([0.1, 0.0, 0.0])

    def go(c, p):
        q = np.r_[0.0, 0.0, p[3:]]
        return c.step(p, q, tan + fb) if objective == "tracking_first" else c.step_scaled(p, q, tan, fb)[0]

    go(fast, p0)
    go(fast, p1)
    assert fast.law.damper.w_arm0 == kin.evaluate(p0).w_arm
    fast.reset()
    assert fast.qdot_prev is None and fast.law.damper.w_arm0 is None
    a = go(fast, p1)
    _, fresh = _pair(robot, objective, 0.01)
    b = go(fresh, p1)
    assert fast.law.damper.w_arm0 == fresh.law.damper.w_arm0 == kin.evaluate(p1).w_arm != kin.evaluate(p0).w_arm
    assert a.info["compiled"] == 1.0 and _rel(a.qdot, b.qdot) <= 1e-9


@pytest.mark.parametrize("objective", ["tracking_first", "time_scaled"])
def test_a_nonzero_kernel_return_is_the_numpy_step(robot, kin, objective):
    """A kernel call that returns nonzero (DAQP's status other than optimal in a stage; simulated
    here, the call's outputs left as they are) is not used: the numpy law takes that step."""
    fast, _ = _pair(robot, objective, 0.01)
    slow = w.Controller(robot, fast.parameters, solver="daqp", objective=objective, limits=LIMITS,
                        damper=w.ManipulabilityDamper(0.5, 1.0), compiled=False)  # fast's own numpy law
    p = TASK.initial_p(robot.n_arm)
    q = np.r_[0.0, 0.0, p[3:]]
    tan, fb = np.array([0.3, 0.1, 0.0]), np.array([0.02, 0.0, -0.01])
    if objective == "tracking_first":  # the buffer call (the direct call returns None itself), its return simulated
        fast._engine._fast = None
        fast._engine.last_return = lambda: 1
    else:
        fast._engine._ret = lambda: 1
    if objective == "tracking_first":
        a, b = fast.step(p, q, tan + fb), slow.step(p, q, tan + fb)
    else:
        a, b = fast.step_scaled(p, q, tan, fb)[0], slow.step_scaled(p, q, tan, fb)[0]
    assert "compiled" not in a.info and a.info["solver_status"] == b.info["solver_status"]
    assert np.array_equal(a.qdot, b.qdot) and a.certified == b.certified
