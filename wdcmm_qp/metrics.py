"""Run metrics. All computed from the recorded arrays of a simulation.

* position error ``e(t) = |r_d(t) - g(p(t))|`` [m]: max, RMS, time of max;
* max |theta-dot| over all arm joints and max |phi-dot| over both wheels [rad/s], and their times;
* ``saltus``: the largest step-to-step change of qdot per unit time,
  ``max_k max_i |qdot_i(t_{k+1}) - qdot_i(t_k)| / (t_{k+1} - t_k)`` [rad/s^2] (the paper's "abrupt
  change" of section IV-A);
* min / final w and w_arm, and whether w (and w_arm) rise over the task (final > initial).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def nonfinite_metrics(m: dict[str, Any]) -> list[str]:
    """The names of the float entries of ``m`` that are NaN or +-inf (a run that left the range of doubles)."""
    return [k for k, v in m.items() if isinstance(v, (float, np.floating)) and not np.isfinite(v)]


def compute_metrics(t: np.ndarray, qdot: np.ndarray, r: np.ndarray, r_d: np.ndarray, w: np.ndarray,
                    w_arm: np.ndarray) -> dict[str, Any]:
    """Metrics of one run (see module docstring); keys carry their unit."""
    out: dict[str, Any] = {"steps": int(len(t))}
    if len(t) == 0:
        return out
    err = np.linalg.norm(r_d - r, axis=1)
    k = int(np.argmax(err))
    out["max_position_error_m"] = float(err[k])
    out["time_of_max_position_error_s"] = float(t[k])
    out["rms_position_error_m"] = float(np.sqrt(np.mean(err**2)))
    th = np.abs(qdot[:, 2:])
    kt = int(np.argmax(th.max(axis=1)))
    out["max_abs_theta_dot_rad_s"] = float(th[kt].max())
    out["time_of_max_abs_theta_dot_s"] = float(t[kt])
    ph = np.abs(qdot[:, :2])
    kp = int(np.argmax(ph.max(axis=1)))
    out["max_abs_phi_dot_rad_s"] = float(ph[kp].max())
    out["time_of_max_abs_phi_dot_s"] = float(t[kp])
    if len(t) > 1:
        rate = np.abs(np.diff(qdot, axis=0)).max(axis=1) / np.diff(t)
        ks = int(np.argmax(rate))
        out["saltus_rad_s2"] = float(rate[ks])
        out["time_of_saltus_s"] = float(t[ks])
        th_rate = np.abs(np.diff(qdot[:, 2:], axis=0)).max(axis=1) / np.diff(t)
        out["saltus_theta_rad_s2"] = float(th_rate.max())
    for name, v in (("w", w), ("w_arm", w_arm)):
        out[f"min_{name}"] = float(v.min())
        out[f"time_of_min_{name}_s"] = float(t[int(np.argmin(v))])
        out[f"initial_{name}"] = float(v[0])
        out[f"final_{name}"] = float(v[-1])
        out[f"{name}_rises"] = bool(v[-1] > v[0])
    return out
