"""``Controller.step_to`` (the README's per-step API) alone, and interleaved with pink's ``solve_ik``.

The problem: the paper's 30 s circle, the end-effector position tracked (r' = rdot_d +
lambda_p (r_d - g), lambda_p = 20 1/s), the 0.3 rad/s joint / 4 rad/s wheel box, dt = 0.01 s.

* ours: ``wdcmm_qp.Controller(robot, Parameters(nu=6, eta=0.01), solver="daqp",
  limits=[VelocityLimit(wheel=4.0, joint=0.3)])``, one ``step_to`` a control step (one compiled
  kernel call: kinematics, eq. (4) as a QP, DAQP, certificate); its state integrated outside the
  timed interval.
* pink (``pin-pink``, the ``peers`` extra): the arm's URDF on a Pinocchio planar root joint at the
  platform's point C; the differential drive's no-slip condition as an equality constraint
  (body-frame lateral velocity of C equals d * yaw rate, d the axle offset), the wheel speeds
  ``|v / r +- omega / (2 c)| <= 4`` and the joint speeds ``<= 0.3`` as a pink ``Limit``
  (``G dq <= h``); a ``FrameTask`` on the end-effector (position cost 1, orientation 0) with
  gain lambda_p dt (the same feedback per step), a ``PostureTask`` of cost 1e-3;
  ``solve_ik(..., solver="daqp")``. Timed: ``configuration.update`` + ``solve_ik``.

Printed: medians and p95 [us] over the steps, the ratio, the load average. GC off while timing.
mink is not measured here (it is not installed with the ``peers`` extra).

Run: python benchmarks/controller_step.py [--steps N]
"""

from __future__ import annotations

import argparse
import gc
import os
import time

import numpy as np

import wdcmm_qp as w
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


class Pink:
    def __init__(self, robot: w.Robot, task: CircleTrajectory) -> None:
        import pink
        import pinocchio as pin
        from pink.limits import Limit
        from pink.tasks import FrameTask, PostureTask, Task

        pl = robot.platform
        r, d, c = pl.wheel_radius, pl.offset, pl.wheel_radius / (2 * pl.half_axle)
        self.pin, self.pink = pin, pink
        self.model = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelPlanar())
        nv = self.model.nv
        q = pin.neutral(self.model)
        q[:4] = [task.xy0[0], task.xy0[1], np.cos(task.phi0), np.sin(task.phi0)]
        q[4:] = task.theta0
        self.q = q
        self.conf = pink.Configuration(self.model, self.model.createData(), q)

        class NoSlip(Task):  # body-frame lateral velocity of C = d * yaw rate (J dq = 0, no error)
            def compute_error(self, configuration):  # type: ignore[no-untyped-def]
                return np.zeros(1)

            def compute_jacobian(self, configuration):  # type: ignore[no-untyped-def]
                J = np.zeros((1, nv))
                J[0, 1], J[0, 2] = 1.0, -d
                return J

            def __repr__(self) -> str:
                return "NoSlip()"

        class Box(Limit):  # |wheel speed| <= 4 rad/s, |joint speed| <= 0.3 rad/s
            def compute_qp_inequalities(self, configuration, dt):  # type: ignore[no-untyped-def]
                rows = np.zeros((2 + nv - 3, nv))
                rows[0, 0], rows[0, 2] = 1.0 / r, -1.0 / (2 * c)  # left wheel
                rows[1, 0], rows[1, 2] = 1.0 / r, 1.0 / (2 * c)  # right wheel
                rows[2:, 3:] = np.eye(nv - 3)
                lim = np.r_[4.0, 4.0, np.full(nv - 3, 0.3)] * dt
                return np.vstack([rows, -rows]), np.r_[lim, lim]

        self.tasks = [FrameTask(robot.ee_frame, position_cost=1.0, orientation_cost=0.0, gain=LAM * DT),
                      PostureTask(cost=1e-3)]
        self.tasks[1].set_target(q)
        self.constraints, self.limits = [NoSlip()], [Box()]
        self.target = self.conf.get_transform_frame_to_world(robot.ee_frame).copy()
        self.ref = task.reference(self.target.translation.copy())

    def step(self, k: int) -> float:
        r_d, v_d = self.ref(k * DT)
        t0 = time.perf_counter()
        self.conf.update(self.q)
        self.target.translation = r_d + v_d * DT / (LAM * DT)  # feed-forward folded into the target
        self.tasks[0].set_target(self.target)
        v = self.pink.solve_ik(self.conf, self.tasks, DT, solver="daqp", limits=self.limits,
                               constraints=self.constraints)
        t = time.perf_counter() - t0
        self.q = self.pin.integrate(self.model, self.q, v * DT)
        return t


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
    try:
        peer = Pink(robot, task)
    except ImportError:
        print("pink is not installed (pip install 'wdcmm-qp[peers]'): no peer column")
        return
    ours = Ours(robot, task)
    mine, theirs = [], []
    gc.disable()
    for k in range(args.steps):
        mine.append(ours.step(k))
        theirs.append(peer.step(k))
    gc.enable()
    ratio = np.median(theirs) / np.median(mine)
    t_end = args.steps * DT
    e_ours = np.linalg.norm(ours.kin.evaluate(ours.p).position - ours.ref(t_end)[0])
    peer.conf.update(peer.q)
    e_pink = np.linalg.norm(peer.conf.get_transform_frame_to_world(robot.ee_frame).translation - peer.ref(t_end)[0])
    print(f"position error at t = {t_end:g} s: ours {e_ours:.2e} m, pink {e_pink:.2e} m")
    print(f"interleaved, {args.steps} steps each: Controller.step_to {_q(mine)} us, pink solve_ik {_q(theirs)} us; "
          f"pink / ours = {ratio:.1f}x (target >= 10x)")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
