"""Fuzz: random states (typical, singular, extreme and non-finite) through the per-step API and the
law objects, and QP steps with a faulted solver. Each step must end in a typed error, or a finite
qdot [rad/s] inside the velocity limits (|phidot| <= 4, |thetadot| <= 0.3 rad/s) and, for a
time-scaled step, a progress rate sigma in [0, 1]. A non-finite or misshapen input must be refused;
a faulted solver's answer must never be taken as the step.

Fast profile in the default suite; ``-m fuzz`` runs the long one (tests/fuzz_support.py).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from fuzz_support import fail, profiles, require_finite, run_one
from hypothesis import strategies as st

import wdcmm_qp as w
from wdcmm_qp.qp.backends.base import Backend, QPSolution

pytestmark = pytest.mark.filterwarnings("ignore:CompiledQPStep is deprecated:DeprecationWarning")

ROBOT = w.load_robot("wmsdm")
N = ROBOT.n_arm
KIN = w.Kinematics(ROBOT)
WHEEL, JOINT, TOL = 4.0, 0.3, 1e-7
SINGULAR = [0.0, math.pi / 2, -math.pi / 2, math.pi]  # arm angles where the arm stretches or folds

typical = st.floats(-3, 3)
extreme = st.sampled_from([1e6, -1e6, 1e300, -1e300, 5e-324, 1e-300, 1.7e308])
nonfinite = st.sampled_from([math.nan, math.inf, -math.inf])


@st.composite
def vectors(draw: Any, n: int, *, finite_only: bool = False, extremes: bool = True) -> tuple[np.ndarray, str | None]:
    """An n-vector of typical, singular, extreme or non-finite entries (or of a wrong length), and
    why it is bad (non-finite, misshapen), or None."""
    kind = draw(st.sampled_from(["typical"] * 5 + ["singular"] * 2 + ["extreme"] + ([] if finite_only else
                                                                                    ["nonfinite", "shape"])))
    m = n + draw(st.sampled_from([-1, 1])) if kind == "shape" else n
    if kind == "singular":
        x = [draw(st.sampled_from(SINGULAR)) for _ in range(m)]
    else:
        x = [draw(typical) for _ in range(m)]
    if kind == "extreme" and extremes:
        x[draw(st.integers(0, m - 1))] = draw(extreme)
    if kind == "nonfinite":
        x[draw(st.integers(0, m - 1))] = draw(nonfinite)
    v = np.array(x, dtype=float)
    return v, ("non-finite entry" if kind == "nonfinite" else f"length {m}, not {n}" if kind == "shape" else None)


def _in_limits(target: str, qdot: Any) -> None:
    x = require_finite(target, "qdot", qdot)
    if np.max(np.abs(x[:2])) > WHEEL + TOL or np.max(np.abs(x[2:])) > JOINT + TOL:
        fail(target, "wrong_success", f"qdot {x} outside the velocity limits")


_CONTROLLERS: dict[str, w.Controller] = {}


def controller(kind: str) -> w.Controller:
    if kind not in _CONTROLLERS:
        vel = w.VelocityLimit(wheel=WHEEL, joint=JOINT)
        opts: dict[str, Any] = {
            "weighted": dict(limits=[vel]),
            "tracking_first": dict(objective="tracking_first", dt=0.01, limits=[vel, w.AccelerationLimit(2.0)],
                                   damper=w.ManipulabilityDamper(floor=0.5, gain=1.0)),
            "time_scaled": dict(objective="time_scaled", limits=[vel]),
        }[kind]
        _CONTROLLERS[kind] = w.Controller(ROBOT, w.Parameters(nu=6.0, eta=0.01), solver="daqp", **opts)
    return _CONTROLLERS[kind]


@profiles(fast=80, long=4000)
def test_random_states_through_the_controller(data: Any) -> None:
    """Controller.step / step_scaled at a random state, one or two steps in a row."""
    kind = data.draw(st.sampled_from(["weighted", "tracking_first", "time_scaled"]))
    ctrl = controller(kind)
    ctrl.reset()
    for _ in range(data.draw(st.integers(1, 2))):
        (p, bp), (q, bq), (r, br) = (data.draw(vectors(3 + N)), data.draw(vectors(2 + N)), data.draw(vectors(3)))
        bad = bp or bq or br
        if kind == "time_scaled":
            (fb, bf) = data.draw(vectors(3))
            bad = bad or bf

            def check(out: Any) -> None:
                step, sigma = out
                _in_limits("controller states", step.qdot)
                if not (0.0 <= sigma <= 1.0):
                    fail("controller states", "wrong_success", f"sigma = {sigma}")

            run_one("controller states", lambda p=p, q=q, r=r, fb=fb: ctrl.step_scaled(p, q, r, fb), check, bad=bad)
        else:
            run_one("controller states", lambda p=p, q=q, r=r: ctrl.step(p, q, r),
                    lambda s: _in_limits("controller states", s.qdot), bad=bad)


test_controller_states_fast, test_controller_states_long = test_random_states_through_the_controller
del test_random_states_through_the_controller

_LAWS: dict[str, Any] = {}


def law(name: str) -> Any:
    if name not in _LAWS:
        _LAWS[name] = w.make_law(w.load_formulation(name), ROBOT.n_q, robot=ROBOT)
        if hasattr(_LAWS[name], "bind"):
            _LAWS[name].bind(dt=0.01)
    return _LAWS[name]


@profiles(fast=80, long=3000)
def test_random_states_through_the_law_objects(data: Any) -> None:
    """A law object at the kinematic state of a random p (Kinematics.evaluate refuses a non-finite or
    misshapen p). Law objects take r' of the right shape (the Controller checks shapes); closed-form
    law objects do not check r' (the simulator and the Controller do): they get finite commands up
    to ~3e3 m/s; the box laws (clipped, QP) get anything, and must refuse what is not finite."""
    name = data.draw(st.sampled_from(["mvn", "gradient_projection", "wdcmm", "wdcmm_clipped", "wdcmm_qp_limits"]))
    boxed = name in ("wdcmm_clipped", "wdcmm_qp_limits")
    p, bp = data.draw(vectors(3 + N, extremes=boxed))  # Kinematics.evaluate checks the state
    r, br = data.draw(vectors(3, finite_only=not boxed, extremes=boxed).filter(lambda v: v[0].shape == (3,)))
    if not boxed:
        r = r * data.draw(st.sampled_from([1.0, 1e2, 1e3]))  # up to ~3e3 m/s
    q = np.r_[0.0, 0.0, p[3:]] if p.size == 3 + N else np.zeros(2 + N)
    bad = bp or br

    def step() -> np.ndarray:
        return law(name)(KIN.evaluate(p), r, q=q, qdot_prev=None)

    run_one("law objects", step, (lambda x: _in_limits("law objects", x)) if boxed else
            (lambda x: require_finite("law objects", "qdot", x)), bad=bad if boxed else bp)


test_law_objects_fast, test_law_objects_long = test_random_states_through_the_law_objects
del test_random_states_through_the_law_objects

_STEPS: dict[str, Any] = {}


@profiles(fast=60, long=3000)
def test_random_states_through_the_compiled_qp_step(data: Any) -> None:
    """The one-call compiled QP step (generated C: kinematics, QP, DAQP, certificate) at a random
    state, reference and previous velocity (velocity and acceleration limits): a typed error, or a
    finite qdot inside the velocity limits; what is not finite or misshapen must be refused."""
    from wdcmm_qp.kernels import CompiledQPStep

    if "accel" not in _STEPS:
        _STEPS["accel"] = CompiledQPStep(ROBOT, "wdcmm_qp_accel", dt=0.01)
    p, bp = data.draw(vectors(3 + N))
    r_d, br = data.draw(vectors(3))
    v_d, bv = data.draw(vectors(3))
    prev, bq = data.draw(vectors(2 + N)) if data.draw(st.booleans()) else (None, None)

    def step() -> np.ndarray:
        return _STEPS["accel"].step(p, r_d, v_d, prev)

    run_one("compiled QP step", step, lambda x: _in_limits("compiled QP step", x), bad=bp or br or bv or bq)


test_compiled_qp_step_fast, test_compiled_qp_step_long = test_random_states_through_the_compiled_qp_step
del test_random_states_through_the_compiled_qp_step

FAULTS = ("correct", "nan", "inf", "outside_bounds", "random", "reports_failure", "raises", "success_without_x",
          "perturbed")


class FaultBackend(Backend):
    """Answers each solve with the chosen fault (``correct``: the true solution, from daqp)."""

    name = "fault"
    exact = True

    def __init__(self, n: int, fault: str, seed: int) -> None:
        super().__init__(n)
        self.fault = fault
        self.rng = np.random.default_rng(seed)
        self.true = w.qp.backends.make_backend("daqp", n)

    def _solve(self, problem: Any) -> QPSolution:
        good = self.true.solve(problem)
        x = None if good.x is None else np.asarray(good.x, dtype=float)
        f = self.fault
        if f == "correct" or x is None:
            return good
        if f == "raises":
            raise RuntimeError("solver crashed")
        if f == "reports_failure":
            return QPSolution(x, False, "max_iter")
        if f == "success_without_x":
            return QPSolution(None, True, "solved")
        y = {"nan": np.full(self.n, np.nan), "inf": np.full(self.n, np.inf), "wrong_shape": x[:-1],
             "outside_bounds": x + 10.0, "random": self.rng.normal(0, 3, self.n),
             "perturbed": x + self.rng.normal(0, 1e-3, self.n)}[f]
        return QPSolution(y, True, "solved")


@profiles(fast=60, long=2000)
def test_faulted_solvers(data: Any) -> None:
    """A QP step whose solver answers wrongly: under policy ``raise`` a SolverError, under ``clip`` /
    ``zero`` the fallback; in every case never the faulted answer, and inside the limits."""
    fault = data.draw(st.sampled_from(FAULTS))
    policy = data.draw(st.sampled_from(["raise", "clip", "zero"]))
    form = w.load_formulation("wdcmm_qp_limits")
    qlaw = w.make_law(form, ROBOT.n_q, robot=ROBOT, fallback=policy)
    qlaw.backend = FaultBackend(qlaw.backend.n, fault, data.draw(st.integers(0, 2**31)))
    p, _ = data.draw(vectors(3 + N, finite_only=True, extremes=False))
    r = data.draw(st.lists(st.floats(-2, 2), min_size=3, max_size=3)).copy()
    ks = KIN.evaluate(p)
    q = np.r_[0.0, 0.0, p[3:]]
    ref = w.make_law(form, ROBOT.n_q, robot=ROBOT)(ks, np.array(r), q=q, qdot_prev=None)

    def check(x: np.ndarray) -> None:
        _in_limits("faulted solvers", x)
        used = qlaw.last_info.get("fallback_used") == 1.0
        if fault == "correct" and (used or np.max(np.abs(x - ref)) > 1e-9):
            fail("faulted solvers", "wrong_success", f"correct solver not taken: {x} vs {ref}")
        if fault not in ("correct", "perturbed") and not used:
            fail("faulted solvers", "wrong_success", f"fault {fault!r} taken as the step: {x}")
        if fault == "perturbed" and not used and np.max(np.abs(x - ref)) > 1e-6:
            fail("faulted solvers", "wrong_success", f"a perturbed answer passed the certificate: {x} vs {ref}")
        if used and policy == "zero" and np.any(x != 0.0):
            fail("faulted solvers", "wrong_success", f"fallback zero gave {x}")

    faulty = fault not in ("correct", "perturbed") and policy == "raise"
    run_one("faulted solvers", lambda: qlaw(ks, np.array(r), q=q, qdot_prev=None), check,
            bad=f"the solver answered {fault!r} and the policy is raise" if faulty else None)


test_faulted_solvers_fast, test_faulted_solvers_long = test_faulted_solvers
del test_faulted_solvers


@pytest.mark.xfail(strict=True, raises=ValueError,
                   reason="known gap: the backend layer does not check the shape of a solver's x (a ValueError, "
                          "not a failed solve); no shipped backend returns a wrong shape")
def test_a_solver_answer_of_the_wrong_shape_is_a_failed_solve() -> None:
    qlaw = w.make_law(w.load_formulation("wdcmm_qp_limits"), ROBOT.n_q, robot=ROBOT)
    qlaw.backend = FaultBackend(qlaw.backend.n, "wrong_shape", 0)
    p = np.r_[0.0, 0.0, 0.0, 0.3, -0.4, 0.5, 0.1, 0.6, -0.2]
    with pytest.raises(w.SolverError):
        qlaw(KIN.evaluate(p), np.array([0.1, 0.0, 0.0]), q=np.r_[0.0, 0.0, p[3:]], qdot_prev=None)
