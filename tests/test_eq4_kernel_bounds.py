"""The compiled step's eq. (4) certificate (wdcmm_qp.kernels.eq4_kernel: upper bounds from a
Cholesky factorization) never vouches for a step the numpy certificate (check_eq4, an SVD of A_F,
extended precision) does not certify, over near-axle-line, far and arm-singular states under four
boxes (none, the README's, a tight one, one joint pinned), eta in {0, 1e-6, 1e-2, 1}: 30 states a
value of eta in the default suite (480 steps), 105 in the slow test (420 states, 1680 steps); and
it still settles most ordinary steps in C."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_eq4_certificate import LAMBDA, axle_state

import wdcmm_qp as w
from wdcmm_qp.qp.eq4_certificate import check_eq4, measures, sides

#: (VelocityLimit kwargs or None, name): no box, the README's box, a tight box (most coordinates at
#: a bound), a box with one joint all but fixed (|thetadot_3| <= 1e-9 rad/s).
BOXES = ((None, "none"), ({"wheel": 4.0, "joint": 0.3}, "box"), ({"wheel": 1.0, "joint": 0.03}, "tight"),
         ({"wheel": 4.0, "joint": [0.3, 0.3, 1e-9, 0.3, 0.3, 0.3]}, "pinned"))


def _states(kin: w.Kinematics, rng: np.random.Generator, n: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """n states: a third within 1e-3 m of the wheel-axle line, a third 1e-2 to 0.5 m from it, a third
    with arm joints at a singular angle (0 or pi: a rank-deficient arm Jacobian or nearly)."""
    out = []
    for k in range(n):
        kind = ("near", "far", "singular")[k % 3]
        if kind == "near":
            p = axle_state(kin, rng, 0.0 if k % 9 == 0 else float(10 ** rng.uniform(-12, -3)))
        elif kind == "far":
            p = axle_state(kin, rng, float(10 ** rng.uniform(-2, math.log10(0.5))))
        else:
            p = np.r_[rng.uniform(-1, 1, 2), rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi, 6)]
            for j in rng.choice(np.arange(1, 6), size=2, replace=False):
                p[3 + j] = rng.choice([0.0, math.pi]) + float(rng.choice([0.0, 1e-9, 1e-6]))
        out.append((kind, p, rng.normal(size=3) * 0.3))
    return out


def _box(limits: dict | None, nq: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    if limits is None:
        return None, None
    joint = np.broadcast_to(np.asarray(limits["joint"], float), (nq - 2,))
    ub = np.r_[limits["wheel"], limits["wheel"], joint]
    return -ub, ub


def _check(robot: w.Robot, kin: w.Kinematics, eta: float, n_states: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    states = _states(kin, rng, n_states)
    vouched = {"far": 0, "far_certified": 0}
    n = 0
    for limits, name in BOXES:
        ctrl = w.Controller(robot, w.Parameters(eta=eta), solver="daqp", fallback="zero",
                            limits=[] if limits is None else [w.VelocityLimit(**limits)])
        assert ctrl.path == "kernel"
        lb, ub = _box(limits, robot.n_q)
        for kind, p, rp in states:
            st = ctrl.step(p, np.r_[0.0, 0.0, p[3:]], rp)
            ctrl.reset()
            n += 1
            ks = kin.evaluate(p)
            cert = check_eq4(ks.J, ks.xi, rp, st.qdot, nu=6.0, eta=eta, Lambda=LAMBDA, lb=lb, ub=ub)
            in_c = st.info.get("compiled", 0.0) == 1.0
            if in_c:  # the kernel vouched: numpy must certify the same vector
                assert st.certified and cert.certified, (name, kind, eta, cert, st.info)
                # its reported measures are upper bounds of numpy's: the sensitivity, the forward
                # error with its rounding bound
                mz = measures(ks.J, ks.xi, rp, st.qdot, sides(st.qdot, lb, ub), nu=6.0, eta=eta, Lambda=LAMBDA)
                assert st.info["cert_sensitivity"] >= mz.sensitivity, (name, kind, eta, mz, st.info)
                assert st.info["cert_eq4_error"] >= mz.error + mz.noise, (name, kind, eta, mz, st.info)
            if kind == "far" and name in ("none", "box"):
                vouched["far"] += int(in_c)
                vouched["far_certified"] += int(cert.certified)
    assert n == 4 * n_states
    # ordinary steps (far from the axle line, no or the README's box) are still settled in C where
    # numpy certifies them (for eta = 1e-6, cond(A_F) ~ 1e6-1e7 is at the limit of what the kernel settles)
    if eta != 1e-6:
        assert vouched["far"] >= 0.9 * vouched["far_certified"] > 0, vouched


@pytest.mark.parametrize("eta", (0.0, 1e-6, 1e-2, 1.0))
def test_compiled_never_vouches_where_numpy_does_not(robot, kin, eta):
    _check(robot, kin, eta, 30, int(eta * 1e6) + 77)


@pytest.mark.slow
@pytest.mark.parametrize("eta", (0.0, 1e-6, 1e-2, 1.0))
def test_compiled_never_vouches_where_numpy_does_not_many(robot, kin, eta):
    _check(robot, kin, eta, 105, int(eta * 1e6) + 1077)
