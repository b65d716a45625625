"""The per-step API: parameters, composable limits, and a controller that owns the solver workspace.

For a user who runs their own loop (a real robot, another simulator) instead of
:func:`wdcmm_qp.simulate`::

    import wdcmm_qp as w

    robot = w.load_robot("wmsdm")
    ctrl = w.Controller(robot, w.Parameters(nu=6.0, eta=0.01), solver="daqp", objective="tracking_first",
                        limits=[w.VelocityLimit(wheel=4.0, joint=0.3), w.AccelerationLimit(1.0)],
                        damper=w.ManipulabilityDamper(floor=0.5, gain=1.0), dt=0.01)
    step = ctrl.step(p, q, r_prime)          # p = [x_C, y_C, phi, theta], q = [phi_l, phi_r, theta]
    step.qdot, step.certified, step.info     # [rad/s], bool, the step's solver facts and certificate

Each limit object gives its own box on qdot from (q, dt, qdot_prev) with :meth:`box`; the
controller intersects them (:class:`~wdcmm_qp.qp.limits.LimitSet`, with its rule for conflicting
limits). The controller is the QP law the simulator uses, built from the same validated tables,
so the two give identical steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import ConfigError
from .formulation import Formulation
from .infra.suggest import checked_keywords
from .kinematics import Kinematics
from .qp import make_qp_law, qp_objective
from .qp.damper import ManipulabilityDamper
from .qp.limits import parse_limits
from .robot import Robot


@checked_keywords
@dataclass(frozen=True, kw_only=True)
class Parameters:
    """The scheme's parameters (paper eq. (4), Table I); validated like a formulation file's.

    Attributes:
        nu: null-space gain [-]. eta: damping coefficient [-] (0: Scheme 1).
        lambda_p: position feedback gain [1/s]. Lambda: ``"arm"`` = diag(0, 0, 1, ..., 1), ``"limits"`` =
            1 / each coordinate's velocity limit (the controller's VelocityLimit, in numbers), or 2+n numbers.
    """

    nu: float = 6.0
    eta: float = 0.01
    lambda_p: float = 20.0
    Lambda: str | tuple[float, ...] = "arm"

    def __post_init__(self) -> None:
        lam = "arm" if self.Lambda == "limits" else self.Lambda  # "limits" is resolved against the controller's
        Formulation("parameters", nu=self.nu, eta=self.eta, lambda_p=self.lambda_p, Lambda=lam)


class _Limit:
    """Base of the limit objects: a ``[limits]`` table entry, and the box it alone gives."""

    def table(self) -> dict[str, Any]:  # pragma: no cover - abstract
        raise NotImplementedError

    def box(self, q: np.ndarray, *, dt: float | None = None, qdot_prev: np.ndarray | None = None,
            robot: Robot | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub) on qdot [rad/s] that this limit alone imposes at joint state q [rad]."""
        q = np.asarray(q, dtype=float)
        return parse_limits(self.table(), q.size - 2, robot=robot).box(q, qdot_prev, dt)


@checked_keywords
@dataclass(frozen=True)
class VelocityLimit(_Limit):
    """``|phidot| <= wheel`` [rad/s], ``|thetadot| <= joint`` [rad/s] ([m/s] for a prismatic joint)
    (scalars or per-coordinate lists; either may be ``"urdf"``, the robot's own URDF limits); None
    leaves that side free."""

    wheel: float | list[float] | str | None = None
    joint: float | list[float] | str | None = None

    def table(self) -> dict[str, Any]:
        return {k: v for k, v in (("wheel_velocity", self.wheel), ("joint_velocity", self.joint)) if v is not None}


@checked_keywords
@dataclass(frozen=True)
class JointPositionLimit(_Limit):
    """Joint positions as velocity bounds ``gain (limit - theta)`` [1/s * rad] (or [1/s * m]), clamped
    into the velocity limits; lower/upper [rad] or [m] lists of n, or ``"urdf"`` (the URDF's limits)."""

    gain: float = 5.0
    lower: list[float] | str = "urdf"
    upper: list[float] | str = "urdf"

    def table(self) -> dict[str, Any]:
        return {"joint_position": {"gain": self.gain, "lower": self.lower, "upper": self.upper}}


@checked_keywords
@dataclass(frozen=True)
class AccelerationLimit(_Limit):
    """``|qdot_k - qdot_{k-1}| <= a_max dt`` [rad/s^2]; ``initial_velocity``: ``"zero"`` (start at
    rest) or ``"free"``."""

    a_max: float | list[float] = 1.0
    initial_velocity: str = "zero"

    def table(self) -> dict[str, Any]:
        return {"acceleration": self.a_max, "initial_velocity": self.initial_velocity}


def limits_table(limits: list[_Limit] | tuple[_Limit, ...]) -> dict[str, Any]:
    """The ``[limits]`` table of limit objects (the same kind twice refused)."""
    table: dict[str, Any] = {}
    for lim in limits:
        if not isinstance(lim, _Limit):
            raise ConfigError(f"limits must be limit objects (VelocityLimit, ...), got {lim!r}", name="limits",
                              value=lim)
        part = lim.table()
        clash = set(part) & set(table) - {"initial_velocity"}
        if clash:
            raise ConfigError(f"limit {sorted(clash)} given twice", name="limits", value=sorted(clash))
        table.update(part)
    return table


def _task_vector(v: Any, name: str) -> np.ndarray:
    """``v`` as 3 finite numbers [m/s] (a task-space velocity), else a ConfigError naming it."""
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be 3 finite numbers [m/s], got {a.tolist()!r}", name=name, value=a)
    return a


@dataclass
class Step:
    """One control step's outcome: ``qdot`` [rad/s], whether the project certified it, the facts."""

    qdot: np.ndarray
    certified: bool
    info: dict[str, Any] = field(default_factory=dict)


@checked_keywords
class Controller:
    """Paper eq. (4) as a QP (any objective), one call per control step (module docstring).

    Args:
        robot: the robot.
        parameters: the scheme's :class:`Parameters` (paper eq. (4), Table I; None: the defaults).
        solver: QP solver name (explicit; see ``wdcmm_qp.qp.backends.available_solvers()``).
        objective: ``"weighted"``, ``"tracking_first"`` or ``"time_scaled"`` (then use :meth:`step_scaled`).
        limits: limit objects (any number; the same kind twice is refused).
        damper: a :class:`ManipulabilityDamper`, or None.
        tracking_tolerance: with ``objective="tracking_first"``: each constrained step tracks at most
            (1 + tracking_tolerance) times worse than the best the limits allow [-] (0: strict).
        dt: control period [s], for the acceleration bound.
        settings: solver settings, as in the formulation's ``[solver] settings`` table.
        warm_start: keep the solver workspace warm between steps, as ``[solver] warm_start``.
        fallback: what a failed step does (``"raise"``, ``"clip"``, ``"zero"``), as ``[fallback] policy``.

    Raises:
        ConfigError: any bad value, before the first step.
    """

    def __init__(self, robot: Robot, parameters: Parameters | None = None, *, solver: str,
                 objective: str = "weighted", limits: list[_Limit] | tuple[_Limit, ...] = (),
                 damper: ManipulabilityDamper | None = None, tracking_tolerance: float = 0.0,
                 dt: float | None = None,
                 settings: dict[str, Any] | None = None, warm_start: bool = False, fallback: str = "raise") -> None:
        prm = parameters if parameters is not None else Parameters()
        table = limits_table(limits)
        if dt is not None and (isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt)
                               or dt <= 0):
            raise ConfigError(f"dt must be a finite positive period [s], got {dt!r}", name="dt", value=dt)
        qp: dict[str, Any] = {"objective": objective}
        if tracking_tolerance != 0.0:
            qp["tracking_tolerance"] = tracking_tolerance
        tables: dict[str, Any] = {"qp": qp, "solver": {"name": solver}, "limits": table}
        if damper is not None:
            tables["damper"] = damper.to_dict()
        form = Formulation("controller", law="qp", nu=prm.nu, eta=prm.eta, lambda_p=prm.lambda_p, Lambda=prm.Lambda,
                           tables=tables)
        qp_objective(form)
        self.robot = robot
        self.parameters = prm
        self.kinematics = Kinematics(robot)
        self.law = make_qp_law(form, robot.n_q, robot=robot, settings=settings, warm_start=warm_start,
                               fallback=fallback)
        if dt is not None:
            self.law.bind(dt=float(dt))
        elif self.law.limits.stateful:
            raise ConfigError("an acceleration limit needs the control period dt", name="dt", value=None)
        self.qdot_prev: np.ndarray | None = None

    def _state(self, p: np.ndarray, q: np.ndarray) -> tuple[Any, np.ndarray]:
        p = np.asarray(p, dtype=float)
        q = np.asarray(q, dtype=float)
        n = self.robot.n_arm
        if p.shape != (3 + n,) or q.shape != (2 + n,) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
            raise ConfigError(f"p must be {3 + n} and q {2 + n} finite numbers, got shapes {p.shape}, {q.shape}",
                              name="state", value=(p.tolist(), q.tolist()))
        return self.kinematics.evaluate(p), q

    def step(self, p: np.ndarray, q: np.ndarray, r_prime: np.ndarray) -> Step:
        """Build and solve one step at platform/arm state p, joint state q, for the commanded task
        velocity ``r' = rdot_d + lambda_p (r_d - g(p))`` [m/s]; remembers qdot for the next step."""
        ks, q = self._state(p, q)
        qdot = self.law(ks, _task_vector(r_prime, "r_prime"), q=q, qdot_prev=self.qdot_prev)
        return self._done(qdot)

    def step_scaled(self, p: np.ndarray, q: np.ndarray, tangent: np.ndarray, feedback: np.ndarray
                    ) -> tuple[Step, float]:
        """A time-scaled step: path tangent d r_d / d tau [m/s] and feedback lambda_p (r_d - g) [m/s];
        returns the step and the progress rate sigma in [0, 1]."""
        if not hasattr(self.law, "step"):
            raise ConfigError("step_scaled needs objective='time_scaled'", name="objective", value="weighted")
        ks, q = self._state(p, q)
        qdot, sigma = self.law.step(ks, _task_vector(tangent, "tangent"), _task_vector(feedback, "feedback"), q=q,
                                    qdot_prev=self.qdot_prev)
        return self._done(qdot), sigma

    def _done(self, qdot: np.ndarray) -> Step:
        self.qdot_prev = qdot
        info = dict(self.law.last_info)
        return Step(qdot, bool(info.get("cert_ok", 0.0) == 1.0), info)

    def reset(self) -> None:
        """Start a new run: forget the previous velocity and the damper's w_arm(0)."""
        self.qdot_prev = None
        if self.law.damper is not None:
            self.law.damper.reset()
