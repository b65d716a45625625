"""The circle under Scheme 2 (eta = 0.01), against Scheme 1: paper section IV-A, Figs. 2(c),(d), 3 and 4."""

from __future__ import annotations

from ...infra.numbers import fmt_number
from .base import CIRCLE_S1, CIRCLE_S2, MUCH, ClaimSet, Evaluation, Measurements
from .common import (
    AWAY_CRITERION,
    REASON_ERROR,
    REASON_PLACEMENT,
    SMOOTH_CRITERION,
    away_from_singularity,
    max_error_below,
    smooth,
)

CLAIMS = ClaimSet()


def _both(M: Measurements, key: str) -> tuple[float, float]:
    """The measurement ``key`` of the circle under Scheme 1 and under Scheme 2."""
    return M[CIRCLE_S1][key], M[CIRCLE_S2][key]

CLAIMS.claim(
    "circle.s2.configuration_improved", section="IV-A, Fig. 2(c),(d)", runs=(CIRCLE_S2,),
    text="The configuration of the WMSDM is well improved during the end-effector task execution (Scheme 2).",
    criterion=AWAY_CRITERION, paper="kept away from the singularity",
    reason="Scheme 2's damping did not keep the arm off the singular set on this path; " + REASON_PLACEMENT,
)(away_from_singularity(CIRCLE_S2))


@CLAIMS.claim(
    "circle.s2.manipulability_improved", section="IV-A, Fig. 2(d)", runs=(CIRCLE_S1, CIRCLE_S2),
    text="The manipulability of the mobile-manipulator system can be improved well ... by setting eta = 0.01.",
    criterion="w ends higher than it starts under Scheme 2, and higher than Scheme 1's final w",
    paper="w improved", reason=REASON_PLACEMENT)
def manipulability_improved(M: Measurements) -> Evaluation:
    a, b = M[CIRCLE_S1], M[CIRCLE_S2]
    ok = bool(b["w_rises"]) and b["final_w"] > a["final_w"]
    return (ok, f"w {fmt_number(b['initial_w'])} -> {fmt_number(b['final_w'])} (Scheme 1 ends at "
                f"{fmt_number(a['final_w'])})",
            {"initial_w_s2": b["initial_w"], "final_w_s2": b["final_w"], "final_w_s1": a["final_w"]})


CLAIMS.claim(
    "circle.s2.smooth", section="IV-A, Fig. 3(c)", runs=(CIRCLE_S2,),
    text="All joint-velocities vary continuously and smoothly during the task execution (Scheme 2).",
    criterion=SMOOTH_CRITERION, paper="continuous and smooth", reason=REASON_PLACEMENT,
)(smooth(CIRCLE_S2))


@CLAIMS.claim(
    "circle.s2.max_theta_dot", section="IV-A, Fig. 3(c)", runs=(CIRCLE_S2,),
    text="The maximum value of joint velocities synthesized by Scheme 2 is less than 0.2 rad/s.",
    criterion="max |theta-dot| < 0.2 rad/s", paper="< 0.2 rad/s", reason=REASON_PLACEMENT)
def max_theta_dot(M: Measurements) -> Evaluation:
    v = M[CIRCLE_S2]["max_abs_theta_dot_rad_s"]
    return v < 0.2, fmt_number(v, "rad/s"), {"max_abs_theta_dot_rad_s": v}


@CLAIMS.claim(
    "circle.s2.much_smaller_than_s1", section="IV-A, Fig. 3(a),(c)", runs=(CIRCLE_S1, CIRCLE_S2),
    text="[Scheme 2's max joint velocity] is much smaller than those synthesized by Scheme 1.",
    criterion=f"max |theta-dot| of Scheme 2 <= {MUCH:g} x Scheme 1's", paper="much smaller (< 0.2 vs > 1.5)",
    reason=REASON_PLACEMENT)
def much_smaller_than_s1(M: Measurements) -> Evaluation:
    a, b = _both(M, "max_abs_theta_dot_rad_s")
    return (b <= MUCH * a, f"{fmt_number(b, 'rad/s')} vs {fmt_number(a, 'rad/s')} (ratio {b / a:.2g})",
            {"max_abs_theta_dot_s2": b, "max_abs_theta_dot_s1": a, "ratio": b / a})


@CLAIMS.claim(
    "circle.s2.theta_smoother", section="IV-A, Fig. 3(b),(d)", runs=(CIRCLE_S1, CIRCLE_S2),
    text="The resultant theta profiles are smoother than those synthesized by Scheme 1.",
    criterion="peak |theta-ddot| of Scheme 2 below Scheme 1's", paper="smoother", reason=REASON_PLACEMENT)
def theta_smoother(M: Measurements) -> Evaluation:
    pa, pb = _both(M, "peak_theta_ddot_rad_s2")
    ta, tb = _both(M, "tv_theta_dot_rad_s")
    return (pb < pa, f"peak |theta-ddot| {fmt_number(pb)} vs {fmt_number(pa)} rad/s^2; total variation of "
                     f"theta-dot {fmt_number(tb)} vs {fmt_number(ta)} rad/s",
            {"peak_theta_ddot_s2": pb, "peak_theta_ddot_s1": pa, "tv_theta_dot_s2": tb, "tv_theta_dot_s1": ta})


@CLAIMS.claim(
    "circle.s2.wheels_smoother", section="IV-A, Fig. 4", runs=(CIRCLE_S1, CIRCLE_S2),
    text="The profiles of driving wheel angular speed and angle synthesized by Scheme 2 are much smoother than "
         "those by Scheme 1.",
    criterion=f"peak wheel acceleration |phi-ddot| of Scheme 2 <= {MUCH:g} x Scheme 1's (total variation of "
              "phi-dot reported alongside)",
    paper="much smoother",
    reason="the platform does most of the circle's large motion under both schemes, so the wheel profiles are "
           "dominated by the path, not by the arm's singularity; " + REASON_PLACEMENT)
def wheels_smoother(M: Measurements) -> Evaluation:
    pa, pb = _both(M, "peak_phi_ddot_rad_s2")
    ta, tb = _both(M, "tv_phi_dot_rad_s")
    return (pb <= MUCH * pa,
            f"peak wheel |phi-ddot| {fmt_number(pb)} vs {fmt_number(pa)} rad/s^2 (ratio {pb / pa:.2g}); total "
            f"variation of phi-dot {fmt_number(tb)} vs {fmt_number(ta)} rad/s (ratio {tb / ta:.2g})",
            {"peak_phi_ddot_s2": pb, "peak_phi_ddot_s1": pa, "ratio": pb / pa, "tv_phi_dot_s2": tb,
             "tv_phi_dot_s1": ta})


CLAIMS.claim(
    "circle.s2.max_error", section="IV-A, Fig. 4 text", runs=(CIRCLE_S2,),
    text="The positioning error synthesized by Scheme 2 is tiny, with its maximum value less than 2.5e-6 m.",
    criterion="max |r_d - g(p)| < 2.5e-6 m", paper="< 2.5e-6 m", reason=REASON_ERROR,
)(max_error_below(CIRCLE_S2, 2.5e-6))
