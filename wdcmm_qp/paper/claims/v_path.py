"""The V-shaped path under Scheme 2, paper section IV-B, Fig. 5."""

from __future__ import annotations

from ...infra.numbers import fmt_number
from .base import AROUND_S, DRAWDOWN, V_S2, ClaimSet, Evaluation, Measurements
from .common import AWAY_CRITERION, REASON_ERROR, SMOOTH_CRITERION, away_from_singularity, max_error_below, smooth

CLAIMS = ClaimSet()

REASON_GEOMETRY = ("the V's directions (60 deg opening, symmetric about the initial heading) are a choice; "
                   "the paper does not print them")

CLAIMS.claim(
    "v.s2.away_from_singularity", section="IV-B, Fig. 5(a)", runs=(V_S2,),
    text="The joint configuration is adjusted and kept away from singular configurations.",
    criterion=AWAY_CRITERION, paper="away from singularities", reason=REASON_GEOMETRY,
)(away_from_singularity(V_S2))

CLAIMS.claim(
    "v.s2.smooth", section="IV-B, Fig. 5(b)", runs=(V_S2,),
    text="The resolved variables are all continuous and smooth throughout the end-effector task execution.",
    criterion=SMOOTH_CRITERION, paper="continuous and smooth",
    reason="how the V is timed at its corner is a choice of the reading (docs/readings.md); the paper's may differ",
)(smooth(V_S2))

CLAIMS.claim(
    "v.s2.max_error", section="IV-B, Fig. 5(c)", runs=(V_S2,),
    text="The positioning error epsilon, with its maximum value less than 2.5e-5 m.",
    criterion="max |r_d - g(p)| < 2.5e-5 m", paper="< 2.5e-5 m", reason=REASON_ERROR,
)(max_error_below(V_S2, 2.5e-5))


@CLAIMS.claim(
    "v.s2.error_at_turn", section="IV-B, Fig. 5(c)", runs=(V_S2,),
    text="The maximum positioning error occurs when the end-effector moves to the turning point of the V-shaped "
         "path at around t = 10 s.",
    criterion=f"time of max |r_d - g(p)| within {AROUND_S:g} s of 10 s", paper="t ~ 10 s",
    reason="where the largest error occurs depends on how the V is timed at its corner and on the integrator: "
           "when the end-effector stops at the corner (rest to rest on each leg) nothing excites the error at "
           "t = 10 s; when the corner is passed at speed the desired velocity jumps there, and the error after "
           "the jump is the largest only if the integrator's error elsewhere is smaller (docs/readings.md)")
def error_at_turn(M: Measurements) -> Evaluation:
    te = M[V_S2]["time_of_max_position_error_s"]
    return abs(te - 10.0) <= AROUND_S, f"t = {te:.2f} s", {"time_of_max_position_error_s": te}


@CLAIMS.claim(
    "v.s2.manipulability_increasing", section="IV-B, Fig. 5(d)", runs=(V_S2,),
    text="The manipulability measures of the six-DOF manipulator and the whole system ... are increasing "
         "throughout the task duration.",
    criterion=f"w and w_arm end higher than they start and never drop more than {DRAWDOWN:.0%} of their rise "
              "below their running maximum",
    paper="increasing throughout",
    reason=REASON_GEOMETRY)
def manipulability_increasing(M: Measurements) -> Evaluation:
    m = M[V_S2]
    ok = all(m[f"{n}_rise"] > 0 and m[f"{n}_drawdown"] <= DRAWDOWN * m[f"{n}_rise"] for n in ("w", "w_arm"))
    return (ok, f"w {fmt_number(m['initial_w'])} -> {fmt_number(m['final_w'])} (largest drop "
                f"{fmt_number(m['w_drawdown'])}), w_arm {fmt_number(m['initial_w_arm'])} -> "
                f"{fmt_number(m['final_w_arm'])} (largest drop {fmt_number(m['w_arm_drawdown'])})",
            {k: m[k] for k in ("initial_w", "final_w", "w_drawdown", "initial_w_arm", "final_w_arm",
                               "w_arm_drawdown")})
