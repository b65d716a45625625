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
EPS = float(np.finfo(float).eps)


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
    run = simulate(robot, name, task, kinematics=kin, compiled=False)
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
    b = simulate(robot, name, task, kinematics=kin, compiled=False)
    assert np.array_equal(a.t, b.t) and set(a.extra) == set(b.extra) and a.events == b.events
    for k in ARRAYS:
        assert float(np.max(np.abs(getattr(a, k) - getattr(b, k)))) <= 1e-10, k
    assert a.params["law"]["kernel"]["compiled"]


# --- the lean step (kernels/qp_step.py) against the generic law's pieces ---------------------

def _cert_fields(c):
    return (c.primal, c.stationarity, c.eq4_distance, c.ok, c.reason, c.row_violation)


def _same_cert(a, b):
    fa, fb = _cert_fields(a), _cert_fields(b)
    assert fa[3:] == fb[3:] and fa[:2] == fb[:2], (fa, fb)
    assert (math.isnan(fa[2]) and math.isnan(fb[2])) or fa[2] == fb[2], (fa, fb)


@pytest.mark.parametrize("name", ["wdcmm_qp_joint_limits", "wdcmm_qp_accel", "scheme1_qp_accel"])
def test_fast_box_is_the_limit_set_box(robot, name):
    from wdcmm_qp.kernels.qp_step import FastBox
    from wdcmm_qp.qp.limits import parse_limits

    form = load_formulation(name)
    limits = parse_limits(form.tables.get("limits"), robot.n_arm, robot=robot)
    rng = np.random.default_rng(7)
    box = FastBox(limits, 0.01)
    for k in range(300):
        q = np.r_[rng.normal(size=2), rng.uniform(-4.0, 4.0, robot.n_arm)]
        prev = None if k % 7 == 0 else rng.normal(scale=0.5, size=robot.n_q)
        lb, ub = box(q, prev)
        rl, ru = limits.box(q, prev, 0.01)
        assert np.array_equal(lb, rl) and np.array_equal(ub, ru)


def test_box_certificate_is_certify():
    """Same floats as the generic certificate on box problems: active sides, equalities, absent
    bounds, touching bounds, violations and non-stationary points (the compiled certificate: the
    same up to rounding in the stationarity)."""
    import daqp

    from wdcmm_qp.kernels.qp_step import CertificateKernel, box_certificate, inside_certificate
    from wdcmm_qp.qp.problem import QPProblem
    from wdcmm_qp.qp.step_certificate import certify

    rng = np.random.default_rng(11)
    n = 8
    compiled = CertificateKernel(n)
    failed = 0
    for k in range(400):
        B = rng.normal(size=(n, n)) * 10.0 ** rng.uniform(-3, 2)
        M = B @ B.T + 1e-3 * np.eye(n)
        x4 = rng.normal(scale=2.0, size=n)
        lo, hi = -rng.uniform(0.0, 1.0, n), rng.uniform(0.0, 1.0, n)
        kind = k % 5
        if kind == 1:  # shifted box: some sides active at the clipped point
            lo, hi = lo + rng.normal(size=n), hi + rng.normal(size=n)
            lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
        if kind == 2:
            lo[0] = hi[0] = 0.3  # an equality
            lo[1], hi[2] = -np.inf, np.inf  # absent sides
        d = np.clip(rng.normal(size=n), lo, hi)
        if k % 2 == 0:  # the optimum (DAQP), clipped into the box as the law does
            bl, bu = np.maximum(lo, -1e30), np.minimum(hi, 1e30)
            z, _, flag, _ = daqp.solve(M, np.zeros(n), np.zeros((0, n)), bu, bl, np.zeros(n, dtype=np.intc),
                                       primal_tol=1e-12)
            assert flag == 1
            d = np.clip(z, lo, hi)
        if kind == 3:
            d[3] = hi[3] + 1e-12 * (1 + abs(hi[3])) * rng.uniform(-1, 1)  # touching, either side
        if kind == 4:
            d[4] = hi[4] + 1e-6  # a violation
        prob = QPProblem(M, np.zeros(n), lo, hi)
        ref = certify(prob, d, x4=x4, stationarity_tol=1e-8)
        got = box_certificate(M, d, lo, hi, x4, stationarity_tol=1e-8)
        _same_cert(got, ref)
        # the compiled certificate: the same up to the summation order of M d and ||M||_inf
        c = compiled(M, d, lo, hi, x4, stationarity_tol=1e-8)
        assert (c.primal, c.ok, c.row_violation) == (ref.primal, ref.ok, ref.row_violation)
        # (stationarity is relative to ||M|| max(1, |x|): rounding in M d changes it by ~1e-16)
        assert abs(c.stationarity - ref.stationarity) <= 1e-14 + 1e-12 * ref.stationarity
        assert (math.isnan(c.eq4_distance) and math.isnan(ref.eq4_distance)) or c.eq4_distance == ref.eq4_distance
        assert c.reason.split(" ")[:2] == ref.reason.split(" ")[:2]
        failed += not ref.ok
        zero = np.zeros(n)
        if np.all(lo <= 0.0) and np.all(hi >= 0.0):
            _same_cert(inside_certificate(lo, hi), certify(prob, zero, x4=x4, stationarity_tol=1e-8))
    assert 40 < failed < 360  # both outcomes exercised


def test_lean_step_matches_generic_step(robot, kin):
    """The compiled law's lean step against the generic step (QPLaw._solve_step) on the same
    kernel data: same qdot and certificate, at states with and without active bounds, and the
    shared DAQP workspace alternating between the two entries."""
    form = load_formulation("wdcmm_qp_joint_limits")
    ck = CompiledKinematics(robot, form)
    law = CompiledQPLaw(form, robot.n_q, robot=robot)
    law.bind(dt=0.01)
    rng = np.random.default_rng(3)
    kinds = set()
    for k in range(200):
        p = np.r_[rng.normal(size=2), rng.uniform(-math.pi, math.pi, 1 + robot.n_arm)]
        q = np.r_[rng.normal(size=2), p[3:]]
        rp = rng.normal(scale=0.3 if k % 2 else 0.02, size=3)
        cs = ck.evaluate(p)
        if cs.degenerate:
            continue
        x = law(cs, rp, q=q, qdot_prev=None)
        lean = dict(law.last_info)
        x4 = cs.G @ rp + cs.n
        xg = law._generic(cs, rp, x4, q, None, 0.0)
        gen = law.last_info
        kinds.add(lean["solver_status"])
        assert np.max(np.abs(x - xg)) <= 1e-12 * max(1.0, np.max(np.abs(x4)))
        for key in ("bound_violation", "cert_ok", "cert_row_violation", "fallback_used"):
            assert lean[key] == gen[key], key
        assert (math.isnan(lean["cert_eq4_distance"]) == math.isnan(gen["cert_eq4_distance"]))
        assert lean["cert_stationarity"] <= law.stationarity_tol
        lb, ub = law.box(q, None)[:2]
        assert np.all(x >= lb - 1e-9) and np.all(x <= ub + 1e-9)
    assert kinds == {"inside_box", "optimal"}


def test_lean_step_refuses_bad_input_like_the_law(robot):
    form = load_formulation("wdcmm_qp_limits")
    ck = CompiledKinematics(robot, form)
    law = CompiledQPLaw(form, robot.n_q, robot=robot)
    law.bind(dt=0.01)
    cs = ck.evaluate(np.r_[0.0, 0.0, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9][:3 + robot.n_arm])
    q = np.zeros(robot.n_q)
    with pytest.raises(ConfigError) as ei:
        law(cs, np.array([np.nan, 0.0, 0.0]), q=q)
    assert ei.value.name == "r_prime"
    with pytest.raises(ConfigError) as ei:
        law(cs, np.zeros(3), q=np.full(robot.n_q, np.inf))
    assert ei.value.name == "q"
    with pytest.raises(ConfigError):
        law(cs, np.zeros(3), q=None)


@pytest.mark.parametrize("eta", [1e-6, 1e-5, 3e-4, 1e-2])
def test_floored_metric_is_the_numpy_metric(robot, kin, eta):
    """The metric the compiled QP step uses (the data's M; where its ``low`` test fires, the
    Jacobi-floored M of :func:`floored_metric_function`) against :func:`wdcmm_qp.qp.eq4.metric`,
    at random and nearly singular states (theta_3 or theta_5 within 1e-7 .. 1e-3 of 0)."""
    import casadi as ca

    from wdcmm_qp.kernels.closed_form import structure
    from wdcmm_qp.kernels.qp_data import floored_metric_function
    from wdcmm_qp.qp.eq4 import metric

    form = load_formulation("wdcmm_qp").with_params(eta=eta, nu=4.0)
    free, law_prm = structure(form, robot.n_q)
    ck = CompiledKinematics(robot, form)
    floor_fn = floored_metric_function(robot, free, "floor_test")
    prm = np.r_[law_prm, ETA_FLOOR]
    lam = form.Lambda_diag(robot.n_q)
    rng = np.random.default_rng(17)
    floored = 0
    for k in range(200):
        p = np.r_[rng.normal(size=2), rng.uniform(-math.pi, math.pi, 7)]
        if k % 2:
            p[3 + (2 if k % 4 == 1 else 4)] = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-7, -3)
        cs = ck.evaluate(p)
        ks = kin.evaluate(p)
        ref = metric(ks.J, eta=eta, Lambda=lam)
        raw = ck._out  # the data's last output: [..., dep, low]
        if raw[-2] != 0.0:  # undamped columns dependent: the numpy step (not this metric)
            continue
        M = cs.M if raw[-1] == 0.0 else np.array(ca.DM(floor_fn(ks.J, prm, cs.M)))
        ev = np.linalg.eigvalsh(0.5 * (ref + ref.T))
        floored += bool(np.isclose(ev[0], ETA_FLOOR**2 * max(1.0, ev[-1]), rtol=1e-6))
        assert np.linalg.norm(M - ref) <= 1e-12 * np.linalg.norm(ref), k
    assert floored >= 10  # the floor acts on many of these states (14 of 200 at eta = 1e-2)


def _exact_scheme1_metric(J: np.ndarray) -> np.ndarray:
    """The eta = 0 metric of :func:`wdcmm_qp.qp.eq4.metric` in 40-digit arithmetic (mpmath SVD):
    ``V diag(max(s, floor)^2) V^T + N_J``, every eigenvalue raised to ``floor^2 max(1, lambda_max)``."""
    import mpmath as mp

    with mp.workdps(40):
        _, S, V = mp.svd_r(mp.matrix(J.tolist()))
        s = [S[i] for i in range(J.shape[0])]
        F = mp.mpf(ETA_FLOOR)
        kept = [i for i in range(len(s)) if s[i] > mp.mpf("1e-15") * max(s)]
        c = F**2 * max([mp.mpf(1)] + [max(s[i], F) ** 2 for i in kept])
        M = mp.eye(J.shape[1]) * max(1, c)
        for i in kept:
            M += (max(max(s[i], F) ** 2, c) - max(1, c)) * (V[i, :].T * V[i, :])
        return np.array(M.tolist(), dtype=float)


def test_floored_metric_at_eta_zero_is_exact():
    """eta = 0 (Scheme 1): the spectrum floor in closed form, against the metric in 40-digit
    arithmetic, at Jacobians with sigma_max > 1 and sigma_min down to 1e-9 (below eta_floor: the
    floor acts) and at ordinary ones. The metric's directions of a tiny singular value are only
    defined to ``eps sigma_max / sigma_min`` (measured: the kernel within 0.13 of that bound,
    numpy's metric likewise about 1e-8 away at sigma_min = 1e-9)."""
    import casadi as ca

    from wdcmm_qp.kernels.qp_data import qp_data_expr

    nq = 8
    J, xi, prm = ca.SX.sym("J", 3, nq), ca.SX.sym("xi", nq), ca.SX.sym("prm", 3 + nq - 2)
    f = ca.Function("m0", [J, xi, prm], [qp_data_expr(J, xi, prm, (0, 1))[2]])
    rng = np.random.default_rng(4)
    floored, worst = 0, 0.0
    for _ in range(40):
        U = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        V = np.linalg.qr(rng.normal(size=(nq, 3)))[0]
        s = np.sort([10.0 ** rng.uniform(-1, 1.5), 10.0 ** rng.uniform(-2, 0), 10.0 ** rng.uniform(-9, -3)])[::-1]
        Jk = U @ np.diag(s) @ V.T
        ref = _exact_scheme1_metric(Jk)
        M = np.array(ca.DM(f(Jk, np.zeros(nq), np.r_[1.0, 0.0, np.ones(nq - 2), ETA_FLOOR])))
        floored += bool(np.linalg.eigvalsh(ref)[0] > ETA_FLOOR**2 * (1 + 1e-9))  # raised by max(1, lambda_max)
        bound = EPS * s[0] / s[-1]
        worst = max(worst, float(np.linalg.norm(M - ref) / np.linalg.norm(ref)) / max(bound, 1e-12))
    assert worst <= 1.0, worst
    assert floored >= 10
