"""One validated run configuration: :class:`RunConfig`, built by :func:`make_run_config` only.

A run is a robot, a formulation with its parameter overrides, a trajectory with its
parameters, an integrator with its step and tolerances, and the QP layer's solver options.
Every entry point builds it the same way: the Python API (:func:`wdcmm_qp.simulate`), the
commands ``simulate``, ``sweep``, ``reproduce`` and ``qp-experiment``, the sweep's cells and the
paper's runs. So a value is checked once, by one rule, before any output is written::

    cfg = make_run_config("wmsdm", "wdcmm_qp", "circle", params={"eta": 0.05},
                          task_params={"duration": 10}, dt=0.01, law_options={"solver": "daqp"})
    res = wdcmm_qp.simulate(cfg)             # the same as the separate arguments

Each list of allowed names has one owner: the formulation parameters
:data:`wdcmm_qp.formulation.PARAMETERS`, the integrators :data:`INTEGRATORS` (here; the simulator
implements them), the solver options :data:`LAW_OPTIONS` (here; the QP law reads them), the
trajectory names :func:`wdcmm_qp.trajectories.make_trajectory`.

A bad value is a :class:`~wdcmm_qp.errors.ConfigError` naming the field and the value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    InstanceOf,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from .budget import MAX_STEPS, check_cap, check_step_count
from .errors import ConfigError
from .formulation import ACCELERATION_LAWS, ACCELERATION_PARAMETERS, PARAMETERS, Formulation, load_formulation
from .infra.suggest import did_you_mean
from .robot import Robot, load_robot
from .trajectories import Trajectory, make_trajectory

INTEGRATORS = ("rk4", "RK45", "DOP853", "Radau", "LSODA")
"""Fixed-step classical RK4, or a scipy ``solve_ivp`` method (see :mod:`wdcmm_qp.simulator`)."""

LAW_OPTIONS = ("solver", "settings", "warm_start", "fallback")
"""Options of the QP layer's law (:class:`wdcmm_qp.qp.law.QPLaw`), over the formulation's tables."""


def _finite_positive(name: str, value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{name} must be a finite positive {what}, got {value!r}", name=name, value=value)
    return float(value)


class SolverOptions(BaseModel):
    """The QP law's options that override the formulation's ``[solver]`` / ``[fallback]`` tables.

    Attributes:
        solver: a name of :func:`wdcmm_qp.qp.backends.available_solvers`.
        settings: backend settings (checked by the backend when the law is built).
        warm_start: keep the solver workspace warm between steps.
        fallback: what a failed step does (``raise``, ``clip``, ``zero``; checked by the QP law).
    """

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)

    solver: str | None = Field(default=None, min_length=1)
    settings: dict[str, Any] = Field(default_factory=dict)
    warm_start: bool | None = None
    fallback: str | None = None

    def law_options(self) -> dict[str, Any]:
        """The options that were given, as keyword arguments of the law."""
        return self.model_dump(exclude_defaults=True)


class RunConfig(BaseModel):
    """Everything that defines a run, validated (build it with :func:`make_run_config`).

    Attributes:
        robot: the robot model.
        formulation: the formulation, overrides applied (paper eq. (2)/(4) and its tables).
        task: the desired trajectory with the initial state.
        dt: recording step and RK4 step [s].
        integrator: one of :data:`INTEGRATORS`.
        rtol, atol: tolerances of an adaptive integrator (unused by RK4).
        solver: the QP layer's options (QP formulations only).
        overrides: the formulation parameters given over the file's (kept for the record).
        max_steps: the cap on the run's steps, duration / dt (``None``: none; :mod:`wdcmm_qp.budget`).
        allow_outside_limits: accept initial arm coordinates outside the URDF's position limits
            (refused by default, naming the joint).
    """

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)

    robot: InstanceOf[Robot]
    formulation: InstanceOf[Formulation]
    task: InstanceOf[Trajectory]
    dt: float = 0.01
    integrator: str = "rk4"
    rtol: float = 1e-10
    atol: float = 1e-12
    solver: SolverOptions = Field(default_factory=SolverOptions)
    overrides: dict[str, Any] = Field(default_factory=dict)
    max_steps: int | None = MAX_STEPS
    allow_outside_limits: bool = False

    @field_validator("dt", "rtol", "atol", mode="before")
    @classmethod
    def _positive(cls, v: Any, info: ValidationInfo) -> float:
        name = str(info.field_name)
        return _finite_positive(name, v, "time step [s]" if name == "dt" else "tolerance")

    @field_validator("integrator")
    @classmethod
    def _integrator(cls, v: str) -> str:
        if v not in INTEGRATORS:
            raise ConfigError(f"unknown integrator {v!r}{did_you_mean(v, INTEGRATORS)}; known: {list(INTEGRATORS)}",
                              name="integrator", value=v)
        return v

    @model_validator(mode="after")
    def _fits_the_robot(self) -> RunConfig:
        given = self.solver.law_options()
        if given and self.formulation.law not in ("qp", "acc_qp"):
            raise ConfigError(f"solver options {sorted(given)} apply to QP formulations; {self.formulation.name!r} "
                              f"has law {self.formulation.law!r}", name=sorted(given)[0], value=given)
        self.formulation.Lambda_diag(self.robot.n_q)
        self.task.initial_p(self.robot.n_arm)
        if not self.allow_outside_limits:
            self.robot.check_state(self.task.theta0)
        check_step_count(self.task.duration, self.dt, self.max_steps)
        return self

    @property
    def law_options(self) -> dict[str, Any]:
        """Keyword arguments for :func:`wdcmm_qp.laws.make_law` (QP formulations)."""
        return self.solver.law_options()

    def with_params(self, **params: Any) -> RunConfig:
        """A copy with formulation parameters replaced (``nu=``, ``eta=``, ...), validated again."""
        return _validated(robot=self.robot, formulation=_with_params(self.formulation, params, "params"),
                          task=self.task, dt=self.dt, integrator=self.integrator, rtol=self.rtol, atol=self.atol,
                          solver=self.solver, overrides={**self.overrides, **params}, max_steps=self.max_steps,
                          allow_outside_limits=self.allow_outside_limits)

    def make_law(self) -> Any:
        """The law of this run, its options checked (solver names, settings, limits; :meth:`check_law`)."""
        from .laws import make_law

        if self.formulation.law in ACCELERATION_LAWS:  # the acceleration level (wdcmm_qp.acceleration)
            from .acceleration.make import make_acceleration_law as make_law  # type: ignore[assignment]
        if self.formulation.law == "mpc":  # the predictive law: its kernel built, its grid checked against dt
            from .mpc.law import PredictiveLaw
            from .mpc.simulation import check_run

            predictive = PredictiveLaw(self.formulation, self.robot)
            check_run(self, predictive)
            return predictive
        try:
            law = make_law(self.formulation, self.robot.n_q, robot=self.robot, **self.law_options)
        except ImportError as exc:
            raise ConfigError(f"formulation {self.formulation.name!r} (law {self.formulation.law!r}) cannot be "
                              f"built here: {exc}", name="formulation", value=self.formulation.name) from exc
        self.check_law(law)
        return law

    def check_law(self, law: Any) -> None:
        """Refuse a law this run cannot integrate: one that depends on the previous step (an
        acceleration bound) or is time-scaled needs the fixed-step rk4 integrator, and a time-scaled
        one a trajectory with a geometric path."""
        name = self.formulation.name
        if self.integrator != "rk4" and getattr(law, "stateful", False):
            raise ConfigError(f"formulation {name!r} depends on the previous step (acceleration bound); use the "
                              "fixed-step rk4 integrator", name="integrator", value=self.integrator)
        if getattr(law, "time_scaled", False):
            if self.integrator != "rk4":
                raise ConfigError(f"formulation {name!r} is time-scaled; use the fixed-step rk4 integrator",
                                  name="integrator", value=self.integrator)
            if not self.task.has_path:
                raise ConfigError(f"formulation {name!r} is time-scaled but the trajectory {self.task.name!r} has "
                                  "no geometric path", name="task", value=self.task.name)

    def check_start(self) -> Any:
        """Anchor the trajectory at the robot's initial end-effector position (a sampled path that does
        not start there, for instance, is refused); returns the robot's
        :class:`~wdcmm_qp.kinematics.Kinematics`, built for it, to reuse."""
        from .kinematics import Kinematics

        kin = Kinematics(self.robot)
        self.task.reference(kin.evaluate(self.task.initial_p(self.robot.n_arm)).position)
        return kin

    def simulate_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :func:`wdcmm_qp.simulate` besides robot, formulation and task."""
        return {"dt": self.dt, "integrator": self.integrator, "rtol": self.rtol, "atol": self.atol,
                "law_options": self.law_options, "max_steps": self.max_steps}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: the names and values that define the run."""
        return {"robot": self.robot.name, "formulation": self.formulation.to_dict(), "task": self.task.to_dict(),
                "dt_s": self.dt, "integrator": self.integrator, "law_options": self.law_options,
                "overrides": dict(self.overrides),
                **({} if self.integrator == "rk4" else {"rtol": self.rtol, "atol": self.atol})}


def refuse_with(what: str, **args: tuple[Any, Any]) -> None:
    """When a whole ``what`` (a RunConfig, a sweep spec) is given, the separate arguments it replaces
    must keep their defaults: ``args`` maps each name to ``(value, default)``.

    Raises:
        ConfigError: one was given.
    """
    given = [k for k, (v, d) in args.items() if v is not d and v != d]
    if given:
        raise ConfigError(f"give either a {what} or {given}, not both", name=given[0], value=args[given[0]][0])


def _with_params(form: Formulation, params: Mapping[str, Any], what: str) -> Formulation:
    """``form`` with parameters replaced; names checked against :data:`PARAMETERS` (an acceleration-level
    formulation: ``ACCELERATION_PARAMETERS``)."""
    known = ACCELERATION_PARAMETERS if form.law in ACCELERATION_LAWS else PARAMETERS
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise ConfigError(f"unknown formulation parameters {unknown}{did_you_mean(unknown[0], known)}; known: "
                          f"{list(known)}", name=what, value=unknown)
    over = dict(params)
    if isinstance(over.get("Lambda"), list):
        over["Lambda"] = tuple(over["Lambda"])
    return form.with_params(**over) if over else form


def _config_error(exc: ValidationError, what: str) -> ConfigError:
    """The ConfigError a validator raised, or one built from pydantic's first error."""
    err = exc.errors()[0]
    cause = (err.get("ctx") or {}).get("error")
    if isinstance(cause, ConfigError):
        return cause
    name = ".".join(str(p) for p in err.get("loc", ())) or what
    return ConfigError(f"{what} {name}: {err.get('msg')}, got {err.get('input')!r}", name=name,
                       value=err.get("input"))


def _validated(**fields: Any) -> RunConfig:
    try:
        return RunConfig(**fields)
    except ValidationError as exc:
        raise _config_error(exc, "run configuration") from None


def make_run_config(
    robot: str | Path | Robot = "wmsdm",
    formulation: str | Path | Formulation = "wdcmm",
    task: str | Trajectory = "circle",
    *,
    params: Mapping[str, Any] | None = None,
    task_params: Mapping[str, Any] | None = None,
    dt: float = 0.01,
    integrator: str = "rk4",
    rtol: float = 1e-10,
    atol: float = 1e-12,
    law_options: Mapping[str, Any] | SolverOptions | None = None,
    max_steps: int | None = MAX_STEPS,
    allow_outside_limits: bool = False,
) -> RunConfig:
    """Build and validate a run configuration (the one function that does).

    Args:
        robot: shipped robot name, robot TOML path, or a :class:`~wdcmm_qp.robot.Robot`.
        formulation: shipped name, TOML path, or a :class:`~wdcmm_qp.formulation.Formulation`.
        task: a trajectory specification for :func:`~wdcmm_qp.trajectories.make_trajectory`
            (``"circle"``, ``"v"``, ``file.csv``, ``module:function``) or a Trajectory.
        params: formulation parameters over the file's (names of :data:`~wdcmm_qp.formulation.PARAMETERS`).
        task_params: trajectory parameters (for a task given as text); without ``theta0``, a robot
            with a home pose (:attr:`Robot.home`) starts there.
        dt: step [s].
        integrator: one of :data:`INTEGRATORS`.
        rtol: relative tolerance of an adaptive integrator.
        atol: absolute tolerance of an adaptive integrator.
        law_options: the QP layer's options (:class:`SolverOptions` fields: ``solver``, ``settings``,
            ``warm_start``, ``fallback``).
        max_steps: refuse a run of more steps (duration / dt) than this; ``None`` (CLI 0) lifts the cap.
        allow_outside_limits: accept an initial state outside the URDF's position limits.

    Raises:
        ConfigError: any bad name or value (an initial joint outside its URDF limits, naming it),
            before anything runs.
    """
    rob = robot if isinstance(robot, Robot) else load_robot(robot)
    form = _with_params(load_formulation(formulation), params or {}, "params")
    if isinstance(task, Trajectory):
        if task_params:
            raise ConfigError("task_params apply to a task given by name, not to a Trajectory object",
                              name="task_params", value=dict(task_params))
        traj = task
    elif isinstance(task, str):
        tp = dict(task_params or {})
        if rob.home is not None and "theta0" not in tp:
            tp["theta0"] = list(rob.home)
        traj = make_trajectory(task, **tp)
    else:
        hint = " (wrap a function with wdcmm_qp.from_callable(f, duration=...))" if callable(task) else ""
        raise ConfigError(f"task must be a Trajectory or a trajectory name, got {task!r}{hint}", name="task",
                          value=task)
    if isinstance(law_options, SolverOptions):
        opts = law_options
    else:
        unknown = sorted(set(law_options or {}) - set(LAW_OPTIONS))
        if unknown:
            raise ConfigError(f"unknown law options {unknown}{did_you_mean(unknown[0], LAW_OPTIONS)}; known: "
                              f"{list(LAW_OPTIONS)}", name="law_options", value=unknown)
        try:
            opts = SolverOptions(**dict(law_options or {}))
        except ValidationError as exc:
            raise _config_error(exc, "law option") from None
    return _validated(robot=rob, formulation=form, task=traj, dt=dt, integrator=integrator, rtol=rtol, atol=atol,
                      solver=opts, overrides=dict(params or {}), max_steps=check_cap(max_steps, "max_steps"),
                      allow_outside_limits=allow_outside_limits)


__all__ = ["INTEGRATORS", "LAW_OPTIONS", "RunConfig", "SolverOptions", "make_run_config", "refuse_with"]
