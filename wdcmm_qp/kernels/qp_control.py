"""One control step of a QP formulation as one compiled call: kinematics, QP, DAQP, certificate.

``CompiledQPStep(robot, formulation, dt=...).step(p, r_d, rdot_d, qdot_prev)`` returns qdot
[rad/s] at the state p = [x_C, y_C, phi, theta] for the desired position r_d [m] and velocity
rdot_d [m/s], through the ``qp_step`` kernel of :mod:`.qp_kernel` (paper eq. (4) as a QP with
the formulation's box limits, solved by DAQP in generated C, certified in the same call).
``qdot_prev`` is the previous step's velocity for the acceleration bound (None at the first
step). A step the kernel does not settle (its flag, or a DAQP status other than optimal) is
recomputed by the formulation's QP law in Python (:func:`wdcmm_qp.qp.make_qp_law`, which
raises or falls back by its policy); :attr:`fallbacks` counts them. :attr:`last` holds the
step's facts: ``inside`` (eq. (4) in the box), the certificate's ``primal``, ``stationarity``
and ``eq4_distance``, upper bounds of the eq. (4) certificate's ``sensitivity`` and ``eq4_error``
(its forward error plus rounding bound; :mod:`.eq4_kernel`), and ``fallback`` (then the law's
``last_info`` holds the step's facts).

Supported: QP formulations of the ``weighted`` objective without ``[damper]``, solver DAQP.

Deprecated: :class:`wdcmm_qp.Controller` is this step with the per-step API (``step_to(p, q,
r_d, rdot_d)``); constructing a ``CompiledQPStep`` warns (:class:`DeprecationWarning`).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, ModelError
from ..formulation import Formulation, load_formulation
from ..robot import Robot, load_robot
from .buffer import Buffered, input_error
from .closed_form import structure
from .qp_kernel import loop_inputs, qp_kernel


class CompiledQPStep:
    """A QP formulation's control step through its compiled kernel (see module docstring).

    Args:
        robot: robot or shipped name.
        formulation: QP formulation, shipped name or path.
        dt: the control step [s] (the acceleration bound's ``a_max dt``).
        cache: kernel cache directory (default: :func:`wdcmm_qp.kernels.cache.cache_dir`).

    Raises:
        ConfigError: a formulation the compiled QP step does not support, or dt not > 0.
        ModelError: CasADi ships no DAQP library, or no C compiler is available.
    """

    def __init__(self, robot: Robot | str = "wmsdm", formulation: Formulation | str = "wdcmm_qp_limits", *,
                 dt: float, cache: str | Path | None = None) -> None:
        from ..qp import make_qp_law
        from .qp_law import check_qp_compilable

        warnings.warn("CompiledQPStep is deprecated: wdcmm_qp.Controller steps through the same compiled kernel "
                      "(Controller.step_to(p, q, r_d, rdot_d))", DeprecationWarning, stacklevel=2)
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        self.formulation = form = load_formulation(formulation)
        if form.law != "qp":
            raise ConfigError(f"formulation {form.name!r} is not a QP law", name="formulation", value=form.name)
        check_qp_compilable(form)
        if not (isinstance(dt, (int, float)) and dt > 0 and np.isfinite(dt)):
            raise ConfigError(f"dt must be a finite number > 0 [s], got {dt!r}", name="dt", value=dt)
        self.n_q = nq = self.robot.n_q
        self.law: Any = make_qp_law(form, nq, robot=self.robot)
        self.law.bind(dt=float(dt))
        if self.law.solver_name != "daqp":
            raise ConfigError(f"the compiled QP step solves with DAQP, not {self.law.solver_name!r}",
                              name="solver", value=self.law.solver_name)
        free, _ = structure(form, nq)
        kernel = qp_kernel("qp_step", self.robot, free, self.law.backend.settings, cache=cache)
        if kernel is None or not kernel.compiled:
            raise ModelError("the compiled QP step needs generated C with CasADi's DAQP (no C compiler, or "
                             "CasADi ships no DAQP library)")
        self.kernel = kernel
        self._call = Buffered(kernel.function)
        self._p, self._ref, prm, lim, self._prev = self._call.inputs
        prm[:], lim[:], _, step0 = loop_inputs(self.law, form, nq)
        self._lim, self._step, self._step0 = lim, lim[-nq:].copy(), step0
        self._free_start = not np.array_equal(step0, self._step)
        self._out = self._call.outputs[0]
        self._buf, self._eval = self._call._buf, self._call.eval
        self._qdot = self._out[5:5 + nq]
        self.fallbacks = 0
        self._kin: Any = None

    def step(self, p: np.ndarray, r_d: np.ndarray, rdot_d: np.ndarray, qdot_prev: np.ndarray | None = None
             ) -> np.ndarray:
        """qdot [rad/s] of one control step (a new array).

        Raises:
            ConfigError: an input of the wrong size or not numbers (non-finite ones: the law's error).
        """
        try:
            self._p[:] = p
            self._ref[:3] = r_d
            self._ref[3:] = rdot_d
            self._prev[:] = 0.0 if qdot_prev is None else qdot_prev
        except (ValueError, TypeError) as exc:
            raise input_error(exc, p=p, r_d=r_d, rdot_d=rdot_d, qdot_prev=qdot_prev,
                              sizes={"p": self._p.size, "r_d": 3, "rdot_d": 3, "qdot_prev": self.n_q}) from None
        if qdot_prev is None and self._free_start:
            self._lim[-self.n_q:] = self._step0
        self._eval()
        if qdot_prev is None and self._free_start:
            self._lim[-self.n_q:] = self._step
        if self._buf.ret() != 0 or self._out[-1] != 0.0:
            return self._python_step(np.asarray(p, dtype=float), qdot_prev)
        return self._qdot.copy()

    @property
    def last(self) -> dict[str, float | bool]:
        """The facts of the last step (see module docstring)."""
        o = self._out[5 + self.n_q:]
        fb = self._buf.ret() != 0 or o[-1] != 0.0
        return {"inside": bool(o[0] != 0.0), "primal": float(o[1]), "stationarity": float(o[2]),
                "eq4_distance": float(o[3]), "sensitivity": float(o[4]), "eq4_error": float(o[5]),
                "fallback": bool(fb)}

    @property
    def position(self) -> np.ndarray:
        """g(p) of the last step [m]."""
        return self._out[:3].copy()

    def _python_step(self, p: np.ndarray, qdot_prev: np.ndarray | None) -> np.ndarray:
        from ..kinematics import Kinematics

        if self._kin is None:
            self._kin = Kinematics(self.robot)
        self.fallbacks += 1
        ks = self._kin.evaluate(p)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is the law's input error
            rp = self._ref[3:] + self.formulation.lambda_p * (self._ref[:3] - ks.position)
        q = np.r_[0.0, 0.0, p[3:]]  # the limits read the joint angles only
        return np.asarray(self.law(ks, rp, q=q, qdot_prev=qdot_prev))


__all__ = ["CompiledQPStep"]
