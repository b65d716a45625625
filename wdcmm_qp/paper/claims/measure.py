"""Measurements the claims use beyond :mod:`wdcmm_qp.metrics`, all from the recorded arrays.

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

from typing import Any

import numpy as np

from ...kinematics import Kinematics
from ...result import SimulationResult
from .base import LINE_ANGLE_DEG, NEAR_SINGULAR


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
