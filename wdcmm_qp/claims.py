"""The paper's section-IV claims, measured on the reproduced runs (issue: reproduce).

Every quantitative and qualitative statement of section IV (and the captions of Figs. 2-5) is a
:class:`Claim`: the paper's words, a measurable criterion fixed in advance (the constants
below), the paper's value, what the runs give, and whether the claim holds. Nothing is tuned to
make a claim hold; where one does not, :attr:`Claim.reason` says why our set-up may differ
(shared/MODEL.md: the paper does not print the circle's placement or the V's geometry).

Measurements beyond :mod:`wdcmm_qp.metrics` (all from the recorded arrays):

* *links 2-6 in line*: at one instant, every link 3..6 lies within ``LINE_ANGLE_DEG`` of the line
  of link 2 (angle between lines, so a folded link counts as in line). Link k runs from joint k's
  origin to the next frame point (:meth:`Kinematics.frame_points`). For the WMSDM arm (links 3, 4
  and links 5, 6 parallel) this amounts to theta_3 and theta_5 both near 0 mod pi.
* *nearly singular*: ``w_arm < NEAR_SINGULAR * w_arm(0)`` (three orders of magnitude below the start;
  both schemes of a task start from the same configuration).
* *joint acceleration* ``theta-ddot_k = max_i |theta-dot_i(t_{k+1}) - theta-dot_i(t_k)| / dt`` (the
  arm part of metrics' ``saltus``); a *saltus* is a localised abrupt change: its peak is at least
  ``SALTUS_SPIKE`` times its median over the task.
* *smoother*: a smaller peak rate of change of the velocity (the metrics' saltus measure); "much"
  smaller/smoother means at most ``MUCH`` times the other scheme's value.
* *increasing throughout*: final > initial and never more than ``DRAWDOWN`` of the total rise below
  the running maximum.
* *around t = T*: within ``AROUND_S`` of T.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import OutputError
from .kinematics import Kinematics
from .result import SimulationResult, _jsonable

LINE_ANGLE_DEG = 10.0  # links "in a straight line": within this angle of link 2's line [deg]
MOST_OF_TIME = 0.5  # "most of the time": more than this fraction of the task duration
NEAR_SINGULAR = 1e-3  # "(nearly) singular / zero": w_arm below this fraction of w_arm(0)
SALTUS_SPIKE = 10.0  # a saltus: peak joint acceleration >= this many times its median
AROUND_S = 1.0  # "at around t = T": within this many seconds of T
MUCH = 0.5  # "much smaller / much smoother": at most this fraction of the other scheme's value
DRAWDOWN = 0.01  # "increasing throughout": no drop below the running max larger than this x the rise
NONZERO_RATIO = 100.0  # "w still nonzero where w_arm is (nearly) zero": w >= this x w_arm there

# The runs the claims are about (names as written by wdcmm_qp.reproduce).
CIRCLE_S1, CIRCLE_S2, V_S2, V_S1 = "circle_scheme1", "circle_scheme2", "v_scheme2", "v_scheme1"


@dataclass
class Claim:
    """One claim of the paper's section IV beside what was measured.

    Attributes:
        id: short stable identifier (``circle.s1.saltus_time``).
        section: where the paper says it (section, figure).
        text: the paper's words.
        criterion: how it is measured and when it holds.
        paper_value: the paper's value or wording.
        measured_value: what the runs give, as readable text.
        holds: whether the criterion is met.
        reason: why it may not hold here (empty when it holds).
        runs: the runs it is measured on.
        measured: the numbers behind ``measured_value`` (JSON-ready).
    """

    id: str
    section: str
    text: str
    criterion: str
    paper_value: str
    measured_value: str
    holds: bool
    reason: str = ""
    runs: list[str] = field(default_factory=list)
    measured: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return _jsonable(asdict(self))


# -- measurements -------------------------------------------------------------------------------
def frame_points_series(kin: Kinematics, res: SimulationResult) -> np.ndarray:
    """World positions of C, the joint origins and the end-effector at every step, (N, k, 3) [m]."""
    P = np.c_[res.pose, res.q[:, 2:]]
    if len(P) == 0:
        return np.zeros((0, 0, 3))
    pts = np.asarray(kin.f_points.map(len(P))(P.T))  # (k, 3 N): step j in columns 3j..3j+2
    return pts.reshape(pts.shape[0], len(P), 3).transpose(1, 0, 2)


def link_line_angle(kin: Kinematics, res: SimulationResult, first_link: int = 2) -> np.ndarray:
    """Per step, the largest angle [rad] between the line of link ``first_link`` and the later links.

    Link k runs from joint k's origin to the next frame point; zero-length segments are skipped.
    0 means links first_link..last lie on one straight line (folded or not).
    """
    seg = np.diff(frame_points_series(kin, res), axis=1)[:, first_link:]  # link k is segment k (C->j1 is 0)
    length = np.linalg.norm(seg, axis=2)
    keep = length.min(axis=0) > 1e-12
    d = seg[:, keep] / length[:, keep, None]
    cos = np.abs(np.einsum("nkj,nj->nk", d[:, 1:], d[:, 0]))
    return np.arccos(np.clip(cos, 0.0, 1.0)).max(axis=1)


def velocity_rate(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``max_i |v_i(t_{k+1}) - v_i(t_k)| / (t_{k+1} - t_k)`` per step, (N-1,)."""
    return np.abs(np.diff(v, axis=0)).max(axis=1) / np.diff(t)


def total_variation(v: np.ndarray) -> float:
    """Sum over steps and channels of |v(t_{k+1}) - v(t_k)| (same unit as v)."""
    return float(np.abs(np.diff(v, axis=0)).sum())


def drawdown(x: np.ndarray) -> float:
    """Largest drop of x below its running maximum (0 for a non-decreasing series)."""
    return float((np.maximum.accumulate(x) - x).max()) if len(x) else 0.0


def measure(kin: Kinematics, res: SimulationResult) -> dict[str, Any]:
    """The measurements the claims use for one run: its metrics plus the ones above."""
    m = dict(res.metrics)
    t = res.t
    if len(t) < 2:
        return m
    ang = link_line_angle(kin, res)
    dt = np.diff(t)
    in_line = ang < np.deg2rad(LINE_ANGLE_DEG)
    m["fraction_links_in_line"] = float(np.sum(dt[in_line[:-1]]) / (t[-1] - t[0]))
    m["min_link_line_angle_deg"] = float(np.rad2deg(ang.min()))
    m["median_link_line_angle_deg"] = float(np.rad2deg(np.median(ang)))
    w_arm0 = res.w_arm[0]
    near = res.w_arm < NEAR_SINGULAR * w_arm0
    m["fraction_nearly_singular"] = float(np.sum(dt[near[:-1]]) / (t[-1] - t[0]))
    m["min_w_arm_over_initial"] = float(res.w_arm.min() / w_arm0) if w_arm0 > 0 else float("nan")
    ka = int(np.argmin(res.w_arm))
    m["w_at_min_w_arm"] = float(res.w[ka])
    m["median_w"] = float(np.median(res.w))
    m["median_w_arm"] = float(np.median(res.w_arm))
    acc = velocity_rate(t, res.qdot[:, 2:])
    k = int(np.argmax(acc))
    m["peak_theta_ddot_rad_s2"] = float(acc[k])
    m["time_of_peak_theta_ddot_s"] = float(t[k])
    med = float(np.median(acc))
    m["median_theta_ddot_rad_s2"] = med
    m["theta_ddot_peak_over_median"] = float(acc[k] / med) if med > 0 else float("inf")
    m["tv_theta_dot_rad_s"] = total_variation(res.qdot[:, 2:])
    m["peak_phi_ddot_rad_s2"] = float(velocity_rate(t, res.qdot[:, :2]).max())
    m["tv_phi_dot_rad_s"] = total_variation(res.qdot[:, :2])
    for name, x in (("w", res.w), ("w_arm", res.w_arm)):
        rise = float(x[-1] - x[0])
        m[f"{name}_rise"] = rise
        m[f"{name}_drawdown"] = drawdown(x)
    return m


# -- the claims -----------------------------------------------------------------------------------
def _fmt(x: float, unit: str = "") -> str:
    s = f"{x:.3g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.2e}"
    return f"{s} {unit}".rstrip()


def _pct(x: float) -> str:
    return f"{100 * x:.0f}% of the time"


_REASON_PLACEMENT = (
    "the instant and the strength of Scheme 1's passage through the singularity depend on where the "
    "circle lies relative to the robot; the paper does not print it, and MODEL.md's choice (circle "
    "starting at r0, centre r0 - [R, 0, 0], plane tilted about the world x axis, sin^2 time scaling) "
    "need not be the paper's"
)


def _claim_specs() -> list[dict[str, Any]]:
    """Every claim: id, where, the paper's words, criterion, paper value, and its evaluation.

    ``evaluate(M)`` gets the measurements by run name and returns (holds, measured text,
    measured numbers); ``reason`` is used when the claim does not hold.
    """
    la = f"{LINE_ANGLE_DEG:g} deg"

    def s1_in_line(M):
        m = M[CIRCLE_S1]
        f = m["fraction_links_in_line"]
        return (f > MOST_OF_TIME, f"{_pct(f)} (median line angle {m['median_link_line_angle_deg']:.2g} deg)",
                {"fraction_links_in_line": f, "median_link_line_angle_deg": m["median_link_line_angle_deg"]})

    def s1_singular(M):
        m = M[CIRCLE_S1]
        r = m["min_w_arm_over_initial"]
        return (r < NEAR_SINGULAR,
                f"min w_arm = {_fmt(m['min_w_arm'])} = {_fmt(r)} x w_arm(0); nearly singular "
                f"{_pct(m['fraction_nearly_singular'])}",
                {"min_w_arm": m["min_w_arm"], "min_w_arm_over_initial": r,
                 "fraction_nearly_singular": m["fraction_nearly_singular"]})

    def s1_low(M):
        a, b = M[CIRCLE_S1], M[CIRCLE_S2]
        ok = a["median_w"] < b["median_w"] and a["median_w_arm"] < b["median_w_arm"]
        return (ok, f"median w {_fmt(a['median_w'])} vs {_fmt(b['median_w'])}, median w_arm "
                    f"{_fmt(a['median_w_arm'])} vs {_fmt(b['median_w_arm'])} (Scheme 1 vs Scheme 2)",
                {"median_w_s1": a["median_w"], "median_w_s2": b["median_w"],
                 "median_w_arm_s1": a["median_w_arm"], "median_w_arm_s2": b["median_w_arm"]})

    def s1_w_nonzero(M):
        a, b = M[CIRCLE_S1], M[CIRCLE_S2]
        w, wa = a["w_at_min_w_arm"], a["min_w_arm"]
        ok = w >= NONZERO_RATIO * wa and w < b["min_w"]
        return (ok, f"w = {_fmt(w)} where w_arm = {_fmt(wa)} (t = {a['time_of_min_w_arm_s']:.2f} s); "
                    f"Scheme 2 min w = {_fmt(b['min_w'])}",
                {"w_at_min_w_arm": w, "min_w_arm": wa, "time_of_min_w_arm_s": a["time_of_min_w_arm_s"],
                 "min_w_s2": b["min_w"]})

    def s1_saltus(M):
        m = M[CIRCLE_S1]
        r = m["theta_ddot_peak_over_median"]
        return (r >= SALTUS_SPIKE,
                f"peak |theta-ddot| {_fmt(m['peak_theta_ddot_rad_s2'], 'rad/s^2')} at t = "
                f"{m['time_of_peak_theta_ddot_s']:.2f} s, {r:.3g} x its median",
                {"peak_theta_ddot_rad_s2": m["peak_theta_ddot_rad_s2"],
                 "time_of_peak_theta_ddot_s": m["time_of_peak_theta_ddot_s"], "peak_over_median": r})

    def s1_saltus_time(M):
        m = M[CIRCLE_S1]
        ts = m["time_of_peak_theta_ddot_s"]
        return (abs(ts - 8.0) <= AROUND_S,
                f"t = {ts:.2f} s (peak |theta-dot| at t = {m['time_of_max_abs_theta_dot_s']:.2f} s)",
                {"time_of_peak_theta_ddot_s": ts, "time_of_max_abs_theta_dot_s": m["time_of_max_abs_theta_dot_s"]})

    def s1_peak(M):
        m = M[CIRCLE_S1]
        v = m["max_abs_theta_dot_rad_s"]
        return (v > 1.5, f"{_fmt(v, 'rad/s')} at t = {m['time_of_max_abs_theta_dot_s']:.2f} s",
                {"max_abs_theta_dot_rad_s": v, "time_of_max_abs_theta_dot_s": m["time_of_max_abs_theta_dot_s"]})

    def away(run):
        def ev(M):
            m = M[run]
            f, fs = m["fraction_links_in_line"], m["fraction_nearly_singular"]
            ok = m["min_link_line_angle_deg"] >= LINE_ANGLE_DEG and m["min_w_arm_over_initial"] >= NEAR_SINGULAR
            return (ok,
                    f"links 2-6 in line {_pct(f)}, nearly singular {_pct(fs)}; min w_arm = "
                    f"{_fmt(m['min_w_arm_over_initial'])} x w_arm(0), min line angle "
                    f"{m['min_link_line_angle_deg']:.3g} deg",
                    {"fraction_links_in_line": f, "fraction_nearly_singular": fs,
                     "min_w_arm_over_initial": m["min_w_arm_over_initial"],
                     "min_link_line_angle_deg": m["min_link_line_angle_deg"]})
        return ev

    def s2_w_improved(M):
        a, b = M[CIRCLE_S1], M[CIRCLE_S2]
        ok = bool(b["w_rises"]) and b["final_w"] > a["final_w"]
        return (ok, f"w {_fmt(b['initial_w'])} -> {_fmt(b['final_w'])} (Scheme 1 ends at {_fmt(a['final_w'])})",
                {"initial_w_s2": b["initial_w"], "final_w_s2": b["final_w"], "final_w_s1": a["final_w"]})

    def smooth(run):
        def ev(M):
            m = M[run]
            r = m["theta_ddot_peak_over_median"]
            return (r < SALTUS_SPIKE,
                    f"peak |theta-ddot| {_fmt(m['peak_theta_ddot_rad_s2'], 'rad/s^2')} = {r:.3g} x its median",
                    {"peak_theta_ddot_rad_s2": m["peak_theta_ddot_rad_s2"], "peak_over_median": r})
        return ev

    def s2_max_thd(M):
        v = M[CIRCLE_S2]["max_abs_theta_dot_rad_s"]
        return v < 0.2, _fmt(v, "rad/s"), {"max_abs_theta_dot_rad_s": v}

    def s2_much_smaller(M):
        a, b = M[CIRCLE_S1]["max_abs_theta_dot_rad_s"], M[CIRCLE_S2]["max_abs_theta_dot_rad_s"]
        return (b <= MUCH * a, f"{_fmt(b, 'rad/s')} vs {_fmt(a, 'rad/s')} (ratio {b / a:.2g})",
                {"max_abs_theta_dot_s2": b, "max_abs_theta_dot_s1": a, "ratio": b / a})

    def s2_theta_smoother(M):
        a, b = M[CIRCLE_S1], M[CIRCLE_S2]
        pa, pb = a["peak_theta_ddot_rad_s2"], b["peak_theta_ddot_rad_s2"]
        return (pb < pa, f"peak |theta-ddot| {_fmt(pb)} vs {_fmt(pa)} rad/s^2; total variation of theta-dot "
                         f"{_fmt(b['tv_theta_dot_rad_s'])} vs {_fmt(a['tv_theta_dot_rad_s'])} rad/s",
                {"peak_theta_ddot_s2": pb, "peak_theta_ddot_s1": pa, "tv_theta_dot_s2": b["tv_theta_dot_rad_s"],
                 "tv_theta_dot_s1": a["tv_theta_dot_rad_s"]})

    def s2_wheels(M):
        a, b = M[CIRCLE_S1], M[CIRCLE_S2]
        pa, pb = a["peak_phi_ddot_rad_s2"], b["peak_phi_ddot_rad_s2"]
        return (pb <= MUCH * pa,
                f"peak wheel |phi-ddot| {_fmt(pb)} vs {_fmt(pa)} rad/s^2 (ratio {pb / pa:.2g}); total variation "
                f"of phi-dot {_fmt(b['tv_phi_dot_rad_s'])} vs {_fmt(a['tv_phi_dot_rad_s'])} rad/s "
                f"(ratio {b['tv_phi_dot_rad_s'] / a['tv_phi_dot_rad_s']:.2g})",
                {"peak_phi_ddot_s2": pb, "peak_phi_ddot_s1": pa, "ratio": pb / pa,
                 "tv_phi_dot_s2": b["tv_phi_dot_rad_s"], "tv_phi_dot_s1": a["tv_phi_dot_rad_s"]})

    def max_err(run, bound):
        def ev(M):
            m = M[run]
            e = m["max_position_error_m"]
            return (e < bound, f"{_fmt(e, 'm')} at t = {m['time_of_max_position_error_s']:.2f} s",
                    {"max_position_error_m": e, "time_of_max_position_error_s": m["time_of_max_position_error_s"]})
        return ev

    def v_err_time(M):
        m = M[V_S2]
        te = m["time_of_max_position_error_s"]
        return (abs(te - 10.0) <= AROUND_S, f"t = {te:.2f} s", {"time_of_max_position_error_s": te})

    def v_increasing(M):
        m = M[V_S2]
        ok = all(m[f"{n}_rise"] > 0 and m[f"{n}_drawdown"] <= DRAWDOWN * m[f"{n}_rise"] for n in ("w", "w_arm"))
        return (ok, f"w {_fmt(m['initial_w'])} -> {_fmt(m['final_w'])} (largest drop {_fmt(m['w_drawdown'])}), "
                    f"w_arm {_fmt(m['initial_w_arm'])} -> {_fmt(m['final_w_arm'])} (largest drop "
                    f"{_fmt(m['w_arm_drawdown'])})",
                {k: m[k] for k in ("initial_w", "final_w", "w_drawdown", "initial_w_arm", "final_w_arm",
                                   "w_arm_drawdown")})

    return [
        dict(id="circle.s1.links_in_line", section="IV-A, Fig. 2(a)", runs=[CIRCLE_S1],
             text="Links 2-6 are in a straight line in most of the time (Scheme 1).",
             criterion=f"links 3-6 within {la} of link 2's line for more than {MOST_OF_TIME:.0%} of the task "
                       "(for this arm: theta_3 and theta_5 both near 0 mod pi)",
             paper="most of the time", evaluate=s1_in_line,
             reason="Scheme 1 reaches the stretched configuration later or leaves it earlier here; "
                    + _REASON_PLACEMENT),
        dict(id="circle.s1.singular", section="IV-A, Fig. 2(a),(b)", runs=[CIRCLE_S1],
             text="The manipulator is still at a singular configuration; w_arm is (nearly) zero (Scheme 1).",
             criterion=f"min w_arm < {NEAR_SINGULAR:g} x w_arm(0)", paper="w_arm (nearly) zero",
             evaluate=s1_singular, reason=_REASON_PLACEMENT),
        dict(id="circle.s1.low_manipulability", section="IV-A, Fig. 2(b)", runs=[CIRCLE_S1, CIRCLE_S2],
             text="Both w_arm and w are of low values (Scheme 1).",
             criterion="median over the task of w and of w_arm below Scheme 2's", paper="low values",
             evaluate=s1_low, reason=_REASON_PLACEMENT),
        dict(id="circle.s1.w_nonzero", section="IV-A, Fig. 2(b)", runs=[CIRCLE_S1, CIRCLE_S2],
             text="Even when w_arm is (nearly) zero, w can still be nonzero (though it is quite small).",
             criterion=f"at the instant of min w_arm, w >= {NONZERO_RATIO:g} x w_arm and w below Scheme 2's "
                       "minimum w", paper="w nonzero but small", evaluate=s1_w_nonzero,
             reason="the platform's contribution to w at the singular instant depends on the heading and the "
                    "path direction there; " + _REASON_PLACEMENT),
        dict(id="circle.s1.saltus", section="IV-A, Fig. 3(a)", runs=[CIRCLE_S1],
             text="Saltus [of theta-dot] occurs ... by using Scheme 1.",
             criterion=f"peak joint acceleration |theta-ddot| >= {SALTUS_SPIKE:g} x its median over the task",
             paper="abrupt change of theta-dot", evaluate=s1_saltus, reason=_REASON_PLACEMENT),
        dict(id="circle.s1.saltus_time", section="IV-A, Fig. 3(a)", runs=[CIRCLE_S1],
             text="Saltus occurs at around t = 8 s by using Scheme 1.",
             criterion=f"time of peak |theta-ddot| within {AROUND_S:g} s of 8 s", paper="t ~ 8 s",
             evaluate=s1_saltus_time,
             reason="the saltus is where Scheme 1 passes the arm's singularity; " + _REASON_PLACEMENT),
        dict(id="circle.s1.max_theta_dot", section="IV-A, Fig. 3(a)", runs=[CIRCLE_S1],
             text="[Joint velocities] synthesized by Scheme 1 (i.e., over 1.5 rad/s).",
             criterion="max |theta-dot| > 1.5 rad/s", paper="> 1.5 rad/s", evaluate=s1_peak,
             reason="the peak joint speed is reached while Scheme 1 drives the arm into the stretched "
                    "configuration; how fast it does so depends on the path relative to the robot; "
                    + _REASON_PLACEMENT),
        dict(id="circle.s2.configuration_improved", section="IV-A, Fig. 2(c),(d)", runs=[CIRCLE_S2],
             text="The configuration of the WMSDM is well improved during the end-effector task execution "
                  "(Scheme 2).",
             criterion=f"links 2-6 never in line (within {la}) and never nearly singular "
                       f"(w_arm >= {NEAR_SINGULAR:g} x w_arm(0) throughout)",
             paper="kept away from the singularity", evaluate=away(CIRCLE_S2),
             reason="Scheme 2's damping did not keep the arm off the singular set on this path; "
                    + _REASON_PLACEMENT),
        dict(id="circle.s2.manipulability_improved", section="IV-A, Fig. 2(d)", runs=[CIRCLE_S1, CIRCLE_S2],
             text="The manipulability of the mobile-manipulator system can be improved well ... by setting "
                  "eta = 0.01.",
             criterion="w ends higher than it starts under Scheme 2, and higher than Scheme 1's final w",
             paper="w improved", evaluate=s2_w_improved, reason=_REASON_PLACEMENT),
        dict(id="circle.s2.smooth", section="IV-A, Fig. 3(c)", runs=[CIRCLE_S2],
             text="All joint-velocities vary continuously and smoothly during the task execution (Scheme 2).",
             criterion=f"no saltus: peak |theta-ddot| < {SALTUS_SPIKE:g} x its median",
             paper="continuous and smooth", evaluate=smooth(CIRCLE_S2), reason=_REASON_PLACEMENT),
        dict(id="circle.s2.max_theta_dot", section="IV-A, Fig. 3(c)", runs=[CIRCLE_S2],
             text="The maximum value of joint velocities synthesized by Scheme 2 is less than 0.2 rad/s.",
             criterion="max |theta-dot| < 0.2 rad/s", paper="< 0.2 rad/s", evaluate=s2_max_thd,
             reason=_REASON_PLACEMENT),
        dict(id="circle.s2.much_smaller_than_s1", section="IV-A, Fig. 3(a),(c)", runs=[CIRCLE_S1, CIRCLE_S2],
             text="[Scheme 2's max joint velocity] is much smaller than those synthesized by Scheme 1.",
             criterion=f"max |theta-dot| of Scheme 2 <= {MUCH:g} x Scheme 1's", paper="much smaller (< 0.2 vs > 1.5)",
             evaluate=s2_much_smaller, reason=_REASON_PLACEMENT),
        dict(id="circle.s2.theta_smoother", section="IV-A, Fig. 3(b),(d)", runs=[CIRCLE_S1, CIRCLE_S2],
             text="The resultant theta profiles are smoother than those synthesized by Scheme 1.",
             criterion="peak |theta-ddot| of Scheme 2 below Scheme 1's", paper="smoother",
             evaluate=s2_theta_smoother, reason=_REASON_PLACEMENT),
        dict(id="circle.s2.wheels_smoother", section="IV-A, Fig. 4", runs=[CIRCLE_S1, CIRCLE_S2],
             text="The profiles of driving wheel angular speed and angle synthesized by Scheme 2 are much "
                  "smoother than those by Scheme 1.",
             criterion=f"peak wheel acceleration |phi-ddot| of Scheme 2 <= {MUCH:g} x Scheme 1's (total "
                       "variation of phi-dot reported alongside)",
             paper="much smoother", evaluate=s2_wheels,
             reason="the platform does most of the circle's large motion under both schemes, so the wheel "
                    "profiles are dominated by the path, not by the arm's singularity; " + _REASON_PLACEMENT),
        dict(id="circle.s2.max_error", section="IV-A, Fig. 4 text", runs=[CIRCLE_S2],
             text="The positioning error synthesized by Scheme 2 is tiny, with its maximum value less than "
                  "2.5e-6 m.", criterion="max |r_d - g(p)| < 2.5e-6 m", paper="< 2.5e-6 m",
             evaluate=max_err(CIRCLE_S2, 2.5e-6),
             reason="the error is set by lambda_p, the path's speed and the integration step (dt)"),
        dict(id="v.s2.away_from_singularity", section="IV-B, Fig. 5(a)", runs=[V_S2],
             text="The joint configuration is adjusted and kept away from singular configurations.",
             criterion=f"links 2-6 never in line (within {la}) and never nearly singular "
                       f"(w_arm >= {NEAR_SINGULAR:g} x w_arm(0) throughout)",
             paper="away from singularities", evaluate=away(V_S2),
             reason="MODEL.md's V geometry (60 deg opening, symmetric about the initial heading) is a choice; "
                    "the paper does not print the V's directions"),
        dict(id="v.s2.smooth", section="IV-B, Fig. 5(b)", runs=[V_S2],
             text="The resolved variables are all continuous and smooth throughout the end-effector task "
                  "execution.", criterion=f"no saltus: peak |theta-ddot| < {SALTUS_SPIKE:g} x its median",
             paper="continuous and smooth", evaluate=smooth(V_S2),
             reason="MODEL.md's V (rest-to-rest on each segment) is a choice; the paper's corner may differ"),
        dict(id="v.s2.max_error", section="IV-B, Fig. 5(c)", runs=[V_S2],
             text="The positioning error epsilon, with its maximum value less than 2.5e-5 m.",
             criterion="max |r_d - g(p)| < 2.5e-5 m", paper="< 2.5e-5 m", evaluate=max_err(V_S2, 2.5e-5),
             reason="the error is set by lambda_p, the path's speed and the integration step (dt)"),
        dict(id="v.s2.error_at_turn", section="IV-B, Fig. 5(c)", runs=[V_S2],
             text="The maximum positioning error occurs when the end-effector moves to the turning point of "
                  "the V-shaped path at around t = 10 s.",
             criterion=f"time of max |r_d - g(p)| within {AROUND_S:g} s of 10 s", paper="t ~ 10 s",
             evaluate=v_err_time,
             reason="MODEL.md's V is rest-to-rest on each segment (sin^2 scaling, T = D/2): the end-effector "
                    "stops for an instant at the corner, so the commanded velocity is zero there and nothing "
                    "excites the error at t = 10 s; a paper path that turns the corner at speed (a velocity "
                    "jump) would put the error peak there"),
        dict(id="v.s2.manipulability_increasing", section="IV-B, Fig. 5(d)", runs=[V_S2],
             text="The manipulability measures of the six-DOF manipulator and the whole system ... are "
                  "increasing throughout the task duration.",
             criterion=f"w and w_arm end higher than they start and never drop more than {DRAWDOWN:.0%} of "
                       "their rise below their running maximum",
             paper="increasing throughout", evaluate=v_increasing,
             reason="MODEL.md's V geometry is a choice; the paper does not print the V's directions"),
    ]


def claim_ids() -> list[str]:
    """The ids of every claim, in report order."""
    return [s["id"] for s in _claim_specs()]


def evaluate_claims(runs: Mapping[str, SimulationResult], kin: Kinematics) -> list[Claim]:
    """Evaluate every claim on the runs (by name: ``circle_scheme1``, ``circle_scheme2``, ``v_scheme2``).

    A claim whose run is missing or stopped early does not hold, with that as its reason.
    """
    M = {name: measure(kin, res) for name, res in runs.items()}
    out: list[Claim] = []
    for s in _claim_specs():
        evaluate: Callable[[dict[str, dict[str, Any]]], tuple[bool, str, dict[str, Any]]] = s["evaluate"]
        base = dict(id=s["id"], section=s["section"], text=s["text"], criterion=s["criterion"],
                    paper_value=s["paper"], runs=list(s["runs"]))
        missing = [r for r in s["runs"] if r not in runs or len(runs[r].t) < 2]
        if missing:
            out.append(Claim(**base, measured_value="not measured", holds=False,
                             reason=f"run(s) {', '.join(missing)} not available"))
            continue
        holds, text, numbers = evaluate(M)
        holds = bool(holds)
        reason = "" if holds else s["reason"]
        stopped = [r for r in s["runs"] if not runs[r].complete]
        if stopped:
            holds = False
            reason = f"run(s) {', '.join(stopped)} stopped early: {runs[stopped[0]].events.get('error')}"
        out.append(Claim(**base, measured_value=text, holds=holds, reason=reason, measured=numbers))
    return out


# -- outputs ------------------------------------------------------------------------------------
def criteria_constants() -> dict[str, float]:
    """The thresholds the criteria use (fixed in advance, never tuned to the results)."""
    return {"LINE_ANGLE_DEG": LINE_ANGLE_DEG, "MOST_OF_TIME": MOST_OF_TIME, "NEAR_SINGULAR": NEAR_SINGULAR,
            "SALTUS_SPIKE": SALTUS_SPIKE, "AROUND_S": AROUND_S, "MUCH": MUCH, "DRAWDOWN": DRAWDOWN,
            "NONZERO_RATIO": NONZERO_RATIO}


def write_claims_json(path: str | Path, claims: list[Claim], *, params: dict[str, Any],
                      wall_time_s: float | None = None) -> Path:
    """Write ``claims.json``: the claims, a summary, the run parameters and the criteria constants.

    Raises:
        OutputError: the file cannot be written.
    """
    from . import __version__

    n_hold = sum(c.holds for c in claims)
    doc = {"version": __version__, "params": params, "wall_time_s": wall_time_s,
           "criteria": criteria_constants(),
           "summary": {"total": len(claims), "holds": n_hold, "does_not_hold": len(claims) - n_hold},
           "claims": [c.to_dict() for c in claims]}
    p = Path(path)
    try:
        p.write_text(json.dumps(_jsonable(doc), indent=2) + "\n")
    except OSError as exc:
        raise OutputError(f"cannot write {str(p)!r}: {exc}") from exc
    return p


def _md(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def claims_table_md(claims: list[Claim]) -> str:
    """The claims as a Markdown table (id, paper, measured, holds)."""
    rows = ["| claim | paper | measured | holds |", "| --- | --- | --- | --- |"]
    for c in claims:
        rows.append(f"| `{c.id}` ({c.section}): {_md(c.text)} | {_md(c.paper_value)} | {_md(c.measured_value)} "
                    f"| {'yes' if c.holds else '**no**'} |")
    return "\n".join(rows)


def write_report(path: str | Path, claims: list[Claim], *, params: dict[str, Any],
                 run_rows: list[dict[str, Any]], figures: Mapping[str, Path], wall_time_s: float,
                 timings: Mapping[str, float]) -> Path:
    """Write ``report.md``: run parameters, the runs, the claims table, why some do not hold, figures.

    Raises:
        OutputError: the file cannot be written.
    """
    n_hold = sum(c.holds for c in claims)
    L: list[str] = ["# Reproduction of the WDCMM paper's section IV", ""]
    L += [f"{n_hold} of {len(claims)} claims hold. Wall time of `reproduce`: **{wall_time_s:.1f} s** "
          f"(all runs done after {timings.get('simulations_s', float('nan')):.1f} s on {params.get('workers')} "
          f"worker process(es); figure jobs {timings.get('figures_s', 0.0):.1f} s of work, overlapping the "
          f"runs; claims {timings.get('claims_s', float('nan')):.2f} s). Generated {params.get('date', '?')} "
          f"on {params.get('cores', '?')} core(s), Python {params.get('python', '?')}.", ""]
    L += ["## Run parameters", ""]
    L += [f"- robot: `{params.get('robot')}` (shared/MODEL.md); integrator `{params.get('integrator')}`, "
          f"dt = {params.get('dt_s')} s; package version {params.get('version')}",
          "- Scheme 1: formulation `scheme1` (eq. (4) with nu = 6, eta = 0, lambda_p = 20, "
          "Lambda = diag(0, 0, 1, ..., 1)); Scheme 2: formulation `wdcmm` (same, eta = 0.01) - Table I",
          "- circle: R = 1.2 m, plane tilted pi/24 about world x, D = 30 s, theta(0) = [pi/12, 5pi/12, pi/3, "
          "pi/2, pi/2, 0], phi(0) = 7pi/8, C(0) = (0, 0); starts at the initial end-effector position, centre "
          "r0 - [R, 0, 0] (MODEL.md choice)",
          "- V: two 3.5 m segments in a horizontal plane, D = 20 s, rest-to-rest on each half (T = 10 s), "
          "opening 60 deg symmetric about phi(0) = pi/3, theta(0) = [pi/6, pi/2, pi/3, -pi/2, -pi/2, 0] "
          "(MODEL.md choice)",
          "- time scaling s(t) = sin^2(pi t / (2 T)) (MODEL.md)", ""]
    L += ["## Runs", "",
          "| run | scheme | steps | sim time [s] | max error [m] | max abs theta-dot [rad/s] | "
          "max abs phi-dot [rad/s] | min w_arm | w: start -> end | complete |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in run_rows:
        m = r["metrics"]
        L.append(f"| `{r['name']}` | {r['scheme']} | {m.get('steps')} | {r['seconds']:.2f} | "
                 f"{_fmt(m.get('max_position_error_m', float('nan')))} | "
                 f"{_fmt(m.get('max_abs_theta_dot_rad_s', float('nan')))} | "
                 f"{_fmt(m.get('max_abs_phi_dot_rad_s', float('nan')))} | {_fmt(m.get('min_w_arm', float('nan')))} | "
                 f"{_fmt(m.get('initial_w', float('nan')))} -> {_fmt(m.get('final_w', float('nan')))} | "
                 f"{'yes' if m.get('complete') else '**no**'} |")
    L += ["", "## Claims (paper section IV) against the measurements", "", claims_table_md(claims), ""]
    L += ["### Criteria", ""]
    L += [f"- `{c.id}`: {_md(c.criterion)}" for c in claims]
    L += ["", "## Discussion", ""]
    fails = [c for c in claims if not c.holds]
    if fails:
        L += ["Claims that do not hold here, and why they may differ from the paper:", ""]
        L += [f"- `{c.id}`: measured {_md(c.measured_value)} (paper: {_md(c.paper_value)}). "
              f"{_md(c.reason[:1].upper() + c.reason[1:])}." for c in fails]
        L.append("")
    else:
        L += ["Every claim holds.", ""]
    rows = {r["name"]: r["metrics"] for r in run_rows}
    if V_S1 in rows and V_S2 in rows and rows[V_S1].get("steps", 0) > 1:
        a, b = rows[V_S1], rows[V_S2]
        L += [f"The V path under Scheme 1 (`{V_S1}`, not shown in the paper) shows the problem Scheme 2 "
              f"remedies there too: max |theta-dot| {_fmt(a['max_abs_theta_dot_rad_s'], 'rad/s')} (Scheme 2: "
              f"{_fmt(b['max_abs_theta_dot_rad_s'], 'rad/s')}), min w_arm {_fmt(a['min_w_arm'])} (Scheme 2: "
              f"{_fmt(b['min_w_arm'])}), peak rate of change of qdot {_fmt(a['saltus_rad_s2'], 'rad/s^2')} "
              f"(Scheme 2: {_fmt(b['saltus_rad_s2'], 'rad/s^2')}).", ""]
    L += ["The thresholds of the criteria are fixed in `wdcmm_qp/claims.py` before looking at the runs and "
          "are never adjusted to make a claim hold. The paper's numbers are read from its text; its "
          "figures' exact placement of the circle and the V are not printed, so MODEL.md fixes them "
          "(marked as choices) - claims about *when* something happens are the most sensitive to that.", ""]
    if figures:
        L += ["## Figures", ""]
        for key, p in figures.items():
            L += [f"### {key}", "", f"![{key}]({Path(p).name})", ""]
    p = Path(path)
    try:
        p.write_text("\n".join(L) + "\n")
    except OSError as exc:
        raise OutputError(f"cannot write {str(p)!r}: {exc}") from exc
    return p
