"""Evaluations shared by several claims (one run kept away from the singularity, smooth, accurate)."""

from __future__ import annotations

from collections.abc import Callable

from ...infra.numbers import fmt_number
from .base import LINE_ANGLE_DEG, NEAR_SINGULAR, SALTUS_SPIKE, Evaluation, Measurements, pct

Evaluate = Callable[[Measurements], Evaluation]

REASON_PLACEMENT = (
    "the instant and the strength of Scheme 1's passage through the singularity depend on where the "
    "circle lies relative to the robot and which way it is traversed; the paper prints neither, and each "
    "reading fixes them (docs/readings.md)"
)
REASON_ERROR = "the error is set by lambda_p, the path's speed and the integration step (dt)"

AWAY_CRITERION = (f"links 2-6 never in line (within {LINE_ANGLE_DEG:g} deg) and never nearly singular "
                  f"(w_arm >= {NEAR_SINGULAR:g} x w_arm(0) throughout)")
SMOOTH_CRITERION = f"no saltus: peak |theta-ddot| < {SALTUS_SPIKE:g} x its median"


def away_from_singularity(run: str) -> Evaluate:
    """Holds if run's links 2-6 are never in line and w_arm never drops below NEAR_SINGULAR x w_arm(0)."""

    def evaluate(M: Measurements) -> Evaluation:
        m = M[run]
        f, fs = m["fraction_links_in_line"], m["fraction_nearly_singular"]
        ok = m["min_link_line_angle_deg"] >= LINE_ANGLE_DEG and m["min_w_arm_over_initial"] >= NEAR_SINGULAR
        return (ok,
                f"links 2-6 in line {pct(f)}, nearly singular {pct(fs)}; min w_arm = "
                f"{fmt_number(m['min_w_arm_over_initial'])} x w_arm(0), min line angle "
                f"{m['min_link_line_angle_deg']:.3g} deg",
                {"fraction_links_in_line": f, "fraction_nearly_singular": fs,
                 "min_w_arm_over_initial": m["min_w_arm_over_initial"],
                 "min_link_line_angle_deg": m["min_link_line_angle_deg"]})

    return evaluate


def smooth(run: str) -> Evaluate:
    """Holds if run's peak joint acceleration is below SALTUS_SPIKE x its median (no saltus)."""

    def evaluate(M: Measurements) -> Evaluation:
        m = M[run]
        r = m["theta_ddot_peak_over_median"]
        return (r < SALTUS_SPIKE,
                f"peak |theta-ddot| {fmt_number(m['peak_theta_ddot_rad_s2'], 'rad/s^2')} = {r:.3g} x its median",
                {"peak_theta_ddot_rad_s2": m["peak_theta_ddot_rad_s2"], "peak_over_median": r})

    return evaluate


def max_error_below(run: str, bound: float) -> Evaluate:
    """Holds if run's max position error |r_d - g(p)| is below ``bound`` [m]."""

    def evaluate(M: Measurements) -> Evaluation:
        m = M[run]
        e = m["max_position_error_m"]
        return (e < bound, f"{fmt_number(e, 'm')} at t = {m['time_of_max_position_error_s']:.2f} s",
                {"max_position_error_m": e, "time_of_max_position_error_s": m["time_of_max_position_error_s"]})

    return evaluate
