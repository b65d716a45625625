"""Shared fixtures and independent reference implementations for the core test suite.

The references here deliberately avoid our CasADi code:

* :class:`PinocchioReference` loads the arm URDF with Pinocchio, takes the end-effector frame's
  position f(theta) and its LOCAL_WORLD_ALIGNED linear Jacobian J_arm (base = C frame), and
  composes them with the differential-drive platform of docs/model.md by hand:
  ``g = [x_C, y_C, 0] + Rz(phi) f``, ``dg/dphi = Rz'(phi) f``,
  ``v = r/2 (phidot_l + phidot_r)``, ``omega = r/(2b) (phidot_r - phidot_l)``,
  C's velocity ``(v, d omega)`` in the platform frame.
* :func:`platform_map` is T(phi) with ``p' = T(phi) qdot`` written out from docs/model.md.
* :func:`derivative` is a 4th-order central finite-difference stencil.

All error metrics are norm based: ``rel_err(a, ref) = ||a - ref||_F / ||ref||_F``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from wdcmm_qp import CircleTask, Kinematics, Robot, load_robot, simulate

# ---------------------------------------------------------------------------------------------
# metrics and numerics


def rel_err(a: np.ndarray, ref: np.ndarray) -> float:
    """Norm-based relative error ||a - ref||_F / ||ref||_F (ref must not be zero)."""
    a, ref = np.asarray(a, dtype=float), np.asarray(ref, dtype=float)
    den = np.linalg.norm(ref)
    assert den > 0, "relative error against a zero reference is undefined"
    return float(np.linalg.norm(a - ref) / den)


#: step of the finite-difference stencil; with the 4th-order stencil below the truncation error is
#: O(h^4) ~ 1e-12 and the rounding error O(eps / h) ~ 1e-13, measured ~1e-10 relative on xi.
FD_STEP = 1e-3


def derivative(fun, x: np.ndarray, direction: np.ndarray, h: float = FD_STEP) -> np.ndarray:
    """d/de fun(x + e * direction) at e = 0, 4th-order central differences.

    (-f(x+2h) + 8 f(x+h) - 8 f(x-h) + f(x-2h)) / (12 h)
    """
    x = np.asarray(x, dtype=float)
    d = np.asarray(direction, dtype=float)
    f = lambda e: np.asarray(fun(x + e * d), dtype=float)  # noqa: E731
    return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)


def rz(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def drz(phi: float) -> np.ndarray:
    """d Rz(phi) / d phi."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 0.0]])


def platform_map(robot: Robot, phi: float) -> np.ndarray:
    """T(phi), (3+n) x (2+n), with p' = T(phi) qdot, written out from docs/model.md."""
    pl = robot.platform
    r, b, d = pl.wheel_radius, pl.half_axle, pl.offset
    n = robot.n_arm
    # (v, omega) = W @ (phidot_l, phidot_r)
    W = np.array([[r / 2, r / 2], [-r / (2 * b), r / (2 * b)]])
    # (xdot_C, ydot_C) = Rz2(phi) @ (v, d omega);  phidot = omega
    c, s = math.cos(phi), math.sin(phi)
    vel_C = np.array([[c, -s], [s, c]]) @ np.array([[1.0, 0.0], [0.0, d]]) @ W
    T = np.zeros((3 + n, 2 + n))
    T[0:2, 0:2] = vel_C
    T[2, 0:2] = W[1]
    T[3:, 2:] = np.eye(n)
    return T


def wheel_factor(robot: Robot) -> float:
    """r / (2 b): d(.)/dphi_r = +r/(2b) d(.)/dphi, d(.)/dphi_l = -r/(2b) d(.)/dphi."""
    return robot.platform.wheel_radius / (2 * robot.platform.half_axle)


# ---------------------------------------------------------------------------------------------
# Pinocchio reference


class PinocchioReference:
    """End-effector position and integrated Jacobian of a robot, from Pinocchio plus docs/model.md."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.model = pin.buildModelFromUrdf(str(robot.urdf_path))
        self.data = self.model.createData()
        assert self.model.existFrame(robot.ee_frame), robot.ee_frame
        self.fid = self.model.getFrameId(robot.ee_frame)
        # the URDF root is the mount point C, all arm joints are 1-dof revolute, in chain order
        assert self.model.nq == robot.n_arm == self.model.nv
        assert list(self.model.names)[1:] == [j.name for j in robot.arm_joints]

    def arm(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """f(theta) (3,) and J_arm (3, n), both in the base (C) frame."""
        th = np.asarray(theta, dtype=float)
        pin.framesForwardKinematics(self.model, self.data, th)
        f = self.data.oMf[self.fid].translation.copy()
        J6 = pin.computeFrameJacobian(self.model, self.data, th, self.fid, pin.LOCAL_WORLD_ALIGNED)
        return f, np.array(J6[:3, :])

    def position(self, p: np.ndarray) -> np.ndarray:
        """g(p) = [x_C, y_C, 0] + Rz(phi) f(theta)."""
        f, _ = self.arm(p[3:])
        return np.array([p[0], p[1], 0.0]) + rz(p[2]) @ f

    def jacobian(self, p: np.ndarray) -> np.ndarray:
        """The integrated 3 x (2+n) Jacobian: columns for phi_l, phi_r, theta_1..n."""
        robot = self.robot
        pl = robot.platform
        r, b, d = pl.wheel_radius, pl.half_axle, pl.offset
        phi = float(p[2])
        f, Ja = self.arm(p[3:])
        R, dR = rz(phi), drz(phi)
        # ee velocity = Rz (v, d omega, 0) + omega dRz f + Rz J_arm thetadot
        dv = {"l": r / 2, "r": r / 2}
        dom = {"l": -r / (2 * b), "r": r / (2 * b)}
        cols = [R @ np.array([dv[k], d * dom[k], 0.0]) + dom[k] * (dR @ f) for k in ("l", "r")]
        return np.column_stack([*cols, R @ Ja])

    def frame_positions(self, p: np.ndarray) -> list[np.ndarray]:
        """World positions of the child link of every chain joint (in chain order)."""
        self.arm(p[3:])
        R = rz(p[2])
        base = np.array([p[0], p[1], 0.0])
        return [base + R @ self.data.oMf[self.model.getFrameId(self._child(j.name))].translation
                for j in self.robot.chain]

    def _child(self, joint_name: str) -> str:
        import xml.etree.ElementTree as ET

        root = ET.parse(self.robot.urdf_path).getroot()
        for j in root.findall("joint"):
            if j.get("name") == joint_name:
                return str(j.find("child").get("link"))
        raise KeyError(joint_name)


# ---------------------------------------------------------------------------------------------
# configuration sampling


def sample_states(kin: Kinematics, count: int, seed: int, *, min_sigma: float = 0.05) -> list[np.ndarray]:
    """``count`` random states p = [x_C, y_C, phi, theta], seeded, with a non-singular arm.

    x_C, y_C uniform in [-3, 3] m, phi and theta uniform in [-pi, pi] rad; a draw is kept only if
    the smallest singular value of J_arm (3 x n) is at least ``min_sigma`` [m/rad], i.e. the arm
    (and therefore J) is well away from a singular configuration.
    """
    rng = np.random.default_rng(seed)
    n = kin.n
    out: list[np.ndarray] = []
    while len(out) < count:
        p = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi, 1 + n)]
        if np.linalg.svd(kin.arm_jacobian(p), compute_uv=False)[-1] >= min_sigma:
            out.append(p)
    return out


# ---------------------------------------------------------------------------------------------
# the checks run on every robot (test_kinematics.py: default arm, test_second_arm.py: iiwa7_like)


def measure_against_pinocchio(kin: Kinematics, ref: PinocchioReference, states) -> dict[str, float]:
    """Max over ``states`` of the norm-based relative error of our quantities vs the Pinocchio reference.

    Keys: position (g), J (3 x (2+n)), J_arm, w (vs numpy det(J J^T) of Pinocchio's J), w_arm
    (vs det(J_arm J_arm^T) of Pinocchio's J_arm), and the same through Kinematics.evaluate.
    """
    worst = dict.fromkeys(("position", "J", "J_arm", "w", "w_arm", "evaluate_position", "evaluate_J"), 0.0)
    for p in states:
        g_ref, J_ref = ref.position(p), ref.jacobian(p)
        _, Ja_ref = ref.arm(p[3:])
        ks = kin.evaluate(p)
        errs = {
            "position": rel_err(kin.position(p), g_ref),
            "J": rel_err(kin.jacobian(p), J_ref),
            "J_arm": rel_err(kin.arm_jacobian(p), Ja_ref),
            "w": rel_err(ks.w, np.linalg.det(J_ref @ J_ref.T)),
            "w_arm": rel_err(ks.w_arm, np.linalg.det(Ja_ref @ Ja_ref.T)),
            "evaluate_position": rel_err(ks.position, g_ref),
            "evaluate_J": rel_err(ks.J, J_ref),
        }
        for k, v in errs.items():
            worst[k] = max(worst[k], v)
    return worst


def measure_against_fd(kin: Kinematics, states, ref: PinocchioReference | None = None) -> dict[str, float]:
    """Max over ``states`` of the norm-based relative error of J and xi vs finite differences.

    * ``J``: column k is the derivative of g along p' = T(phi) e_k (so J qdot = d/dt g(p(t)) for
      qdot = e_k), T from :func:`platform_map`, g from ``kin.position``.
    * ``xi``: dw/dvartheta by finite differences of ``w = kin.evaluate(p).w`` along phi and each
      theta_i, mapped to the wheels by dw/dphi_l = -r/(2b) dw/dphi, dw/dphi_r = +r/(2b) dw/dphi.
    * with ``ref``: ``J_pin`` is the same FD of the Pinocchio position vs the Pinocchio-composed J
      (validates the reference itself), ``xi_pin`` the FD of det(J J^T) of the Pinocchio-composed J
      vs our xi (no CasADi on the reference side at all).
    """
    robot = kin.robot
    c = wheel_factor(robot)
    n_p = 3 + kin.n
    worst = {"J": 0.0, "xi": 0.0} | ({"J_pin": 0.0, "xi_pin": 0.0} if ref is not None else {})
    E = np.eye(n_p)

    def xi_by_fd(w_of, p):
        dw = np.array([derivative(w_of, p, E[i]) for i in range(2, n_p)])  # phi, theta_1..n
        return np.r_[-c * dw[0], c * dw[0], dw[1:]]

    def jacobian_by_fd(g_of, p):
        T = platform_map(robot, p[2])
        return np.column_stack([derivative(g_of, p, T[:, k]) for k in range(robot.n_q)])

    for p in states:
        ks = kin.evaluate(p)
        worst["J"] = max(worst["J"], rel_err(ks.J, jacobian_by_fd(kin.position, p)))
        worst["xi"] = max(worst["xi"], rel_err(ks.xi, xi_by_fd(lambda x: kin.evaluate(x).w, p)))
        if ref is not None:
            worst["J_pin"] = max(worst["J_pin"], rel_err(ref.jacobian(p), jacobian_by_fd(ref.position, p)))
            w_pin = lambda x: np.linalg.det(ref.jacobian(x) @ ref.jacobian(x).T)  # noqa: E731
            worst["xi_pin"] = max(worst["xi_pin"], rel_err(ks.xi, xi_by_fd(w_pin, p)))
    return worst


# ---------------------------------------------------------------------------------------------
# counting spies (to prove "raised before any work")


class SpyKinematics:
    """Wraps a Kinematics and counts evaluate() calls."""

    def __init__(self, kin: Kinematics) -> None:
        self._kin = kin
        self.robot = kin.robot
        self.n = kin.n
        self.calls = 0

    def evaluate(self, p):
        self.calls += 1
        return self._kin.evaluate(p)

    def __getattr__(self, name):
        return getattr(self._kin, name)


@dataclass
class SpyLaw:
    """A law that counts its calls and returns zero velocity."""

    n_q: int
    calls: int = 0

    def __post_init__(self) -> None:
        self.last_info: dict = {}

    def __call__(self, ks, r_prime, *, q=None, qdot_prev=None):
        self.calls += 1
        return np.zeros(self.n_q)


# ---------------------------------------------------------------------------------------------
# fixtures


@pytest.fixture(scope="session")
def tools() -> SimpleNamespace:
    """The helpers above, for the test modules (so that no test module imports conftest)."""
    return SimpleNamespace(rel_err=rel_err, derivative=derivative, rz=rz, drz=drz, platform_map=platform_map,
                           wheel_factor=wheel_factor, sample_states=sample_states, SpyKinematics=SpyKinematics,
                           SpyLaw=SpyLaw, PinocchioReference=PinocchioReference, FD_STEP=FD_STEP,
                           measure_against_pinocchio=measure_against_pinocchio,
                           measure_against_fd=measure_against_fd)


@pytest.fixture(scope="session")
def robot() -> Robot:
    return load_robot("wmsdm")


@pytest.fixture(scope="session")
def kin(robot) -> Kinematics:
    return Kinematics(robot)


@pytest.fixture(scope="session")
def pin_ref(robot) -> PinocchioReference:
    return PinocchioReference(robot)


@pytest.fixture(scope="session")
def iiwa() -> Robot:
    return load_robot("iiwa7_like")


@pytest.fixture(scope="session")
def iiwa_kin(iiwa) -> Kinematics:
    return Kinematics(iiwa)


@pytest.fixture(scope="session")
def iiwa_pin_ref(iiwa) -> PinocchioReference:
    return PinocchioReference(iiwa)


@pytest.fixture(scope="session")
def circle_scheme2(robot, kin):
    """The paper's circle (D = 30 s, dt = 0.01 s) under Scheme 2 (formulation "wdcmm"), ~2 s, run once."""
    task = CircleTask()
    return task, simulate(robot, "wdcmm", task, kinematics=kin)


def pytest_terminal_summary(terminalreporter, exitstatus, config):  # noqa: ARG001 - pytest's hook signature
    """The fuzz suite's outcome tally (tests/fuzz_support.py), when fuzz tests ran."""
    import sys

    fs = sys.modules.get("fuzz_support")
    if fs is None or not fs.TALLY:
        return
    doc = fs.report()
    terminalreporter.section("fuzz outcomes")
    totals = ", ".join(f"{k}: {v}" for k, v in doc["total"].items())
    terminalreporter.write_line(f"inputs tried: {doc['inputs']}; {totals}")
    for target, counts in doc["targets"].items():
        terminalreporter.write_line(f"  {target}: " + ", ".join(f"{k} {v}" for k, v in counts.items() if v))
    fs.write_report()


def pytest_sessionfinish(session, exitstatus):  # noqa: ARG001 - pytest's hook signature
    """Under pytest-xdist a worker hands its fuzz tally to the controller, which prints the sum."""
    import sys

    workeroutput = getattr(session.config, "workeroutput", None)
    fs = sys.modules.get("fuzz_support")
    if workeroutput is not None and fs is not None and fs.TALLY:
        workeroutput["fuzz_tally"] = {t: dict(c) for t, c in fs.TALLY.items()}


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):  # noqa: ARG001 - pytest-xdist's hook signature
    from collections import Counter

    tally = getattr(node, "workeroutput", {}).get("fuzz_tally")
    if tally:
        import fuzz_support

        for target, counts in tally.items():
            fuzz_support.TALLY.setdefault(target, Counter()).update(counts)
