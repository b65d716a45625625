"""``report.md`` of the acceleration experiment: the table, the gains and the limits it was run with."""

from __future__ import annotations

from typing import Any

COLUMNS = [  # (header, key, format)
    ("max err [m]", "max_position_error_m", "{:.3g}"),
    ("RMS err [m]", "rms_position_error_m", "{:.3g}"),
    ("max abs(thetadot) [rad/s]", "max_abs_theta_dot_rad_s", "{:.4g}"),
    ("max abs(thetaddot) [rad/s^2]", "max_abs_theta_ddot_rad_s2", "{:.4g}"),
    ("max abs(thetaddot), t >= 1 s [rad/s^2]", "max_abs_theta_ddot_after_start_rad_s2", "{:.4g}"),
    ("max abs(phiddot) [rad/s^2]", "max_abs_phi_ddot_rad_s2", "{:.4g}"),
    ("start jump [rad/s]", "start_jump_rad_s", "{:.3g}"),
    ("saltus [rad/s^2]", "saltus_rad_s2", "{:.4g}"),
    ("min w_arm / w_arm(0)", "min_w_arm_ratio", "{:.3g}"),
    ("speed viol. [rad/s]", "speed_violation_rad_s", "{:.2g}"),
    ("accel. viol. [rad/s^2]", "accel_violation_rad_s2", "{:.2g}"),
    ("law step median [us]", "law_time_median_us", "{:.0f}"),
]


def _cell(row: dict[str, Any], key: str, fmt: str) -> str:
    v = row.get(key)
    return "-" if v is None else fmt.format(v)


def table(rows: list[dict[str, Any]]) -> str:
    """One markdown row per run (task, variant)."""
    head = "| task | variant | " + " | ".join(c[0] for c in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (2 + len(COLUMNS))]
    for r in rows:
        cells = [r["task"], r["label"]] + [_cell(r, k, f) for _, k, f in COLUMNS]
        if r.get("error"):
            cells[1] += f" (stopped: {r['error'][:80]})"
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def report(doc: dict[str, Any]) -> str:
    """The whole report (markdown)."""
    lim = doc["limits"]
    gains = "; ".join(f"`{k}`: K_p = {g['kp']:g} 1/s^2, K_v = {g['kv']:g} 1/s, k_n = {g['kn']:g} 1/s"
                      for k, g in doc["gains"].items())
    return "\n".join([
        "# Velocity level vs acceleration level", "",
        f"Step dt = {doc['dt_s']:g} s (RK4), QP solver {doc['solver']}, {doc['workers']} worker(s), wall time "
        f"{doc['wall_time_s']:.1f} s.", "",
        f"Limits (QP rows; every row is measured against them): abs(thetadot_i) <= {lim['joint_velocity_rad_s']:g} "
        f"rad/s, abs(phidot) <= {lim['wheel_velocity_rad_s']:g} rad/s, abs(qddot) <= {lim['acceleration_rad_s2']:g} "
        "rad/s^2 (velocity level: the difference bound abs(qdot_k - qdot_{k-1}) <= a_max dt, from rest).", "",
        f"Gains of the acceleration-level formulations: {gains}.", "",
        table(doc["rows"]), "",
        "Accelerations: recorded (integrated) qddot at the acceleration level; at the velocity level the "
        "difference quotient of the recorded qdot, whose jump from rest at t = 0 is the 'start jump' column "
        "(an impulse, not a finite acceleration). Saltus: max over steps and coordinates of "
        "abs(qdot_{k+1} - qdot_k) / dt. Law step: kinematics + law at a recorded state (median).", "",
    ])
