"""Scheme 2 on the paper's circle, closed form vs the exact QP, and the QP with speed limits.

Run: python examples/closed_form_vs_qp.py
"""

from __future__ import annotations

import numpy as np

import wdcmm_qp as w


def main() -> None:
    robot = w.load_robot("wmsdm")
    kin = w.Kinematics(robot)
    task = w.CircleTask()
    closed = w.simulate(robot, "wdcmm", task, kinematics=kin)
    qp = w.simulate(robot, "wdcmm_qp", task, kinematics=kin, law_options={"solver": "daqp"})
    print(f"closed form vs QP: max |q difference| = {np.max(np.abs(closed.q - qp.q)):.2e} rad")
    limited = w.simulate(robot, "wdcmm_qp_limits", task, kinematics=kin, law_options={"solver": "daqp"})
    for name, res in (("closed form", closed), ("QP", qp), ("QP + speed limits", limited)):
        m = res.metrics
        print(f"{name:>18}: max error {m['max_position_error_m']:.2e} m, max |thetadot| "
              f"{m['max_abs_theta_dot_rad_s']:.3f} rad/s, max |phidot| {m['max_abs_phi_dot_rad_s']:.3f} rad/s, "
              f"min w_arm {m['min_w_arm']:.2e}")


if __name__ == "__main__":
    main()
