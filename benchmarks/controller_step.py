"""``Controller.step_to`` (the README's per-step API) alone, and interleaved with pink's and mink's ``solve_ik``.

The problem: the paper's 30 s circle, the end-effector position tracked (r' = rdot_d +
lambda_p (r_d - g), lambda_p = 20 1/s), the 0.3 rad/s joint / 4 rad/s wheel box, dt = 0.01 s.

* ours: ``wdcmm_qp.Controller(robot, Parameters(nu=6, eta=0.01), solver="daqp",
  limits=[VelocityLimit(wheel=4.0, joint=0.3)])``, one ``step_to`` a control step (one compiled
  kernel call, made from C by :mod:`wdcmm_qp.direct_call`: kinematics, eq. (4) as a QP, DAQP,
  certificate); its state integrated outside the timed interval.
* pink (``pin-pink``) and mink (``mink``), both in the ``peers`` extra, on the same problem
  (:mod:`wdcmm_qp.bench.pink_peer`, :mod:`wdcmm_qp.bench.mink_peer`): the arm's URDF on a planar
  base at the platform's point C (pink: a Pinocchio planar root joint; mink: the URDF through
  MuJoCo's importer with inertials added, x / y slides and a yaw hinge); the differential drive's
  no-slip condition as an equality constraint (lateral velocity of C in the platform frame equals
  d * yaw rate, d the axle offset); the wheel speeds ``|(v -+ b omega) / r| <= 4`` and the joint
  speeds ``<= 0.3`` as a ``Limit`` (``G dq <= h``); a ``FrameTask`` on the end-effector (position
  cost 1, orientation 0) with gain lambda_p dt (the same feedback per step), a ``PostureTask`` of
  cost 1e-3 on the arm; ``solve_ik(..., solver="daqp")``. Timed: the kinematics update +
  ``solve_ik``. A peer that is not installed is skipped with a line that says so.

Printed: medians and p95 [us] over the steps, the ratios, the final position errors, each peer's
largest no-slip residual and box excess (its velocities mapped back to wheel speeds through
``Kinematics.platform_rates``, not the peer's own rows), CPU time, the load average. GC off while
timing.

Run: python benchmarks/controller_step.py [--steps N]
"""

from __future__ import annotations

import argparse
import gc
import os
import time
from typing import Any

import numpy as np

import wdcmm_qp as w
from wdcmm_qp.bench import peers as peers_mod
from wdcmm_qp.trajectories import CircleTrajectory

DT, LAM = 0.01, 20.0


def _q(ts: list[float]) -> str:
    a = np.asarray(ts) * 1e6
    return f"{np.median(a):.1f} / {np.percentile(a, 95):.1f}"


class Ours:
    def __init__(self, robot: w.Robot, task: CircleTrajectory) -> None:
        self.ctrl = w.Controller(robot, w.Parameters(nu=6.0, eta=0.01), solver="daqp",
                                 limits=[w.VelocityLimit(wheel=4.0, joint=0.3)])
        self.kin = self.ctrl.kinematics
        self.p = task.initial_p(robot.n_arm)
        self.ref = task.reference(w.Kinematics(robot).evaluate(self.p).position)
        self.q = np.r_[0.0, 0.0, self.p[3:]]

    def step(self, k: int) -> float:
        r_d, v_d = self.ref(k * DT)
        t0 = time.perf_counter()
        s = self.ctrl.step_to(self.p, self.q, r_d, v_d)
        t = time.perf_counter() - t0
        self.p = self.p + DT * self.kin.platform_rates(self.p[2], s.qdot)
        self.q = np.r_[self.q[:2] + DT * s.qdot[:2], self.p[3:]]
        return t


class Peer:
    """A peer's closed loop (:mod:`wdcmm_qp.bench.pink_peer` / :mod:`wdcmm_qp.bench.mink_peer`): one timed
    ``solve`` a step; its velocity kept for the no-slip / box check, its state integrated, untimed."""

    def __init__(self, loop: Any) -> None:
        self.loop = loop
        self.vel: list[tuple[float, np.ndarray]] = []
        self.cpu: list[float] = []

    def step(self, k: int) -> float:
        r_d, v_d = self.loop.ref(k * DT)
        c0, t0 = time.process_time(), time.perf_counter()
        self.loop.solve(r_d, v_d)
        t = time.perf_counter() - t0
        self.cpu.append(time.process_time() - c0)
        self.vel.append((self.loop.phi, self.loop.world_v()))
        self.loop.advance()
        return t


def make_pink(robot: w.Robot, task: CircleTrajectory) -> Peer:
    from wdcmm_qp.bench.pink_peer import PinkCircle

    return Peer(PinkCircle(robot, task, wheel=4.0, joint=0.3))


def make_mink(robot: w.Robot, task: CircleTrajectory) -> Peer:
    from wdcmm_qp.bench.mink_peer import MinkCircle

    return Peer(MinkCircle(robot, task, wheel=4.0, joint=0.3))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=3000, help="control steps (default 3000)")
    args = ap.parse_args()
    robot = w.load_robot()
    task = CircleTrajectory()
    print(f"load average {os.getloadavg()[0]:.2f} at start, {os.cpu_count()} cores")
    t0 = time.perf_counter()
    ours = Ours(robot, task)
    print(f"Controller built in {time.perf_counter() - t0:.2f} s (path: {ours.ctrl.path})")
    for k in range(50):  # warm up
        ours.step(k)
    ours = Ours(robot, task)
    gc.disable()
    c0 = time.process_time()
    alone = [ours.step(k) for k in range(args.steps)]
    cpu = (time.process_time() - c0) / args.steps
    gc.enable()
    print(f"Controller.step_to alone (target <= 12 us median): median / p95 {_q(alone)} us "
          f"(CPU of the whole loop {cpu * 1e6:.1f} us a step)")
    peers: dict[str, Peer] = {}
    for name, make in (("pink", make_pink), ("mink", make_mink)):
        try:
            warm = make(robot, task)
        except ImportError as exc:
            print(f"{name} is not installed (pip install 'wdcmm-qp[peers]'; {exc}): no {name} column")
            continue
        for k in range(50):
            warm.step(k)
        peers[name] = make(robot, task)
    if not peers:
        return
    ours = Ours(robot, task)
    mine: list[float] = []
    theirs: dict[str, list[float]] = {n: [] for n in peers}
    gc.disable()
    c0 = time.process_time()
    for k in range(args.steps):
        mine.append(ours.step(k))
        for name, peer in peers.items():
            theirs[name].append(peer.step(k))
    cpu_loop = (time.process_time() - c0) / args.steps
    gc.enable()
    t_end = args.steps * DT
    errs = [f"ours {np.linalg.norm(ours.kin.evaluate(ours.p).position - ours.ref(t_end)[0]):.2e} m"]
    errs += [f"{n} {np.linalg.norm(pe.loop.ee_position() - pe.loop.ref(t_end)[0]):.2e} m" for n, pe in peers.items()]
    print(f"position error at t = {t_end:g} s: " + ", ".join(errs))
    bound = np.r_[4.0, 4.0, np.full(robot.n_arm, 0.3)]
    for name, peer in peers.items():
        checks = [peers_mod.diff_drive_check(ours.kin, phi, v) for phi, v in peer.vel]
        slip = max(c[0] for c in checks)
        excess = max(0.0, *(float(np.max(np.abs(c[1]) - bound)) for c in checks))
        print(f"{name}: max no-slip residual {slip:.1e} m/s, max box excess {excess:.1e} rad/s "
              f"(checked through Kinematics.platform_rates); CPU median {np.median(peer.cpu) * 1e6:.1f} us a step")
    print(f"interleaved, {args.steps} steps each: Controller.step_to {_q(mine)} us, "
          + ", ".join(f"{n} solve_ik {_q(t)} us" for n, t in theirs.items())
          + f"; CPU of the whole loop {cpu_loop * 1e6:.1f} us a step (all controllers)")
    for name, t in theirs.items():
        print(f"{name} / ours = {np.median(t) / np.median(mine):.1f}x median, "
              f"{np.percentile(t, 95) / np.percentile(mine, 95):.1f}x p95 (target >= 10x)")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")

if __name__ == "__main__":
    main()
