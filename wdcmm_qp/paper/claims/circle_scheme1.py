"""The circle under Scheme 1 (eta = 0), paper section IV-A, Figs. 2(a),(b) and 3(a)."""

from __future__ import annotations

from ...infra.numbers import fmt_number
from .base import (
    AROUND_S,
    CIRCLE_S1,
    CIRCLE_S2,
    LINE_ANGLE_DEG,
    MOST_OF_TIME,
    NEAR_SINGULAR,
    NONZERO_RATIO,
    SALTUS_SPIKE,
    ClaimSet,
    Evaluation,
    Measurements,
    pct,
)
from .common import REASON_PLACEMENT

CLAIMS = ClaimSet()


@CLAIMS.claim(
    "circle.s1.links_in_line", section="IV-A, Fig. 2(a)", runs=(CIRCLE_S1,),
    text="Links 2-6 are in a straight line in most of the time (Scheme 1).",
    criterion=f"links 3-6 within {LINE_ANGLE_DEG:g} deg of link 2's line for more than {MOST_OF_TIME:.0%} of the "
              "task (for this arm: theta_3 and theta_5 both near 0 mod pi)",
    paper="most of the time",
    reason="Scheme 1 reaches the stretched configuration later or leaves it earlier here; " + REASON_PLACEMENT)
def links_in_line(M: Measurements) -> Evaluation:
    m = M[CIRCLE_S1]
    f = m["fraction_links_in_line"]
    return (f > MOST_OF_TIME, f"{pct(f)} (median line angle {m['median_link_line_angle_deg']:.2g} deg)",
            {"fraction_links_in_line": f, "median_link_line_angle_deg": m["median_link_line_angle_deg"]})


@CLAIMS.claim(
    "circle.s1.singular", section="IV-A, Fig. 2(a),(b)", runs=(CIRCLE_S1,),
    text="The manipulator is still at a singular configuration; w_arm is (nearly) zero (Scheme 1).",
    criterion=f"min w_arm < {NEAR_SINGULAR:g} x w_arm(0)", paper="w_arm (nearly) zero", reason=REASON_PLACEMENT)
def singular(M: Measurements) -> Evaluation:
    m = M[CIRCLE_S1]
    r = m["min_w_arm_over_initial"]
    return (r < NEAR_SINGULAR,
            f"min w_arm = {fmt_number(m['min_w_arm'])} = {fmt_number(r)} x w_arm(0); nearly singular "
            f"{pct(m['fraction_nearly_singular'])}",
            {"min_w_arm": m["min_w_arm"], "min_w_arm_over_initial": r,
             "fraction_nearly_singular": m["fraction_nearly_singular"]})


@CLAIMS.claim(
    "circle.s1.low_manipulability", section="IV-A, Fig. 2(b)", runs=(CIRCLE_S1, CIRCLE_S2),
    text="Both w_arm and w are of low values (Scheme 1).",
    criterion="median over the task of w and of w_arm below Scheme 2's", paper="low values",
    reason=REASON_PLACEMENT)
def low_manipulability(M: Measurements) -> Evaluation:
    a, b = M[CIRCLE_S1], M[CIRCLE_S2]
    ok = a["median_w"] < b["median_w"] and a["median_w_arm"] < b["median_w_arm"]
    return (ok, f"median w {fmt_number(a['median_w'])} vs {fmt_number(b['median_w'])}, median w_arm "
                f"{fmt_number(a['median_w_arm'])} vs {fmt_number(b['median_w_arm'])} (Scheme 1 vs Scheme 2)",
            {"median_w_s1": a["median_w"], "median_w_s2": b["median_w"],
             "median_w_arm_s1": a["median_w_arm"], "median_w_arm_s2": b["median_w_arm"]})


@CLAIMS.claim(
    "circle.s1.w_nonzero", section="IV-A, Fig. 2(b)", runs=(CIRCLE_S1, CIRCLE_S2),
    text="Even when w_arm is (nearly) zero, w can still be nonzero (though it is quite small).",
    criterion=f"at the instant of min w_arm, w >= {NONZERO_RATIO:g} x w_arm and w below Scheme 2's minimum w",
    paper="w nonzero but small",
    reason="the platform's contribution to w at the singular instant depends on the heading and the path "
           "direction there; " + REASON_PLACEMENT)
def w_nonzero(M: Measurements) -> Evaluation:
    a, b = M[CIRCLE_S1], M[CIRCLE_S2]
    w, wa = a["w_at_min_w_arm"], a["min_w_arm"]
    ok = w >= NONZERO_RATIO * wa and w < b["min_w"]
    return (ok, f"w = {fmt_number(w)} where w_arm = {fmt_number(wa)} (t = {a['time_of_min_w_arm_s']:.2f} s); "
                f"Scheme 2 min w = {fmt_number(b['min_w'])}",
            {"w_at_min_w_arm": w, "min_w_arm": wa, "time_of_min_w_arm_s": a["time_of_min_w_arm_s"],
             "min_w_s2": b["min_w"]})


@CLAIMS.claim(
    "circle.s1.saltus", section="IV-A, Fig. 3(a)", runs=(CIRCLE_S1,),
    text="Saltus [of theta-dot] occurs ... by using Scheme 1.",
    criterion=f"peak joint acceleration |theta-ddot| >= {SALTUS_SPIKE:g} x its median over the task",
    paper="abrupt change of theta-dot", reason=REASON_PLACEMENT)
def saltus(M: Measurements) -> Evaluation:
    m = M[CIRCLE_S1]
    r = m["theta_ddot_peak_over_median"]
    return (r >= SALTUS_SPIKE,
            f"peak |theta-ddot| {fmt_number(m['peak_theta_ddot_rad_s2'], 'rad/s^2')} at t = "
            f"{m['time_of_peak_theta_ddot_s']:.2f} s, {r:.3g} x its median",
            {"peak_theta_ddot_rad_s2": m["peak_theta_ddot_rad_s2"],
             "time_of_peak_theta_ddot_s": m["time_of_peak_theta_ddot_s"], "peak_over_median": r})


@CLAIMS.claim(
    "circle.s1.saltus_time", section="IV-A, Fig. 3(a)", runs=(CIRCLE_S1,),
    text="Saltus occurs at around t = 8 s by using Scheme 1.",
    criterion=f"time of peak |theta-ddot| within {AROUND_S:g} s of 8 s", paper="t ~ 8 s",
    reason="the saltus is where Scheme 1 passes the arm's singularity; " + REASON_PLACEMENT)
def saltus_time(M: Measurements) -> Evaluation:
    m = M[CIRCLE_S1]
    ts = m["time_of_peak_theta_ddot_s"]
    return (abs(ts - 8.0) <= AROUND_S,
            f"t = {ts:.2f} s (peak |theta-dot| at t = {m['time_of_max_abs_theta_dot_s']:.2f} s)",
            {"time_of_peak_theta_ddot_s": ts, "time_of_max_abs_theta_dot_s": m["time_of_max_abs_theta_dot_s"]})


@CLAIMS.claim(
    "circle.s1.max_theta_dot", section="IV-A, Fig. 3(a)", runs=(CIRCLE_S1,),
    text="[Joint velocities] synthesized by Scheme 1 (i.e., over 1.5 rad/s).",
    criterion="max |theta-dot| > 1.5 rad/s", paper="> 1.5 rad/s",
    reason="the peak joint speed is reached while Scheme 1 drives the arm into the stretched configuration; "
           "how fast it does so depends on the path relative to the robot; " + REASON_PLACEMENT)
def max_theta_dot(M: Measurements) -> Evaluation:
    m = M[CIRCLE_S1]
    v = m["max_abs_theta_dot_rad_s"]
    return (v > 1.5, f"{fmt_number(v, 'rad/s')} at t = {m['time_of_max_abs_theta_dot_s']:.2f} s",
            {"max_abs_theta_dot_rad_s": v, "time_of_max_abs_theta_dot_s": m["time_of_max_abs_theta_dot_s"]})
