"""The same scheme on another arm: a seven-joint iiwa-shaped arm on another platform.

Only the robot description changes (wdcmm_qp/robots/iiwa7_like.{toml,urdf}).
Run: python examples/second_arm.py
"""

from __future__ import annotations

import wdcmm_qp as w


def main() -> None:
    robot = w.load_robot("iiwa7_like")
    task = w.CircleTask(theta0=(0.3, 0.6, -0.2, -1.2, 0.4, 0.8, 0.0), phi0=0.5, radius=0.5, duration=20.0)
    res = w.simulate(robot, "wdcmm", task)
    m = res.metrics
    print(f"{robot.name}: n = {robot.n_arm} joints, max error {m['max_position_error_m']:.2e} m, "
          f"w {m['initial_w']:.3g} -> {m['final_w']:.3g}, max |thetadot| {m['max_abs_theta_dot_rad_s']:.3f} rad/s")


if __name__ == "__main__":
    main()
