"""Measurements behind docs/acceleration.md (the acceleration-level law), printed as tables.

Parts (``--only`` a comma-separated subset; default all):

* ``kin``: J-dot q-dot at 200 random states (seeded, non-singular arm, qdot uniform in [-2, 2] rad/s)
  against a 4th-order finite difference of ``J(p) qdot`` along ``p' = T(phi) qdot`` (our J, and a
  J composed from Pinocchio) and against Pinocchio's classical frame acceleration plus the
  platform's terms; max norm-relative error.
* ``law``: at 500 random states, the QP (A7) in deviation and textbook form (DAQP) against the
  closed form (A5), and (A5) against eq. (A4) from the normal equations at 40 digits (first 100).
* ``runs``: the paper's circle, acc_wdcmm vs acc_wdcmm_qp (deviation, textbook): max abs(q difference).
* ``gains``: acc_wdcmm on the circle at several (K_p, K_v, k_n).
* ``variants``: (A4) against the plain null-space damping ``N_J (k_n nu xi - k_n qdot)`` on the circle and V.
* ``reduction``: a 10 s circle, K_v = k_n, K_p = 20 k_n, dt = 0.005 s: max abs(q - q_velocity-level).

Usage: ``python benchmarks/acc_level.py [--only kin,law,runs,gains,variants,reduction]``
"""

from __future__ import annotations

import argparse
import math
import platform
import time

import numpy as np

import wdcmm_qp as w
from wdcmm_qp.acceleration import AccelerationKinematics, build_acceleration_qp, simulate_acceleration
from wdcmm_qp.acceleration.law import ClosedFormAccelerationLaw, wdcmm_acceleration
from wdcmm_qp.qp.backends import make_backend
from wdcmm_qp.resolution import damped_term, null_space_term
from wdcmm_qp.trajectories import CircleTrajectory, VTrajectory

LAMBDA = np.r_[0.0, 0.0, np.ones(6)]


def _rel(a: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(a - ref) / max(float(np.linalg.norm(ref)), 1e-300))


def _fd(fun, x, d, h=1e-3):
    return (-fun(x + 2 * h * d) + 8 * fun(x + h * d) - 8 * fun(x - h * d) + fun(x - 2 * h * d)) / (12 * h)


def _rz(phi: float, k: int) -> np.ndarray:
    """k-th derivative of Rz(phi) (k = 0, 1, 2), rows and columns x, y, z."""
    c, s = math.cos(phi), math.sin(phi)
    m = [np.array([[c, -s], [s, c]]), np.array([[-s, -c], [c, -s]]), np.array([[-c, s], [-s, -c]])][k]
    out = np.zeros((3, 3))
    out[:2, :2] = m
    if k == 0:
        out[2, 2] = 1.0
    return out


def part_kin() -> None:
    import pinocchio as pin

    robot = w.load_robot("wmsdm")
    kin = w.Kinematics(robot)
    ak = AccelerationKinematics(kin)
    model = pin.buildModelFromUrdf(str(robot.urdf_path))
    data = model.createData()
    fid = model.getFrameId(robot.ee_frame)
    pl = robot.platform
    r, b, d = pl.wheel_radius, pl.half_axle, pl.offset
    c = r / (2 * b)

    def T(phi):
        out = np.zeros((9, 8))
        cp, sp = math.cos(phi), math.sin(phi)
        out[0, :2] = [r / 2 * cp + d * c * sp, r / 2 * cp - d * c * sp]
        out[1, :2] = [r / 2 * sp - d * c * cp, r / 2 * sp + d * c * cp]
        out[2, :2] = [-c, c]
        out[3:, 2:] = np.eye(6)
        return out

    def arm(theta, thd=None):
        if thd is None:
            pin.framesForwardKinematics(model, data, theta)
        else:
            pin.forwardKinematics(model, data, theta, thd, np.zeros(6))
            pin.updateFramePlacements(model, data)
        J6 = pin.computeFrameJacobian(model, data, theta, fid, pin.LOCAL_WORLD_ALIGNED)
        return data.oMf[fid].translation.copy(), np.array(J6[:3])

    def pin_J(p):
        f, Ja = arm(p[3:])
        R, dR = _rz(p[2], 0), _rz(p[2], 1)
        cols = [R @ np.array([r / 2, d * dom, 0.0]) + dom * (dR @ f) for dom in (-c, c)]
        return np.column_stack([*cols, R @ Ja])

    rng = np.random.default_rng(20240614)
    worst = {"fd_casadi_J": 0.0, "fd_pinocchio_J": 0.0, "pinocchio_classical": 0.0}
    count = 0
    while count < 200:
        p = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi, 7)]
        if np.linalg.svd(kin.arm_jacobian(p), compute_uv=False)[-1] < 0.05:
            continue
        count += 1
        qd = rng.uniform(-2, 2, 8)
        got = ak.jdot_qdot(p, qd)
        pdot = T(p[2]) @ qd
        worst["fd_casadi_J"] = max(worst["fd_casadi_J"], _rel(got, _fd(lambda x, qd=qd: kin.jacobian(x) @ qd, p, pdot)))
        worst["fd_pinocchio_J"] = max(worst["fd_pinocchio_J"], _rel(got, _fd(lambda x, qd=qd: pin_J(x) @ qd, p, pdot)))
        v, om = r / 2 * (qd[0] + qd[1]), c * (qd[1] - qd[0])
        f, Ja = arm(p[3:], qd[2:])
        a_arm = np.asarray(pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear)
        sp, cp = math.sin(p[2]), math.cos(p[2])
        Cdd = np.array([-v * om * sp - d * om * om * cp, v * om * cp - d * om * om * sp, 0.0])
        ref = Cdd + om * om * _rz(p[2], 2) @ f + 2 * om * _rz(p[2], 1) @ Ja @ qd[2:] + _rz(p[2], 0) @ a_arm
        worst["pinocchio_classical"] = max(worst["pinocchio_classical"], _rel(got, ref))
    print("## J-dot q-dot, 200 states: max relative error")
    for k, v in worst.items():
        print(f"  {k:22s} {v:.2e}")


def part_law() -> None:
    import mpmath as mp

    kin = w.Kinematics(w.load_robot("wmsdm"))
    rng = np.random.default_rng(77)
    cases = []
    while len(cases) < 500:
        p = np.r_[rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 7)]
        ks = kin.evaluate(p)
        if np.linalg.svd(ks.J, compute_uv=False)[-1] > 1e-6:
            cases.append((ks, rng.uniform(-1, 1, 8), rng.normal(size=3)))
    print("## QP (A7) vs closed form (A5), 500 states; (A5) vs 40-digit (A4), 100 states: max relative error")
    print("  eta      deviation  textbook   mpmath")
    for eta in (0.0, 1e-8, 1e-4, 1e-2, 1.0):
        dev = make_backend("daqp", 8)
        tb = make_backend("daqp", 8)
        e_dev = e_tb = e_mp = 0.0
        for i, (ks, qd, a) in enumerate(cases):
            kw = {"nu": 6.0, "eta": eta, "Lambda": LAMBDA, "kn": 10.0}
            prob, y = build_acceleration_qp(ks.J, ks.xi, qd, a, **kw)
            e_dev = max(e_dev, _rel(y + dev.solve(prob).x, y) if np.any(y) else 0.0)
            prob_tb, _ = build_acceleration_qp(ks.J, ks.xi, qd, a, form="textbook", **kw)
            e_tb = max(e_tb, _rel(tb.solve(prob_tb).x, y))
            if i < 100:
                with mp.workdps(40):
                    Jm, xim, qm, am = (mp.matrix(v.tolist()) for v in (ks.J, ks.xi, qd, a))
                    Ji = mp.inverse(Jm * Jm.T)
                    null = xim - Jm.T * (Ji * (Jm * xim))
                    P = Jm.T * Ji if eta == 0 else mp.inverse(
                        Jm.T * Jm + mp.diag([mp.mpf(eta) ** 2 * float(v) ** 2 for v in LAMBDA])) * Jm.T
                    ref = np.array([float(v) for v in P * am + 10.0 * (P * (Jm * qm) + 6.0 * null - qm)])
                e_mp = max(e_mp, _rel(wdcmm_acceleration(ks.J, ks.xi, qd, a, **kw), ref))
        print(f"  {eta:<8g} {e_dev:.2e}   {e_tb:.2e}   {e_mp:.2e}")


def part_runs() -> None:
    t0 = time.perf_counter()
    cf = simulate_acceleration("wmsdm", "acc_wdcmm")
    t_cf = time.perf_counter() - t0
    print("## Circle (30 s, dt = 0.01 s): QP runs vs the closed-form run")
    for form in ("deviation", "textbook"):
        t0 = time.perf_counter()
        qp = simulate_acceleration("wmsdm", "acc_wdcmm_qp", qp_form=form)
        print(f"  {form:10s} max abs(q - q_cf) = {np.abs(qp.q - cf.q).max():.2e} rad  "
              f"(run {time.perf_counter() - t0:.1f} s, closed form {t_cf:.1f} s)")


def _with_gains(kp: float, kv: float, kn: float) -> w.Formulation:
    return w.load_formulation("acc_wdcmm").with_params(tables={"acceleration": {"kp": kp, "kv": kv, "kn": kn}})


def part_gains() -> None:
    print("## acc_wdcmm on the circle at other gains")
    print("  K_p    K_v   k_n   max err [m]  min w_arm/w_arm(0)  peak |thetaddot| [rad/s^2]")
    for kp, kv, kn in ((400, 40, 10), (400, 40, 40), (400, 40, 5), (100, 20, 10), (1600, 80, 10), (1600, 80, 40)):
        res = simulate_acceleration("wmsdm", _with_gains(kp, kv, kn))
        m = res.metrics
        print(f"  {kp:<6g} {kv:<5g} {kn:<5g} {m['max_position_error_m']:.3g}      "
              f"{m['min_w_arm'] / m['initial_w_arm']:.3g}               {np.abs(res.extra['qddot'][:, 2:]).max():.3g}")


class _PlainDamping(ClosedFormAccelerationLaw):
    """``P (a_d - J' q') + N_J (k_n nu xi - k_n q')``: null-space velocity damped towards zero."""

    def accelerate(self, ks, a_task, *, qdot, dt=None):
        return damped_term(ks.J, a_task, eta=self.eta, Lambda=self.Lambda) + self.gains.kn * null_space_term(
            ks.J, self.nu * ks.xi - qdot)


def part_variants() -> None:
    form = w.load_formulation("acc_wdcmm")
    print("## Self-motion damping: (A4) vs plain N_J (k_n nu xi - k_n qdot), eta = 0.01")
    print("  task    variant  max err [m]  max |thetadot| [rad/s]  min w_arm/w_arm(0)")
    for task in (CircleTrajectory(), VTrajectory()):
        for name, law in (("(A4)", None), ("plain", _PlainDamping(form, 8))):
            m = simulate_acceleration("wmsdm", form, task, law=law).metrics
            print(f"  {task.name:7s} {name:8s} {m['max_position_error_m']:.3g}     {m['max_abs_theta_dot_rad_s']:.3g}"
                  f"                   {m['min_w_arm'] / m['initial_w_arm']:.3g}")


def part_reduction() -> None:
    task = CircleTrajectory(duration=10.0)
    vel = w.simulate("wmsdm", "wdcmm", task, dt=0.005)
    print("## Reduction: K_v = k_n, K_p = lambda_p k_n (lambda_p = 20 1/s), 10 s circle, dt = 0.005 s")
    print("  k_n   max abs(q - q_vel) [rad]   max abs(qdot - qdot_vel), t > 1 s [rad/s]")
    for kn in (25.0, 50.0, 100.0, 200.0):
        res = simulate_acceleration("wmsdm", _with_gains(20.0 * kn, kn, kn), task, dt=0.005)
        late = vel.t > 1.0
        print(f"  {kn:<5g} {np.abs(res.q - vel.q).max():.3e}                  "
              f"{np.abs(res.qdot[late] - vel.qdot[late]).max():.3e}")


PARTS = {"kin": part_kin, "law": part_law, "runs": part_runs, "gains": part_gains, "variants": part_variants,
         "reduction": part_reduction}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=",".join(PARTS), help=f"comma-separated subset of {list(PARTS)}")
    args = ap.parse_args()
    print(f"# acc_level.py, wdcmm-qp {w.__version__}, {platform.platform()}, python {platform.python_version()}")
    for name in [s.strip() for s in args.only.split(",") if s.strip()]:
        t0 = time.perf_counter()
        PARTS[name]()
        print(f"  ({name}: {time.perf_counter() - t0:.1f} s)\n")


if __name__ == "__main__":
    main()
