"""A linearised manipulability damper: singularity avoidance that still works when bounds bind.

The arm's manipulability ``w_arm = det(J_arm J_arm^T)`` may fall, but never faster than a rate that
vanishes at a floor (in the spirit of the velocity dampers of NEO, Haviland and Corke 2021)::

    d w_arm / dt = xi_arm^T qdot  >=  -gain (w_arm - floor w_arm(0))                      (D)

with ``xi_arm = d w_arm / dq`` (CasADi, :class:`~wdcmm_qp.kinematics.KinematicState`), ``floor`` a
fraction of the arm's manipulability at the start of the run and ``gain`` [1/s]. In continuous time
(D) keeps ``w_arm >= floor w_arm(0)`` (Gronwall); above the floor it only limits how fast w_arm may
drop. Sampled (the row holds at each RK4 stage, w_arm curves between them) it can overshoot the
floor by the discretisation error (measured: 7.8e-5 w_arm(0) at floor 0.9, gain 1, dt = 0.01 s on
the 30 s circle), so the row aims at the floor raised by a margin, ``floor + min(MARGIN, (1 -
floor) / 2)`` times w_arm(0) (a discrete-time barrier with margin); the floor itself then holds at
every recorded sample while the overshoot stays below the margin (docs/certificates.md). It is
one linear inequality row on qdot, added to the QP of any objective::

    [damper]
    floor = 0.5     # fraction of w_arm(0) [-], in [0, 1)
    gain = 1.0      # [1/s]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..infra.suggest import checked_keywords, did_you_mean
from ..kinematics import KinematicState

#: Margin of the barrier above the floor, as a fraction of w_arm(0) [-] (module docstring).
MARGIN = 1e-3


@checked_keywords
@dataclass
class ManipulabilityDamper:
    """Constraint (D) of the module docstring. ``w_arm0`` is taken at the first step of a run."""

    floor: float = 0.5
    gain: float = 1.0
    w_arm0: float | None = None

    def row(self, ks: KinematicState) -> tuple[np.ndarray, float]:
        """``(a, lower)``: the constraint ``a^T qdot >= lower`` at this state."""
        if ks.xi_arm is None:
            raise ConfigError("the manipulability damper needs xi_arm from the kinematics", name="xi_arm",
                              value=None)
        if self.w_arm0 is None:
            self.w_arm0 = ks.w_arm
        target = self.floor + min(MARGIN, (1.0 - self.floor) / 2)
        return np.asarray(ks.xi_arm, dtype=float), -self.gain * (ks.w_arm - target * self.w_arm0)

    def reset(self) -> None:
        """Forget w_arm(0) (a new run starts)."""
        self.w_arm0 = None

    def to_dict(self) -> dict[str, Any]:
        return {"floor": self.floor, "gain": self.gain}


def parse_damper(table: Any) -> ManipulabilityDamper | None:
    """A :class:`ManipulabilityDamper` from a formulation's ``[damper]`` table (None: off).

    Raises:
        ConfigError: not a table, unknown key, floor outside [0, 1), gain not finite and > 0.
    """
    if table is None or table is False:
        return None
    if not isinstance(table, dict):
        raise ConfigError(f"[damper] must be a table {{floor, gain}}, got {table!r}", name="damper", value=table)
    unknown = set(table) - {"floor", "gain"}
    if unknown:
        raise ConfigError(f"unknown [damper] keys {sorted(unknown)}{did_you_mean(min(unknown), ['floor', 'gain'])}; "
                          "known: ['floor', 'gain']", name="damper",
                          value=sorted(unknown))
    floor, gain = table.get("floor", 0.5), table.get("gain", 1.0)
    for key, v, ok in (("floor", floor, lambda x: 0.0 <= x < 1.0), ("gain", gain, lambda x: x > 0.0)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not ok(v):
            what = "in [0, 1)" if key == "floor" else "> 0 [1/s]"
            raise ConfigError(f"[damper] {key} must be a finite number {what}, got {v!r}", name=f"damper.{key}",
                              value=v)
    return ManipulabilityDamper(float(floor), float(gain))
