"""The ``[mpc]`` table of a predictive formulation (``law = "mpc"``), validated when it is loaded.

Layout (``formulations/*_mpc_limits.toml``; the QP it builds: formulations/mpc_derivation.md)::

    law = "mpc"
    [parameters]                 # eq. (4)'s nu, eta, Lambda ("limits": 1 / each velocity limit): the
                                 # secondary objective; lambda_p: the per-step fallback's
    [mpc]
    horizon = 4.0                # prediction horizon T [s]
    control_interval = 0.05      # hold h of each planned control (zero-order hold) [s]
    replan_period = 0.05         # time between replans [s], a multiple of control_interval
    fine_horizon = 0.25          # the first part of the horizon, on control_interval [s] (default: all of it)
    coarse_interval = 0.25       # the intervals after it [s] (default: control_interval)
    tracking = 1.0e4             # weight w_r of the end-effector position error at the nodes [1/s^2]
    eta_floor = 1.0e-3           # the damping weight is max(eta, eta_floor) Lambda [-] (Scheme 1: eta = 0)
    regularization = 1.0e-8      # proximal weight rho on the step from the linearisation point [-]
    floor = 0.5                  # w_arm >= floor w_arm(0) at every node [-] (0: none)
    floor_margin = 0.02          # imposed as floor (1 + floor_margin) at the nodes [-]
    sqp_iterations = 3           # at most this many SQP iterations a replan (1: real-time iteration)
    sqp_tolerance = 1e-6         # stop when max |u step| <= this [rad/s]
    solver = "piqp"              # the structured QP's solver: "piqp" or "osqp"
    max_iter = 100               # the solver's iteration cap a QP
    [limits]                     # the velocity box, as for the QP laws (wheel_velocity, joint_velocity)

Every key is checked (a misspelt one is refused, naming it), numbers are finite and in range, the
times fit together (horizon and replan period multiples of the control interval).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .errors import ConfigError

if TYPE_CHECKING:
    from .formulation import Formulation

#: The ``[limits]`` keys the predictive law takes (a velocity box, the same for every node).
LIMIT_KEYS = ("wheel_velocity", "joint_velocity")
#: Relative tolerance of "a multiple of the control interval".
MULTIPLE_RTOL = 1e-9


class MpcSpec(BaseModel):
    """The predictive law's settings (module docstring; units in brackets).

    Attributes:
        horizon: prediction horizon T [s]. control_interval: hold h [s]. replan_period: [s].
        fine_horizon: [s] (None: the whole horizon). coarse_interval: [s] (None: control_interval).
        tracking: w_r [1/s^2]. eta_floor: [-]. regularization: rho [-].
        floor: [-]. floor_margin: [-]. sqp_iterations: cap [-]. sqp_tolerance: [rad/s].
        solver: ``"piqp"`` or ``"osqp"``. max_iter: the solver's iteration cap [-].
    """

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)

    horizon: float = Field(gt=0, allow_inf_nan=False)
    control_interval: float = Field(gt=0, allow_inf_nan=False)
    replan_period: float = Field(gt=0, allow_inf_nan=False)
    fine_horizon: float | None = Field(default=None, gt=0, allow_inf_nan=False)
    coarse_interval: float | None = Field(default=None, gt=0, allow_inf_nan=False)
    tracking: float = Field(default=1.0e4, gt=0, allow_inf_nan=False)
    eta_floor: float = Field(default=1.0e-3, ge=0, allow_inf_nan=False)
    regularization: float = Field(default=1.0e-8, ge=0, allow_inf_nan=False)
    floor: float = Field(default=0.5, ge=0, lt=1, allow_inf_nan=False)
    floor_margin: float = Field(default=0.02, ge=0, lt=1, allow_inf_nan=False)
    sqp_iterations: int = Field(default=3, ge=1, le=50)
    sqp_tolerance: float = Field(default=1e-6, gt=0, allow_inf_nan=False)
    solver: Literal["piqp", "osqp"] = "piqp"
    max_iter: int = Field(default=100, ge=1, le=100_000)

    @model_validator(mode="before")
    @classmethod
    def _ints_as_floats(cls, data: Any) -> Any:
        """TOML writes ``horizon = 4``: accept integers for the float keys (strict mode otherwise refuses)."""
        if isinstance(data, dict):
            floats = {"horizon", "control_interval", "replan_period", "fine_horizon", "coarse_interval", "tracking",
                      "eta_floor", "regularization", "floor", "floor_margin", "sqp_tolerance"}
            return {k: float(v) if k in floats and isinstance(v, int) and not isinstance(v, bool) else v
                    for k, v in data.items()}
        return data

    @model_validator(mode="after")
    def _times_fit(self) -> MpcSpec:
        h, fine = self.control_interval, self.fine
        for key, v, of, what in (("fine_horizon", fine, h, "control_interval"),
                                 ("replan_period", self.replan_period, h, "control_interval")):
            m = round(v / of)
            if m < 1 or abs(v - m * of) > MULTIPLE_RTOL * v:
                raise ConfigError(f"[mpc] {key} = {v!r} s must be a whole multiple of {what} = {of!r} s",
                                  name=f"mpc.{key}", value=v)
        if fine > self.horizon * (1 + MULTIPLE_RTOL):
            raise ConfigError(f"[mpc] fine_horizon = {fine!r} s is longer than the horizon {self.horizon!r} s",
                              name="mpc.fine_horizon", value=fine)
        rest, c = self.horizon - fine, self.coarse
        m = round(rest / c)
        if abs(rest - m * c) > MULTIPLE_RTOL * self.horizon:
            key = "horizon" if self.fine_horizon is None and self.coarse_interval is None else "coarse_interval"
            raise ConfigError(f"[mpc] {key}: horizon - fine_horizon = {rest!r} s must be a whole multiple of the "
                              f"{'coarse' if key != 'horizon' else 'control'} interval {c!r} s", name=f"mpc.{key}",
                              value=getattr(self, key))
        if self.replan_period > fine * (1 + MULTIPLE_RTOL):
            raise ConfigError(f"[mpc] replan_period = {self.replan_period!r} s is longer than the fine part of the "
                              f"horizon ({fine!r} s)", name="mpc.replan_period", value=self.replan_period)
        return self

    @property
    def fine(self) -> float:
        """The fine part of the horizon [s]."""
        return self.horizon if self.fine_horizon is None else self.fine_horizon

    @property
    def coarse(self) -> float:
        """The interval after the fine part [s]."""
        return self.control_interval if self.coarse_interval is None else self.coarse_interval

    def intervals(self) -> list[float]:
        """The N interval lengths of the horizon [s], fine then coarse."""
        n_fine = round(self.fine / self.control_interval)
        n_coarse = round((self.horizon - self.fine) / self.coarse)
        return [self.control_interval] * n_fine + [self.coarse] * n_coarse

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump()


def parse_mpc(table: Any) -> MpcSpec:
    """:class:`MpcSpec` from an ``[mpc]`` table.

    Raises:
        ConfigError: a missing table, an unknown key, a bad value (``name`` is ``"mpc.<key>"``).
    """
    if not isinstance(table, dict):
        raise ConfigError(f"a predictive formulation needs an [mpc] table (horizon, control_interval, replan_period "
                          f"[s]), got {table!r}", name="mpc", value=table)
    try:
        return MpcSpec(**table)
    except ValidationError as exc:
        err = exc.errors()[0]
        cause = (err.get("ctx") or {}).get("error")
        if isinstance(cause, ConfigError):
            raise cause from None
        key = ".".join(str(p) for p in err.get("loc", ()))
        what = "unknown key" if err.get("type") == "extra_forbidden" else err.get("msg")
        known = f"; known: {list(MpcSpec.model_fields)}" if err.get("type") == "extra_forbidden" else ""
        raise ConfigError(f"[mpc] {key}: {what}, got {err.get('input')!r}{known}", name=f"mpc.{key}",
                          value=err.get("input")) from None


def check_limits(table: Any) -> None:
    """The predictive law's ``[limits]``: both velocity limits, nothing else (the box of every node)."""
    if not isinstance(table, dict):
        raise ConfigError(f"a predictive formulation needs a [limits] table with {list(LIMIT_KEYS)}, got {table!r}",
                          name="limits", value=table)
    unknown = sorted(k for k, v in table.items() if k not in LIMIT_KEYS and v is not False)
    if unknown:
        raise ConfigError(f"limits {unknown} are not available to the predictive law; known: {list(LIMIT_KEYS)}",
                          name=f"limits.{unknown[0]}", value=table[unknown[0]])
    missing = [k for k in LIMIT_KEYS if table.get(k) in (None, False)]
    if missing:
        raise ConfigError(f"the predictive law needs both velocity limits; [limits] lacks {missing}",
                          name=f"limits.{missing[0]}", value=None)
    if table["joint_velocity"] == "urdf":
        return
    for key in LIMIT_KEYS:
        vals = table[key] if isinstance(table[key], list) else [table[key]]
        for v in vals:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"[limits] {key} must be finite numbers > 0 [rad/s], got {table[key]!r}",
                                  name=f"limits.{key}", value=table[key])


def check_formulation(form: Formulation) -> MpcSpec:
    """Validate a predictive formulation's ``[mpc]`` and ``[limits]``; return its spec."""
    spec = parse_mpc(form.tables.get("mpc"))
    check_limits(form.tables.get("limits"))
    return spec
