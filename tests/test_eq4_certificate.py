"""The eq. (4) certificate (wdcmm_qp.qp.eq4_certificate) against eq. (4) in 60-digit arithmetic
(mpmath; the normal equations, well posed at that precision for every state used here), near the
wheel-axle line (end effector 0 to 1e-3 m from it: no certified answer may be more than 1e-6 from
eq. (4)) and away from it (>= 1e-2 m: every step of a hold-out set certified), through the
per-step Controller (numpy) and the compiled QP law, and through whole runs."""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.kernels.qp_law import CompiledKinematics, CompiledQPLaw
from wdcmm_qp.qp.eq4_certificate import ERROR_TOL, SENSITIVITY_TOL, check_eq4, measures, sides
from wdcmm_qp.resolution import wdcmm_velocity

LAMBDA = np.r_[0.0, 0.0, np.ones(6)]
NEAR = (0.0, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3)
FAR = (1e-2, 3e-2, 0.1, 0.3)
ETAS = (0.0, 1e-9, 1e-6, 1e-4, 1e-2, 1.0)


def axle_state(kin: w.Kinematics, rng: np.random.Generator, dist: float) -> np.ndarray:
    """A random p whose end effector lies ``dist`` [m] ahead of the wheel-axle line (theta_1 solved
    so that the arm's forward reach in the platform frame is ``dist - d``)."""
    d = kin.robot.platform.offset
    while True:
        th = rng.uniform(-math.pi, math.pi, 6)
        th[0] = 0.0
        f = kin.position(np.r_[0.0, 0.0, 0.0, th])
        rho = math.hypot(f[0], f[1])
        if rho > abs(dist - d) + 1e-2:
            th[0] = math.acos((dist - d) / rho) - math.atan2(f[1], f[0])
            return np.r_[rng.uniform(-1, 1, 2), rng.uniform(-math.pi, math.pi), th]


def axle_distance(kin: w.Kinematics, p: np.ndarray) -> float:
    """Horizontal distance [m] of the end effector from the line through the wheels."""
    h = np.array([math.cos(p[2]), math.sin(p[2])])
    return abs(float((kin.position(p)[:2] - (p[:2] - kin.robot.platform.offset * h)) @ h))


def mp_eq4(J: np.ndarray, xi: np.ndarray, r: np.ndarray, *, nu: float, eta: float) -> np.ndarray:
    """Eq. (4) at 60 digits: (J^T J + eta^2 Lambda^2)^{-1} J^T r (eta > 0), J^T (J J^T)^{-1} r (eta = 0),
    plus nu (I - J^T (J J^T)^{-1} J) xi."""
    with mp.workdps(60):
        Jm, rm, xim = mp.matrix(J.tolist()), mp.matrix(r.tolist()), mp.matrix(xi.tolist())
        JJt = Jm * Jm.T
        null = xim - Jm.T * mp.lu_solve(JJt, Jm * xim)
        if eta == 0.0:
            first = Jm.T * mp.lu_solve(JJt, rm)
        else:
            e2 = mp.mpf(eta) ** 2
            first = mp.lu_solve(Jm.T * Jm + mp.diag([e2 * float(v) ** 2 for v in LAMBDA]), Jm.T * rm)
        return np.array([float(v) for v in first + nu * null])


def _rel(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(x - ref) / np.linalg.norm(ref))


def _states(kin: w.Kinematics, dists: tuple[float, ...], per: int, seed: int
            ) -> list[tuple[float, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(d, axle_state(kin, rng, d), rng.normal(size=3) * 0.3) for d in dists for _ in range(per)]


def test_axle_states_are_where_they_say(kin):
    for d, p, _ in _states(kin, NEAR + FAR, 2, 1):
        assert abs(axle_distance(kin, p) - d) <= 1e-15 + 1e-9 * d


def _compiled(robot, eta: float) -> tuple[CompiledKinematics, CompiledQPLaw]:
    form = w.load_formulation("wdcmm_qp").with_params(eta=eta)
    return CompiledKinematics(robot, form), CompiledQPLaw(form, robot.n_q, robot=robot, fallback="zero")


@pytest.mark.parametrize("eta", ETAS)
def test_no_wrong_answer_is_certified(robot, kin, eta):
    """Near the axle line nothing certified is more than 1e-6 from eq. (4); away from it every
    step is certified; the numpy Controller and the compiled law classify alike."""
    ctrl = w.Controller(robot, w.Parameters(eta=eta), solver="daqp", fallback="zero", compiled=False)  # numpy
    ck, law = _compiled(robot, eta)
    counts = {"near": 0, "near_certified": 0}
    for d, p, rp in _states(kin, NEAR, 3, 10 + int(eta * 1e9) % 1000) + _states(kin, FAR, 3, 7):
        ks = kin.evaluate(p)
        ref = mp_eq4(ks.J, ks.xi, rp, nu=6.0, eta=eta)
        q = np.r_[0.0, 0.0, p[3:]]
        step = ctrl.step(p, q, rp)
        ctrl.reset()
        xc = law(ck.evaluate(p), rp, q=q)
        cert_c = law.last_info["cert_ok"] == 1.0
        for certified, x, path in ((step.certified, step.qdot, "numpy"), (cert_c, xc, "compiled")):
            if d >= 1e-2:
                assert certified, (path, d, eta, step.info)
                assert _rel(x, ref) <= ERROR_TOL, (path, d, eta)
            elif certified:
                assert _rel(x, ref) <= ERROR_TOL, (path, d, eta, _rel(x, ref))
        if d < 1e-2:
            counts["near"] += 1
            counts["near_certified"] += int(step.certified)
        # outside the band around the thresholds both paths give the same outcome
        s = step.info["cert_sensitivity"]
        if not (SENSITIVITY_TOL / 10 <= s <= SENSITIVITY_TOL * 10 or step.info["cert_eq4_error"] >= ERROR_TOL / 10):
            assert step.certified == cert_c, (d, eta, step.info, law.last_info)
    if eta > 0.0:
        assert counts["near_certified"] < counts["near"]  # the axle line is not certified for eta > 0


@pytest.mark.parametrize("eta", (0.0, 1e-6, 1e-2, 1.0))
def test_compiled_step_vouches_only_for_eq4(robot, kin, eta):
    """The compiled step (generated C, its eq. (4) certificate in the kernel) vouches for a step only
    where eq. (4) is met to 1e-6; where it hands back, the law's numpy certificate decides; every
    far state ends certified; a step the kernel vouches for the numpy certificate certifies too."""
    from wdcmm_qp.kernels.qp_control import CompiledQPStep

    cs = CompiledQPStep(robot, w.load_formulation("wdcmm_qp").with_params(eta=eta), dt=0.01)
    ctrl = w.Controller(robot, w.Parameters(eta=eta), solver="daqp", fallback="zero", compiled=False)  # numpy
    vouched = {"near": 0, "far": 0}
    for d, p, rp in _states(kin, NEAR, 2, 21) + _states(kin, FAR, 3, 22):
        ks = kin.evaluate(p)
        ref = mp_eq4(ks.J, ks.xi, rp, nu=6.0, eta=eta)
        st = ctrl.step(p, np.r_[0.0, 0.0, p[3:]], rp)
        ctrl.reset()
        try:
            x = cs.step(p, ks.position, rp)
        except w.SolverError:  # the formulation's policy "raise": a wrong answer refused
            assert d < 1e-2 and not st.certified
            continue
        last = cs.last
        certified = not last["fallback"] or cs.law.last_info["cert_ok"] == 1.0
        # the same verdict as the numpy Controller outside the band around the thresholds
        s_, e_ = st.info["cert_sensitivity"], st.info["cert_eq4_error"]
        if not (SENSITIVITY_TOL / 10 <= s_ <= SENSITIVITY_TOL * 10 or ERROR_TOL / 10 <= e_ <= ERROR_TOL * 10):
            assert certified == st.certified, (d, eta, last, st.info)
        if not last["fallback"]:
            vouched["far" if d >= 1e-2 else "near"] += 1
            assert last["sensitivity"] <= SENSITIVITY_TOL and last["eq4_error"] <= ERROR_TOL
            assert check_eq4(ks.J, ks.xi, rp, x, nu=6.0, eta=eta, Lambda=LAMBDA).certified, (d, eta)
        if certified:
            assert _rel(x, ref) <= ERROR_TOL, (d, eta, last)
        if d >= 1e-2:
            assert certified, (d, eta, last, cs.law.last_info)
    assert vouched["far"] > 0


def test_outcomes(kin):
    """A perturbed answer is wrong; the answer on the axle line is ill-conditioned; one far away certified."""
    rng = np.random.default_rng(3)
    p, rp = axle_state(kin, rng, 0.2), np.array([0.1, -0.2, 0.05])
    ks = kin.evaluate(p)
    x = wdcmm_velocity(ks.J, ks.xi, rp, nu=6.0, eta=0.01, Lambda=LAMBDA)
    assert check_eq4(ks.J, ks.xi, rp, x, nu=6.0, eta=0.01, Lambda=LAMBDA).outcome == "certified"
    bad = x * (1 + 1e-4 * rng.normal(size=8))
    out = check_eq4(ks.J, ks.xi, rp, bad, nu=6.0, eta=0.01, Lambda=LAMBDA)
    assert out.outcome == "wrong" and not out.certified and "eq. (4) residual" in out.reason
    assert out.error == pytest.approx(_rel(bad, mp_eq4(ks.J, ks.xi, rp, nu=6.0, eta=0.01)), rel=1e-3)
    ks0 = kin.evaluate(axle_state(kin, rng, 0.0))
    x0 = wdcmm_velocity(ks0.J, ks0.xi, rp, nu=6.0, eta=0.01, Lambda=LAMBDA)
    out0 = check_eq4(ks0.J, ks0.xi, rp, x0, nu=6.0, eta=0.01, Lambda=LAMBDA)
    assert out0.outcome == "ill-conditioned" and out0.sensitivity > SENSITIVITY_TOL and not out0.certified


def test_sensitivity_estimates_the_rounding_of_J(kin):
    """The first-order estimate against the change of eq. (4) (60 digits) under a relative rounding
    of every entry of J: never below a third of what a rounding does, at most 50x above it, from
    1e-6 m off the axle line (nearer, the second-order term (u cond(A))^2 dominates by design)."""
    rng = np.random.default_rng(4)
    u = 2.0**-53
    for d in (1e-6, 1e-3, 0.1):
        for eta in (1e-4, 1e-2, 1.0):
            p, rp = axle_state(kin, rng, d), rng.normal(size=3) * 0.3
            ks = kin.evaluate(p)
            ref = mp_eq4(ks.J, ks.xi, rp, nu=6.0, eta=eta)
            moved = max(_rel(mp_eq4(ks.J * (1 + u * rng.choice([-1.0, 1.0], size=ks.J.shape)), ks.xi, rp, nu=6.0,
                                    eta=eta), ref) for _ in range(3))
            est = measures(ks.J, ks.xi, rp, ref, sides(ref, None, None), nu=6.0, eta=eta, Lambda=LAMBDA).sensitivity
            assert moved / 3 <= est <= 50 * max(moved, 1e-16), (d, eta, moved, est)


def test_regularised_steps_measure_their_distance(robot, kin):
    """Near the axle line under a box the metric's floor changes some steps: they are marked
    regularised (not certified), and their distance is to the unfloored box optimum, which is
    checked here by its KKT conditions in 60 digits (free gradient ~ 0, multipliers outward)."""
    from wdcmm_qp.qp.eq4_certificate import system, unfloored_optimum

    ctrl = w.Controller(robot, w.Parameters(eta=1e-2), solver="daqp", limits=[w.VelocityLimit(wheel=4.0, joint=0.3)],
                        fallback="zero")
    rng = np.random.default_rng(8)
    lb, ub = np.r_[-4.0, -4.0, np.full(6, -0.3)], np.r_[4.0, 4.0, np.full(6, 0.3)]
    found = 0
    for _ in range(400):
        p = axle_state(kin, rng, float(10 ** rng.uniform(-2.7, -1.5)))
        rp = rng.normal(size=3) * 0.3
        st = ctrl.step(p, np.r_[0.0, 0.0, p[3:]], rp)
        ctrl.reset()
        if not st.info["cert_regularised"]:
            continue
        found += 1
        assert not st.certified
        ks = kin.evaluate(p)
        xh = unfloored_optimum(ks.J, ks.xi, rp, lb, ub, nu=6.0, eta=1e-2, Lambda=LAMBDA)
        assert st.info["cert_regularised_distance"] == pytest.approx(float(np.max(np.abs(st.qdot - xh))), rel=1e-9)
        assert st.info["cert_regularised_distance"] > ERROR_TOL * max(1.0, float(np.max(np.abs(xh))))
        A, b, *_ = system(ks.J, ks.xi, rp, nu=6.0, eta=1e-2, Lambda=LAMBDA)
        with mp.workdps(60):
            r = mp.matrix(b.tolist()) - mp.matrix(A.tolist()) * mp.matrix(xh.tolist())
            g = np.array([float(v) for v in mp.matrix(A.T.tolist()) * r])  # minus the gradient
        scale = float(np.linalg.norm(A, 2) * (np.linalg.norm(A, 2) * np.linalg.norm(xh) + np.linalg.norm(b)))
        free = (xh > lb + 1e-9) & (xh < ub - 1e-9)
        assert np.all(np.abs(g[free]) <= 1e-9 * scale)
        assert np.all(g[xh >= ub - 1e-9] >= -1e-9 * scale) and np.all(g[xh <= lb + 1e-9] <= 1e-9 * scale)
        if found == 3:
            break
    assert found == 3
