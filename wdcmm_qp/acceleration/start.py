"""The initial velocity of a second-order run, validated before any step."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ConfigError


def check_start_velocity(qdot0: Any, n_q: int, *, limits: Any = None) -> np.ndarray:
    """``qdot0`` as a (2+n,) array [rad/s] (None: at rest).

    Args:
        qdot0: [phidot_l, phidot_r, thetadot_1..n] [rad/s], or None.
        n_q: 2 + n.
        limits: the law's :class:`~wdcmm_qp.qp.limits.LimitSet`, if any: the start velocity must lie
            in its velocity limits (a bounded acceleration cannot bring it back inside at once, and a
            recorded velocity outside its box would break the run's promise).

    Raises:
        ConfigError: wrong length, a non-number or non-finite entry, or a start outside the limits.
    """
    if qdot0 is None:
        return np.zeros(n_q)
    try:
        v = np.array(qdot0, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"qdot0 must be {n_q} numbers [rad/s], got {qdot0!r}", name="qdot0", value=qdot0) from exc
    if v.shape != (n_q,):
        raise ConfigError(f"qdot0 has shape {v.shape} but the robot has 2+n = {n_q} coordinates "
                          "[phidot_l, phidot_r, thetadot_1..n]", name="qdot0", value=v.tolist())
    if not np.all(np.isfinite(v)):
        raise ConfigError(f"qdot0 must be finite, got {v.tolist()}", name="qdot0", value=v.tolist())
    if limits is not None and (limits.wheel_vmax is not None or limits.joint_vmax is not None):
        _, vmax = limits.velocity_box()
        over = np.abs(v) - vmax
        if np.any(over > 0):
            i = int(np.argmax(over))
            raise ConfigError(f"qdot0[{i}] = {v[i]:.6g} rad/s lies outside its velocity limit {vmax[i]:.6g} rad/s",
                              name="qdot0", value=float(v[i]))
    return v
