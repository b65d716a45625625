"""What an acceleration-level formulation declares, validated when it is loaded.

Layout (``formulations/acc_*.toml``)::

    law = "acc_wdcmm"            # closed form (acc_derivation.md eq. (A5)); "acc_qp": its QP (A7)
    [parameters]
    nu = 6.0                     # null-space gain of the self-motion target [-] (as in eq. (4))
    eta = 0.01                   # damping coefficient [-]
    Lambda = "arm"               # diag of Lambda
    [acceleration]
    kp = 400.0                   # task position gain K_p [1/s^2]
    kv = 40.0                    # task velocity gain K_v [1/s]
    kn = 10.0                    # self-motion relaxation rate k_n [1/s]

``acc_qp`` formulations may add ``[solver]``, ``[fallback]``, ``[certificate]`` (as for the
velocity-level QP) and ``[limits]`` with ``acceleration`` (the box ``|q''| <= a_max`` [rad/s^2]),
``wheel_velocity`` and ``joint_velocity`` (imposed on ``q' + q'' dt`` [rad/s]). Any other table
(checked by :class:`~wdcmm_qp.formulation.Formulation`) or key, a missing gain, and a gain that
is not a finite number > 0 are errors. ``lambda_p`` is not a parameter here: the task feedback is
``kp``, ``kv``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .errors import ConfigError
from .infra.suggest import did_you_mean

if TYPE_CHECKING:
    from .formulation import Formulation

#: The acceleration-level laws: the closed form and its QP.
ACCELERATION_LAWS = ("acc_wdcmm", "acc_qp")
GAIN_KEYS = ("kp", "kv", "kn")
LIMIT_KEYS = ("acceleration", "wheel_velocity", "joint_velocity")


@dataclass(frozen=True)
class Gains:
    """Gains of the acceleration-level law (acc_derivation.md eq. (A2), (A4)).

    Attributes:
        kp: task position gain K_p [1/s^2]. kv: task velocity gain K_v [1/s].
        kn: rate k_n at which the velocity relaxes to eq. (4)'s distribution of the current task
            velocity [1/s].
    """

    kp: float
    kv: float
    kn: float

    def __post_init__(self) -> None:
        for key, unit in (("kp", "1/s^2"), ("kv", "1/s"), ("kn", "1/s")):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"[acceleration] {key} must be a finite number > 0 [{unit}], got {v!r}",
                                  name=f"acceleration.{key}", value=v)
            object.__setattr__(self, key, float(v))

    def to_dict(self) -> dict[str, float]:
        return {"kp": self.kp, "kv": self.kv, "kn": self.kn}


def parse_gains(table: Any) -> Gains:
    """:class:`Gains` from an ``[acceleration]`` table: exactly kp, kv, kn."""
    if not isinstance(table, dict):
        raise ConfigError(f"an acceleration-level formulation needs an [acceleration] table with {list(GAIN_KEYS)}, "
                          f"got {table!r}", name="acceleration", value=table)
    unknown = sorted(set(table) - set(GAIN_KEYS))
    if unknown:
        raise ConfigError(f"unknown [acceleration] keys {unknown}{did_you_mean(unknown[0], GAIN_KEYS)}; known: "
                          f"{list(GAIN_KEYS)}", name="acceleration",
                          value=unknown)
    missing = [k for k in GAIN_KEYS if k not in table]
    if missing:
        raise ConfigError(f"[acceleration] is missing {missing} (gains [1/s^2], [1/s], [1/s])", name="acceleration",
                          value=missing)
    return Gains(**{k: table[k] for k in GAIN_KEYS})


def check_limits(table: Any) -> None:
    """The ``[limits]`` an acceleration-level QP takes (module docstring); bounds checked by the QP layer."""
    if not isinstance(table, dict):
        raise ConfigError(f"[limits] must be a table, got {table!r}", name="limits", value=table)
    unknown = sorted(set(table) - set(LIMIT_KEYS))
    if unknown:
        raise ConfigError(f"limits {unknown} are not available at the acceleration level; known: {list(LIMIT_KEYS)}",
                          name="limits", value=unknown)
    a = table.get("acceleration")
    if a is not None and a is not False:
        vals = a if isinstance(a, (list, tuple)) else [a]
        for v in vals:
            if isinstance(v, (int, float)) and not isinstance(v, bool) and v == 0:
                raise ConfigError("[limits] acceleration = 0: with a zero bound the velocity can never change, so a "
                                  "non-zero start velocity can never be brought to the task's (infeasible); give a "
                                  "bound > 0 [rad/s^2]", name="limits.acceleration", value=a)


def check_formulation(form: Formulation) -> Gains:
    """Validate an acceleration-level formulation's ``[acceleration]`` and ``[limits]``; return its gains
    (which tables a law reads is checked by :class:`~wdcmm_qp.formulation.Formulation` itself).

    Raises:
        ConfigError: an unknown key, a missing or bad gain, a limit this level does not take.
    """
    if "limits" in form.tables:
        check_limits(form.tables["limits"])
    return parse_gains(form.tables.get("acceleration"))
