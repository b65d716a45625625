"""The runs of the acceleration experiment and how each is measured from its recorded arrays.

Variants (rows): velocity-level Scheme 2 (paper eq. (4)), its QP with the constrained experiment's
velocity limits and the difference bound ``|q'_k - q'_{k-1}| <= a_max dt``, the acceleration-level
Scheme 2 (acc_derivation.md eq. (A5)) and its QP with ``|q''| <= a_max`` and the velocity limits
(eq. (A8)); optionally Scheme 1 at both levels. Every number is measured from the recorded
arrays against the same declared limits, whatever each law reports.

Accelerations: an acceleration-level run records q'' (the integrated one); for a velocity-level
run q'' is the difference quotient ``(q'_k - q'_{k-1}) / dt`` between recorded steps, and its jump
from rest at t = 0 (a Dirac impulse at the velocity level) is reported on its own as
``start_jump_rad_s = max |q'(0)|``. The peak arm acceleration is also given for t >= ``SETTLE_S``,
after the acceleration level's start-up from rest.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...result import SimulationResult

WHEEL_VMAX = 4.0  # [rad/s]
JOINT_VMAX = 0.3  # [rad/s]
ACC_MAX = 1.0  # [rad/s^2]
#: The start-up transient (from rest to the self-motion target, time constant 1/k_n = 0.1 s) is over [s].
SETTLE_S = 1.0

#: name -> task constructor arguments (kind, parameters)
TASKS: dict[str, tuple[str, dict[str, Any]]] = {
    "circle": ("circle", {}), "v": ("v", {}), "v_corners": ("v", {"timing": "corners"}),
}
DEFAULT_TASKS = ("circle", "v")
#: name -> (label, formulation, acceleration level, uses the QP solver)
VARIANTS: dict[str, tuple[str, str, bool, bool]] = {
    "vel": ("velocity level, Scheme 2", "wdcmm", False, False),
    "vel_qp_accel": ("velocity level, QP, limits + difference bound", "wdcmm_qp_accel", False, True),
    "acc": ("acceleration level, Scheme 2", "acc_wdcmm", True, False),
    "acc_qp_limits": ("acceleration level, QP, limits", "acc_wdcmm_qp_limits", True, True),
    "vel_s1": ("velocity level, Scheme 1", "scheme1", False, False),
    "acc_s1": ("acceleration level, Scheme 1", "acc_scheme1", True, False),
}
DEFAULT_VARIANTS = ("vel", "vel_qp_accel", "acc", "acc_qp_limits")


@dataclass(frozen=True)
class AccRunSpec:
    """One run: task and variant keys, the solver of a QP variant, the run's file name."""

    task: str
    variant: str
    solver: str | None

    @property
    def name(self) -> str:
        return f"{self.task}_{VARIANTS[self.variant][1]}"


def accelerations(res: SimulationResult) -> tuple[np.ndarray, float]:
    """(q'' per step (N, 2+n) [rad/s^2], the velocity jump at the start [rad/s]) of a run (module docstring)."""
    if "qddot" in res.extra:
        return res.extra["qddot"], 0.0
    dt = np.diff(res.t)
    qdd = np.diff(res.qdot, axis=0) / dt[:, None]
    qdd = np.vstack([qdd, qdd[-1:]])  # step k holds the quotient over [t_k, t_k+1]; the last one repeated
    return qdd, float(np.max(np.abs(res.qdot[0])))


def measure(res: SimulationResult) -> dict[str, Any]:
    """The table's numbers for one recorded run."""
    m = res.metrics
    qdd, jump = accelerations(res)
    vmax = np.r_[WHEEL_VMAX, WHEEL_VMAX, np.full(res.qdot.shape[1] - 2, JOINT_VMAX)]
    acc_viol = max(float(np.max(np.abs(qdd) - ACC_MAX)), 0.0)
    if jump > 0.0:  # the velocity level leaves rest at t = 0 in one recorded step
        acc_viol = max(acc_viol, jump / float(res.t[1] - res.t[0]) - ACC_MAX)
    return {
        "steps": int(len(res.t)), "complete": bool(m["complete"]),
        "max_position_error_m": m["max_position_error_m"], "rms_position_error_m": m["rms_position_error_m"],
        "max_abs_theta_dot_rad_s": m["max_abs_theta_dot_rad_s"], "max_abs_phi_dot_rad_s": m["max_abs_phi_dot_rad_s"],
        "max_abs_theta_ddot_rad_s2": float(np.max(np.abs(qdd[:, 2:]))),
        "max_abs_theta_ddot_after_start_rad_s2": float(np.max(np.abs(qdd[res.t >= SETTLE_S, 2:]), initial=0.0)),
        "max_abs_phi_ddot_rad_s2": float(np.max(np.abs(qdd[:, :2]))),
        "start_jump_rad_s": jump, "saltus_rad_s2": m["saltus_rad_s2"],
        "min_w_arm_ratio": float(np.min(res.w_arm) / res.w_arm[0]),
        "speed_violation_rad_s": max(float(np.max(np.abs(res.qdot) - vmax)), 0.0),
        "accel_violation_rad_s2": acc_viol,
        "law_time_median_us": m.get("law_time_median_us"), "solve_time_median_us": m.get("solve_time_median_us"),
        "solver_failures": m.get("solver_failures"),
    }


def run_one(spec: AccRunSpec, out: str, dt: float) -> dict[str, Any]:
    """Simulate, save and measure one run (a process-pool job); a run that stops early is recorded
    with its error and measured on what it recorded."""
    from ...acc_simulation import simulate_acceleration
    from ...simulator import simulate
    from ...trajectories import make_trajectory

    kind, params = TASKS[spec.task]
    task = make_trajectory(kind, **params)
    label, form, acc_level, _ = VARIANTS[spec.variant]
    opts = {"solver": spec.solver} if spec.solver else None
    sim = simulate_acceleration if acc_level else simulate
    t0 = time.perf_counter()
    res: SimulationResult | None
    try:
        res, err = sim("wmsdm", form, task, dt=dt, law_options=opts), None
    except Exception as exc:  # noqa: BLE001 - recorded: the table says which run failed and why
        res, err = getattr(exc, "result", None), f"{type(exc).__name__}: {exc}"
    row: dict[str, Any] = {"task": spec.task, "variant": spec.variant, "label": label, "formulation": form,
                           "level": "acceleration" if acc_level else "velocity", "run": spec.name,
                           "solver": spec.solver or "-", "error": err, "wall_s": time.perf_counter() - t0}
    if res is not None and len(res.t) > 1:
        res.save(out, spec.name)
        row.update(measure(res))
    return row
