"""The compiled engines of the tracking-first and time-scaled objectives, and of the weighted one with
the damper, behind :class:`~wdcmm_qp.controller.Controller`: one kernel call a step, as
:class:`~.compiled_step.KernelEngine`.

* ``tracking_first`` (with or without the damper and the tracking tolerance): the ``tf_step``
  kernel of :mod:`wdcmm_qp.kernels.priority_kernel` (kinematics, the QP data of paper eq. (4),
  the box, the damper row, both DAQP stages and their certificates). It has the ``qp_step``
  kernel's inputs, so :class:`PriorityEngine` is a :class:`~.compiled_step.KernelEngine` whose
  parameter vector follows the damper.
* ``weighted`` with the damper: the ``qpd_step`` kernel of :mod:`wdcmm_qp.kernels.damper_kernel`
  (the ``qp_step`` kernel's inputs and one DAQP solve with the damper's row), as
  :class:`WeightedDamperEngine`;
* ``time_scaled``: the ``ts_fb_step`` kernel of :mod:`wdcmm_qp.kernels.ts_kernel` (the progress
  and WDCMM stages), given the path's tangent [m/s] and the feedback ``lambda_p (r_d - g)`` [m/s]
  as :meth:`~wdcmm_qp.qp.priority_law.TimeScaledLaw.step` takes them.

The damper's w_arm(0) is the law's own (:class:`~wdcmm_qp.qp.damper.ManipulabilityDamper`):
where it is unset (a run's first step, or after ``reset()``) the engine sets it, as the law's first
step does, to w_arm of the numpy kinematics at the step's state, and the kernel's damper target
``(floor + margin) w_arm(0)`` follows it. A step a kernel does not settle (its flag, a nonzero
return, a non-finite q) is None: the controller's numpy law takes it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .compiled_step import KernelEngine, exact, kernel_info, qp_engine
from .formulation import Formulation
from .kinematics import Kinematics
from .qp import qp_objective
from .qp.damper import MARGIN
from .robot import Robot

#: The numpy law's ``solver_status`` of a compiled step, by the kernel's ``info[0]``.
TF_STATUS = ("closed form feasible", "optimal", "tracking stage only (WDCMM stage: certificate failed)")
_NAN = float("nan")
_UNTIMED = {"solver_iterations": _NAN, "build_time": _NAN, "setup_time": _NAN, "solve_time": _NAN}


def _target(damper: Any, w_arm0: float) -> float:
    """The damper row's target ``(floor + margin) w_arm(0)`` [-] (:meth:`ManipulabilityDamper.row`)."""
    return (damper.floor + min(MARGIN, (1.0 - damper.floor) / 2)) * w_arm0


class _DamperSync:
    """The law's damper w_arm(0), set where unset, and the kernel's target kept to it."""

    def __init__(self, damper: Any, kin: Kinematics, target: np.ndarray, index: int) -> None:
        self.damper, self.kin, self.target, self.index = damper, kin, target, index
        self.w0: float | None = None

    def __call__(self, p: Any) -> None:
        d = self.damper
        if d is None:
            return
        if d.w_arm0 is None:
            d.w_arm0 = float(self.kin.evaluate(np.asarray(p, dtype=float)).w_arm)  # the law's first step
        if d.w_arm0 != self.w0:
            self.w0 = d.w_arm0
            self.target[self.index] = _target(d, d.w_arm0)


class _DamperEngine(KernelEngine):
    """A :class:`KernelEngine` whose kernel takes the damper's target as its parameters' last entry."""

    batch = False

    def __init__(self, kernel: Any, prm: np.ndarray, law: Any, form: Formulation, robot: Robot,
                 kin: Kinematics) -> None:
        super().__init__(kernel, prm, robot.n_q, qp=(law, form))
        self._sync = _DamperSync(law.damper, kin, self._prm, self._prm.size - 1)

    def step(self, p: Any, q: Any, rdot: Any, r_d: Any, qdot_prev: np.ndarray | None) -> np.ndarray | None:
        p = exact(p, self._p.size)
        self._sync(p)
        if self._fast is not None:
            return self._fast.step(p, q, rdot, r_d, qdot_prev)  # type: ignore[no-any-return]
        raw = super().step(p, q, rdot, r_d, qdot_prev)
        return None if self.last_return() != 0 else raw  # a DAQP status other than optimal: numpy's step


class PriorityEngine(_DamperEngine):
    """The ``tf_step`` kernel in place (module docstring); rows ``[g, w, w_arm, qdot, info, flag]``."""

    def __init__(self, kernel: Any, law: Any, form: Formulation, robot: Robot, kin: Kinematics) -> None:
        from .kernels.priority_run import tf_prm

        super().__init__(kernel, tf_prm(law, form, robot.n_q, 0.0), law, form, robot, kin)

    def info(self, raw: np.ndarray, n_q: int) -> dict[str, Any]:
        """The step facts of a row, keyed as :class:`~wdcmm_qp.qp.priority_law.TrackingFirstLaw`'s ``last_info``."""
        o = raw[5 + n_q:]
        return {"compiled": 1.0, "w": float(raw[3]), "w_arm": float(raw[4]), "solver_status": TF_STATUS[int(o[0])],
                "solver_success": 1.0, **_UNTIMED, "bound_violation": float(o[1]), "cert_stationarity": float(o[2]),
                "cert_eq4_distance": float(o[3]), "cert_ok": 1.0, "cert_row_violation": float(o[4]),
                "fallback_used": 0.0, "box_relaxed": 0.0, "tracking_loss": float(o[5])}


class WeightedDamperEngine(_DamperEngine):
    """The ``qpd_step`` kernel in place (:mod:`wdcmm_qp.kernels.damper_kernel`: the weighted QP
    with the damper's row); rows ``[g, w, w_arm, qdot, info, rows, flag]``."""

    def __init__(self, kernel: Any, law: Any, form: Formulation, robot: Robot, kin: Kinematics) -> None:
        from .kernels.damper_kernel import qpd_prm

        super().__init__(kernel, qpd_prm(law, form, robot.n_q, 0.0), law, form, robot, kin)

    def info(self, raw: np.ndarray, n_q: int) -> dict[str, Any]:
        """The step facts of a row, keyed as :class:`~wdcmm_qp.qp.law.QPLaw`'s ``last_info``."""
        info = kernel_info(raw, n_q, True)
        info["cert_row_violation"] = float(raw[5 + n_q + 6])
        return info


class TimeScaledEngine:
    """The ``ts_fb_step`` kernel in place (module docstring); rows ``[ydot, g, w, w_arm, qdot, info, flag]``.
    :meth:`step` is None (a time-scaled controller steps by :meth:`step_scaled`)."""

    batch = False

    def __init__(self, kernel: Any, law: Any, form: Formulation, robot: Robot, kin: Kinematics) -> None:
        from .kernels.buffer import Buffered
        from .kernels.qp_kernel import loop_inputs
        from .qp.step_certificate import PRIMAL_TOL

        nq, n_p = robot.n_q, 3 + robot.n_arm
        self.kernel = kernel
        self._call = Buffered(kernel.function)
        self._y, self._ref, prm, self._lim, self._prev, damp = self._call.inputs
        base, lim, _, step0 = loop_inputs(law, form, nq)
        prm[:] = np.r_[base, max(PRIMAL_TOL, law.backend.tolerance)]  # the law's row tolerance
        self._lim_k, self._lim_0 = lim, np.r_[lim[:-nq], step0]
        self._lim[:] = lim
        self._at0 = False  # whether the box holds the first step's acceleration bound
        if law.damper is not None:
            damp[:2] = (1.0, law.damper.gain)
        self._sync = _DamperSync(law.damper, kin, damp, 2)
        self._out = self._call.outputs[0]
        self._ret = self._call._buf.ret
        self._n_p, self._nq = n_p, nq
        self.qdot_slice = slice(n_p + 8, n_p + 8 + nq)

    def step(self, *args: Any) -> None:
        return None

    def step_scaled(self, p: Any, q: Any, tangent: Any, feedback: Any, qdot_prev: np.ndarray | None
                    ) -> np.ndarray | None:
        """The kernel's row at (p, q) for the tangent and feedback [m/s]; None where numpy must step.

        Raises:
            ValueError, TypeError: an input that does not fit its buffer.
        """
        n_p, y = self._n_p, self._y
        p, q = exact(p, n_p), exact(q, self._nq)
        self._ref[:3] = exact(feedback, 3)
        self._ref[3:] = exact(tangent, 3)
        self._sync(p)
        y[:n_p] = p
        y[n_p:n_p + 2] = q[:2]
        if qdot_prev is None:
            self._prev[:] = 0.0
            if not self._at0:
                self._lim[:], self._at0 = self._lim_0, True
        else:
            self._prev[:] = qdot_prev
            if self._at0:
                self._lim[:], self._at0 = self._lim_k, False
        out = self._out
        out[-1] = math.nan
        self._call.eval()
        qdot = out[self.qdot_slice]
        if self._ret() != 0 or out[-1] != 0.0 or not np.isfinite(q).all():
            return None
        return out.copy() if np.isfinite(qdot).all() else None

    def info(self, raw: np.ndarray, n_q: int) -> dict[str, Any]:
        """The step facts of a row, keyed as :class:`~wdcmm_qp.qp.priority_law.TimeScaledLaw`'s ``last_info``."""
        o0 = self._n_p + 3
        o = raw[o0 + 5 + n_q:]
        return {"compiled": 1.0, "w": float(raw[o0 + 3]), "w_arm": float(raw[o0 + 4]),
                "solver_status": "optimal" if o[0] != 0.0 else "closed form feasible", "solver_success": 1.0,
                **_UNTIMED, "bound_violation": float(o[1]), "cert_stationarity": float(o[2]),
                "cert_eq4_distance": float(o[3]), "cert_ok": 1.0, "cert_row_violation": float(o[4]),
                "fallback_used": 0.0, "box_relaxed": 0.0, "progress_rate": float(o[6]), "tracking_loss": float(o[5])}


def objective_engine(robot: Robot, form: Formulation, law: Any, kin: Kinematics) -> tuple[Any, str]:
    """The compiled engine of the bound QP law ``law`` of any objective, or None and why not."""
    from .kernels.closed_form import structure

    objective = qp_objective(form)
    if objective == "weighted" and law.damper is None:
        return qp_engine(robot, form, law)
    if law.solver_name != "daqp":
        return None, f"the compiled {objective} step solves with DAQP, not {law.solver_name!r}"
    free, _ = structure(form, robot.n_q)
    if objective == "weighted":
        from .kernels.damper_kernel import qpd_kernel

        kernel = qpd_kernel(robot, free, law.backend.settings)
        if kernel is None or not kernel.compiled:
            return None, "no compiled weighted-QP-with-damper kernel (no C compiler, or CasADi ships no DAQP)"
        return WeightedDamperEngine(kernel, law, form, robot, kin), ""
    if objective == "tracking_first":
        from .kernels.priority_kernel import tf_kernel

        kernel = tf_kernel(robot, free, law.backend.settings, step=True)
        engine: Any = PriorityEngine if kernel is not None and kernel.compiled else None
    else:
        from .kernels.ts_kernel import ts_kernel

        kernel = ts_kernel(robot, free, law.backend.settings, feedback=True)
        engine = TimeScaledEngine if kernel is not None and kernel.compiled else None
    if engine is None:
        return None, f"no compiled {objective} kernel (no C compiler, or CasADi ships no DAQP)"
    return engine(kernel, law, form, robot, kin), ""
