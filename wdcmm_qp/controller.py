"""The per-step API: parameters, composable limits, and a controller that owns the solver workspace.

For a user who runs their own loop (a real robot, another simulator) instead of
:func:`wdcmm_qp.simulate`::

    import wdcmm_qp as w

    robot = w.load_robot("wmsdm")
    ctrl = w.Controller(robot, w.Parameters(nu=6.0, eta=0.01), solver="daqp",
                        limits=[w.VelocityLimit(wheel=4.0, joint=0.3)])
    step = ctrl.step(p, q, r_prime)          # p = [x_C, y_C, phi, theta], q = [phi_l, phi_r, theta]
    step = ctrl.step_to(p, q, r_d, rdot_d)   # the same, r' = rdot_d + lambda_p (r_d - g(p)) formed inside
    step.qdot, step.certified, step.info     # [rad/s], bool, the step's solver facts and certificate
    w.Controller(robot, law="wdcmm")         # a closed form (paper eq. (4)), the same methods

The QP of every objective solved by DAQP (weighted, tracking-first and time-scaled, each with or
without the damper), and every closed form, step through one call of a compiled kernel (generated
C, compiled once and cached, called from C by :mod:`wdcmm_qp.direct_call`); other solvers step on
the compiled step data (see :class:`Controller`). Each limit object gives its own box on
qdot from (q, dt, qdot_prev) with :meth:`box`; the controller intersects them
(:class:`~wdcmm_qp.qp.limits.LimitSet`, with its rule for conflicting limits). The controller is
the law the simulator uses, built from the same validated tables, so the two give the same steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .compiled_objectives import objective_engine
from .compiled_step import law_engine, step_batch
from .errors import ConfigError
from .formulation import Formulation
from .infra.suggest import checked_keywords
from .kernels.cache import notice
from .kinematics import Kinematics
from .laws import ClosedFormLaw
from .limit_objects import AccelerationLimit, JointPositionLimit, VelocityLimit, _Limit, limits_table
from .qp import make_qp_law, qp_objective
from .qp.damper import ManipulabilityDamper
from .robot import Robot

__all__ = ["AccelerationLimit", "Controller", "JointPositionLimit", "Parameters", "Step", "VelocityLimit",
           "limits_table"]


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


def _task_vector(v: Any, name: str) -> np.ndarray:
    """``v`` as 3 finite numbers [m/s] (a task-space velocity), else a ConfigError naming it."""
    try:
        a = np.asarray(v, dtype=float)
    except (ValueError, TypeError):
        raise ConfigError(f"{name} must be 3 finite numbers [m/s], got {v!r}", name=name, value=v) from None
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be 3 finite numbers [m/s], got {a.tolist()!r}", name=name, value=a)
    return a


class Step:
    """One control step's outcome: ``qdot`` [rad/s], whether the project certified it, the facts.

    ``info`` (the step's solver facts and certificate, keyed as the QP law's ``last_info``) is formed
    on first access from the compiled kernel's output row, so a step that is not asked costs no dict.
    """

    __slots__ = ("_info", "_raw", "certified", "qdot")

    def __init__(self, qdot: np.ndarray, certified: bool, info: dict[str, Any] | None = None, *,
                 raw: tuple[np.ndarray, int, Any] | None = None) -> None:
        self.qdot = qdot
        self.certified = certified
        self._info = info if info is not None or raw is not None else {}
        self._raw = raw

    @property
    def info(self) -> dict[str, Any]:
        if self._info is None:
            from .compiled_step import kernel_info

            row, n_q, kind = self._raw  # type: ignore[misc]
            self._info = kind(row, n_q) if callable(kind) else kernel_info(row, n_q, kind)
        return self._info

    def __repr__(self) -> str:
        return f"Step(qdot={self.qdot!r}, certified={self.certified!r})"


#: ``law=`` values of a closed-form controller: the formulation law each is.
CLOSED_FORMS = {"wdcmm": "wdcmm", "scheme1": "wdcmm", "mvn": "mvn", "gradient_projection": "gradient_projection"}


@checked_keywords
class Controller:
    """Paper eq. (4) as a QP (any objective), or a closed form, one call per control step (module docstring).

    The step is one call of a compiled kernel (generated C, cached; :mod:`wdcmm_qp.compiled_step`,
    :mod:`wdcmm_qp.compiled_objectives`) wherever one applies: the ``weighted``, ``tracking_first``
    and ``time_scaled`` objectives with or without a damper, each solved by DAQP, and every closed
    form. Elsewhere (another solver, no C compiler, or ``compiled=False``) it is the numpy QP law of
    the simulator (on the compiled step data for another solver of the weighted QP without a damper); a one-line
    :class:`~wdcmm_qp.kernels.KernelNotice` says why when a compiled step was asked. A step the
    kernel does not settle (a degenerate state, an empty box, a failed certificate, a non-finite
    input) is taken by the numpy law, which raises or falls back by its policy. :attr:`path` is
    ``"kernel"``, ``"data"`` (the QP law on the compiled step data: another solver) or ``"numpy"``.

    Args:
        robot: the robot.
        parameters: the scheme's :class:`Parameters` (paper eq. (4), Table I; None: the defaults).
        solver: QP solver name (explicit for ``law="qp"``; see ``wdcmm_qp.qp.backends.available_solvers()``).
        law: ``"qp"`` (paper eq. (4) as a QP with limits), or a closed form without limits:
            ``"wdcmm"`` (paper eq. (4)), ``"scheme1"`` (eq. (4) with eta = 0), ``"mvn"``
            (``J^+ r'``), ``"gradient_projection"`` (paper eq. (2)).
        objective: ``"weighted"``, ``"tracking_first"`` or ``"time_scaled"`` (then use :meth:`step_scaled`).
        limits: limit objects (any number; the same kind twice is refused).
        damper: a :class:`ManipulabilityDamper`, or None.
        tracking_tolerance: with ``objective="tracking_first"``: each constrained step tracks at most
            (1 + tracking_tolerance) times worse than the best the limits allow [-] (0: strict).
        dt: control period [s], for the acceleration bound.
        settings: solver settings, as in the formulation's ``[solver] settings`` table.
        warm_start: keep the solver workspace warm between steps, as ``[solver] warm_start``.
        fallback: what a failed step does (``"raise"``, ``"clip"``, ``"zero"``), as ``[fallback] policy``.
        compiled: use the compiled step where it applies (default); False: always numpy.

    Raises:
        ConfigError: any bad value, before the first step.
    """

    def __init__(self, robot: Robot, parameters: Parameters | None = None, *, solver: str | None = None,
                 law: str = "qp", objective: str = "weighted", limits: list[_Limit] | tuple[_Limit, ...] = (),
                 damper: ManipulabilityDamper | None = None, tracking_tolerance: float = 0.0,
                 dt: float | None = None, settings: dict[str, Any] | None = None, warm_start: bool = False,
                 fallback: str = "raise", compiled: bool = True) -> None:
        if law != "qp" and law not in CLOSED_FORMS:
            raise ConfigError(f"unknown controller law {law!r}; known: {['qp', *CLOSED_FORMS]}", name="law",
                              value=law)
        if not isinstance(compiled, bool):
            raise ConfigError(f"compiled must be True or False, got {compiled!r}", name="compiled", value=compiled)
        if law == "scheme1" and parameters is None:
            parameters = Parameters(eta=0.0)
        prm = parameters if parameters is not None else Parameters()
        if law == "scheme1" and prm.eta != 0.0:
            raise ConfigError(f"law 'scheme1' is eq. (4) with eta = 0, got eta = {prm.eta!r}", name="eta",
                              value=prm.eta)
        if law != "qp":
            given = {k: v for k, v in (("solver", solver), ("limits", list(limits) or None), ("damper", damper),
                                       ("settings", settings)) if v is not None}
            if objective != "weighted" or tracking_tolerance != 0.0:
                given["objective"] = objective
            if given:
                raise ConfigError(f"a closed-form controller (law {law!r}) takes no {sorted(given)}; use law='qp'",
                                  name=sorted(given)[0], value=law)
        elif solver is None:
            raise ConfigError("a QP controller needs an explicit solver= (e.g. 'daqp'; see "
                              "wdcmm_qp.qp.backends.available_solvers())", name="solver", value=None)
        table = limits_table(limits)
        if dt is not None and (isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt)
                               or dt <= 0):
            raise ConfigError(f"dt must be a finite positive period [s], got {dt!r}", name="dt", value=dt)
        self.robot = robot
        self.parameters = prm
        self.kinematics: Any = Kinematics(robot)
        self.qdot_prev: np.ndarray | None = None
        self.path = "numpy"
        self._engine: Any = None
        self._nq = robot.n_q
        self._qdot_slice = slice(5, 5 + robot.n_q)  # qdot in a kernel row [g, w, w_arm, qdot, ...]
        self._kind: Any = law == "qp"  # how a kernel row's info is read (compiled_step.kernel_info)
        self._batch_call: Any = None  # the kernel's batch call, built on first use
        if law != "qp":
            self._qp = False
            form = Formulation("controller", law=CLOSED_FORMS[law], nu=prm.nu, eta=prm.eta, lambda_p=prm.lambda_p,
                               Lambda=prm.Lambda)
            self.law: Any = ClosedFormLaw(form, robot.n_q)
            self.formulation = form
            if compiled:
                self._use(*law_engine(robot, form))
            return
        self._qp = True
        qp: dict[str, Any] = {"objective": objective}
        if tracking_tolerance != 0.0:
            qp["tracking_tolerance"] = tracking_tolerance
        tables: dict[str, Any] = {"qp": qp, "solver": {"name": solver}, "limits": table}
        if damper is not None:
            tables["damper"] = damper.to_dict()
        form = Formulation("controller", law="qp", nu=prm.nu, eta=prm.eta, lambda_p=prm.lambda_p, Lambda=prm.Lambda,
                           tables=tables)
        qp_objective(form)
        self.formulation = form
        self.law = make_qp_law(form, robot.n_q, robot=robot, settings=settings, warm_start=warm_start,
                               fallback=fallback)
        if dt is not None:
            self.law.bind(dt=float(dt))
        elif self.law.limits.stateful:
            raise ConfigError("an acceleration limit needs the control period dt", name="dt", value=None)
        if compiled:
            engine, why = objective_engine(robot, form, self.law, self.kinematics)
            if engine is None and why.startswith("solver"):
                self._data_path(form, settings, warm_start, fallback, dt, why)
            else:
                self._use(engine, why)

    def _use(self, engine: Any, why: str) -> None:
        if engine is None:
            notice(f"wdcmm-qp: Controller steps in numpy: {why}", once=f"controller:{why}")
            return
        self._engine, self.path = engine, "kernel"
        self._qdot_slice = getattr(engine, "qdot_slice", self._qdot_slice)
        self._kind = getattr(engine, "info", self._kind)

    def _data_path(self, form: Formulation, settings: Any, warm_start: bool, fallback: str, dt: float | None,
                   why: str) -> None:
        """The weighted QP law of another solver on the compiled step data (one kernel call for the
        kinematics, x4 and the metric), with a one-line notice."""
        from .kernels.qp_law import CompiledKinematics, CompiledQPLaw

        ckin = CompiledKinematics(self.robot, form, kin=self.kinematics)
        if not ckin.kernel.compiled:
            notice(f"wdcmm-qp: Controller steps in numpy: {why}, and no C compiler", once=f"controller:{why}")
            return
        law = CompiledQPLaw(form, self.robot.n_q, robot=self.robot, settings=settings, warm_start=warm_start,
                            fallback=fallback)
        if dt is not None:
            law.bind(dt=float(dt))
        notice(f"wdcmm-qp: Controller: {why}; it solves on the compiled step data", once=f"controller:{why}")
        self.law, self.kinematics, self.path = law, ckin, "data"

    def _state(self, p: np.ndarray, q: np.ndarray) -> tuple[Any, np.ndarray]:
        try:
            p = np.asarray(p, dtype=float)
            q = np.asarray(q, dtype=float)
        except (ValueError, TypeError):
            raise ConfigError(f"p and q must be numbers, got {p!r}, {q!r}", name="state", value=(p, q)) from None
        n = self.robot.n_arm
        if p.shape != (3 + n,) or q.shape != (2 + n,) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
            raise ConfigError(f"p must be {3 + n} and q {2 + n} finite numbers, got shapes {p.shape}, {q.shape}",
                              name="state", value=(p.tolist(), q.tolist()))
        return self.kinematics.evaluate(p), q

    def step(self, p: np.ndarray, q: np.ndarray, r_prime: np.ndarray) -> Step:
        """Build and solve one step at platform/arm state p, joint state q, for the commanded task
        velocity ``r' = rdot_d + lambda_p (r_d - g(p))`` [m/s]; remembers qdot for the next step.
        The joint limits read the joint angles theta of p (q holds the same angles)."""
        engine = self._engine
        if engine is not None:
            try:
                raw = engine.step(p, q, r_prime, None, self.qdot_prev)
            except (ValueError, TypeError):
                raw = None  # the numpy path names the bad input
            if raw is not None:
                self.qdot_prev = qdot = raw[self._qdot_slice]
                return Step(qdot, True, None, raw=(raw, self._nq, self._kind))
        ks, q = self._state(p, q)
        return self._numpy_done(ks, _task_vector(r_prime, "r_prime"), q)

    def step_to(self, p: np.ndarray, q: np.ndarray, r_d: np.ndarray, rdot_d: np.ndarray) -> Step:
        """:meth:`step` toward the desired position r_d [m] moving at rdot_d [m/s]: the controller
        forms ``r' = rdot_d + lambda_p (r_d - g(p))`` (paper eq. (4)) itself."""
        engine = self._engine
        if engine is not None:
            try:
                raw = engine.step(p, q, rdot_d, r_d, self.qdot_prev)
            except (ValueError, TypeError):
                raw = None
            if raw is not None:
                self.qdot_prev = qdot = raw[self._qdot_slice]
                return Step(qdot, True, None, raw=(raw, self._nq, self._kind))
        ks, q = self._state(p, q)
        r_d, rdot_d = _task_vector(r_d, "r_d"), _task_vector(rdot_d, "rdot_d")
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is the law's input error
            rp = rdot_d + self.parameters.lambda_p * (r_d - ks.position)
        return self._numpy_done(ks, rp, q)

    def step_batch(self, P: np.ndarray, r_d: np.ndarray, rdot_d: np.ndarray, qdot_prev: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """N independent steps in one call (N robots, or N candidate states of a planner): row i is
        :meth:`step_to` at ``P[i]`` (platform/arm states, (N, 3+n)) toward ``r_d[i]`` [m] moving at
        ``rdot_d[i]`` [m/s] ((N, 3) each), with the previous velocity ``qdot_prev[i]`` [rad/s]
        ((N, 2+n); None: the first step of each). Through the kernel's batch driver
        (:mod:`wdcmm_qp.kernels.batch_step`; the closed forms over all cores) where the controller
        steps compiled, rows the kernel does not settle in numpy. Does not touch :attr:`qdot_prev`.

        Returns:
            (qdot (N, 2+n) [rad/s], certified (N,) bool).

        Raises:
            ConfigError: arrays of the wrong shape or not finite.
        """
        return step_batch(self, P, r_d, rdot_d, qdot_prev)

    def step_scaled(self, p: np.ndarray, q: np.ndarray, tangent: np.ndarray, feedback: np.ndarray
                    ) -> tuple[Step, float]:
        """A time-scaled step: path tangent d r_d / d tau [m/s] and feedback lambda_p (r_d - g) [m/s];
        returns the step and the progress rate sigma in [0, 1]."""
        if not hasattr(self.law, "step"):
            raise ConfigError("step_scaled needs objective='time_scaled'", name="objective", value="weighted")
        engine = self._engine
        if engine is not None:
            try:
                raw = engine.step_scaled(p, q, tangent, feedback, self.qdot_prev)
            except (ValueError, TypeError):
                raw = None
            if raw is not None:
                self.qdot_prev = qdot = raw[self._qdot_slice]
                return Step(qdot, True, None, raw=(raw, self._nq, self._kind)), float(raw[-2])  # [..., sigma, flag]
        ks, q = self._state(p, q)
        qdot, sigma = self.law.step(ks, _task_vector(tangent, "tangent"), _task_vector(feedback, "feedback"), q=q,
                                    qdot_prev=self.qdot_prev)
        return self._done(qdot), sigma

    def _numpy_done(self, ks: Any, rp: np.ndarray, q: np.ndarray) -> Step:
        qdot = self.law(ks, rp, q=q, qdot_prev=self.qdot_prev)
        if not self._qp:
            self.qdot_prev = qdot
            return Step(qdot, bool(np.all(np.isfinite(qdot))), {"compiled": 0.0, "w": ks.w, "w_arm": ks.w_arm})
        return self._done(qdot)

    def _done(self, qdot: np.ndarray) -> Step:
        self.qdot_prev = qdot
        info = dict(self.law.last_info)
        return Step(qdot, bool(info.get("cert_ok", 0.0) == 1.0), info)

    def reset(self) -> None:
        """Start a new run: forget the previous velocity and the damper's w_arm(0)."""
        self.qdot_prev = None
        if getattr(self.law, "damper", None) is not None:
            self.law.damper.reset()
