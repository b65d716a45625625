"""The compiled engine behind :class:`~wdcmm_qp.controller.Controller`: one kernel call a step.

:class:`KernelEngine` feeds a step's state into the preallocated buffers of a compiled kernel and
calls it in place (:mod:`wdcmm_qp.kernels.buffer`):

* the ``qp_step`` kernel (:mod:`wdcmm_qp.kernels.qp_kernel`): kinematics, the QP data of paper
  eq. (4), the limits' box, DAQP and the box certificate in one call;
* the ``law`` kernel (:mod:`wdcmm_qp.kernels.functions`): kinematics and the closed form of paper
  eq. (4) (or eq. (2), or J^+ r').

Both kernels form ``r' = rdot_d + lambda_p (r_d - g(p))`` themselves. A step given r' directly
runs with ``lambda_p = 0``, ``r_d = 0`` and ``rdot_d = r'``: then the kernel's r' is r' to the bit
(``r' + 0 (0 - g) = r'`` for a finite g).

:meth:`KernelEngine.step` returns a copy of the kernel's output row ``[g, w, w_arm, qdot, ...]``,
or None where the kernel does not settle the step (its flag: a degenerate state, an empty box,
a failed certificate, a non-finite value; a DAQP status other than optimal; a non-finite q).
The caller then takes the numpy path, which raises or falls back as the law's policy says.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import ConfigError
from .formulation import Formulation
from .robot import Robot


def exact(x: Any, n: int) -> np.ndarray:
    """``x`` as an array of exactly n floats, else ValueError (the kernel's buffers would broadcast a
    scalar or a 1-vector into every entry; the caller's numpy path then names the bad input)."""
    a = x if type(x) is np.ndarray and x.dtype == np.float64 else np.asarray(x, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{n} entries expected, got shape {a.shape}")
    return a


class KernelEngine:
    """In-place calls of a compiled ``qp_step`` (``law`` given) or ``law`` kernel (module docstring).

    Args:
        kernel: the loaded kernel. prm: its parameter vector, ``lambda_p`` first.
        n_q: 2 + n. qp_law: the bound QP law and its formulation (for the box inputs), or None.
    """

    def __init__(self, kernel: Any, prm: np.ndarray, n_q: int, *, qp: tuple[Any, Formulation] | None = None) -> None:
        from .kernels.buffer import Buffered

        call = Buffered(kernel.function)
        self.kernel = kernel
        self._call = call  # owns the FunctionBuffer that ``_eval`` points into
        self._p, self._ref, self._prm = call.inputs[:3]
        self._prm[:] = prm
        self._ref_d, self._ref_v = self._ref[:3], self._ref[3:]  # views, bound once
        self._lam = float(prm[0])
        self._direct = False
        self._nq = n_q
        self._q = np.zeros(n_q)
        self._out = call.outputs[0]
        self._eval = call.eval
        self._free_start = False
        self._prev: np.ndarray | None = None
        if qp is not None:
            from .kernels.qp_kernel import loop_inputs

            law, form = qp
            lim, self._prev = call.inputs[3], call.inputs[4]
            _, lim[:], step, step0 = loop_inputs(law, form, n_q)
            self._lim, self._lim_step = lim, lim[-n_q:]
            self._step, self._step0 = step.copy(), step0
            self._free_start = not np.array_equal(step0, step)
        self._fast: Any = None
        self._direct_call(qp is not None)

    def _direct_call(self, qp: bool) -> None:
        """Route :meth:`step` to the C extension of :mod:`wdcmm_qp.direct_call` where it builds
        (the same kernel call on the same inputs, without Python around it)."""
        from .direct_call import direct_step

        n_q = self._nq
        if qp:
            lim0 = self._lim.copy()
            lim0[-n_q:] = self._step0
            bufs = (self._p, self._ref, self._prm, self._lim, lim0, self._prev, self._out)
        else:
            bufs = (self._p, self._ref, self._prm, np.zeros(1), np.zeros(1), np.zeros(n_q), self._out)
        fast = direct_step(self.kernel, bufs, qp=qp, free_start=self._free_start, lam=self._lam,  # type: ignore[arg-type]
                           convert=self._convert)
        if fast is not None:
            self._fast = fast
            if type(self) is KernelEngine:  # a subclass's step calls ``_fast`` itself
                self.step = fast.step  # type: ignore[method-assign]

    def last_return(self) -> int:
        """The return code of the last kernel call (nonzero: it stopped early, e.g. a DAQP status
        other than optimal)."""
        return int(self._fast.ret() if self._fast is not None else self._call._buf.ret())

    def _convert(self, p: Any, q: Any, rdot: Any, r_d: Any, qdot_prev: Any) -> np.ndarray | None:
        """The direct call's inputs as arrays (ValueError / TypeError naming none of them: the
        caller's numpy path names the bad input), stepped again."""
        def fresh(a: np.ndarray) -> np.ndarray:  # a native, aligned, contiguous copy: read in place
            return np.array(a, dtype=np.float64, order="C")

        p, q, rdot = fresh(exact(p, self._p.size)), fresh(exact(q, self._nq)), fresh(exact(rdot, 3))
        r_d = None if r_d is None else fresh(exact(r_d, 3))
        if qdot_prev is not None and self._prev is not None:
            qdot_prev = fresh(np.broadcast_to(np.asarray(qdot_prev, dtype=float), (self._nq,)))
        return self._fast.step(p, q, rdot, r_d, qdot_prev)  # type: ignore[no-any-return]

    def step(self, p: Any, q: Any, rdot: Any, r_d: Any, qdot_prev: np.ndarray | None) -> np.ndarray | None:
        """The kernel's output row at (p, q) for ``r' = rdot`` (``r_d`` None) or for the target
        (r_d [m], rdot_d = ``rdot`` [m/s]); None where the numpy path must take the step.

        The kernel's flag (the row's last entry) is set to NaN before the call: a kernel call that
        stops early (a DAQP status other than optimal returns before the flag, which depends on the
        solution, is written) leaves it so, and the step goes to the numpy path.

        Raises:
            ValueError, TypeError: an input that does not fit its buffer.
        """
        p, q, rdot = exact(p, self._p.size), exact(q, self._nq), exact(rdot, 3)
        copyto = np.copyto
        copyto(self._p, p)
        qb = self._q
        copyto(qb, q)
        if r_d is None:
            if not self._direct:
                self._prm[0] = 0.0
                self._ref_d[:] = 0.0
                self._direct = True
        else:
            if self._direct:
                self._prm[0] = self._lam
                self._direct = False
            copyto(self._ref_d, exact(r_d, 3))
        copyto(self._ref_v, rdot)
        out = self._out
        out[-1] = math.nan
        prev = self._prev
        if prev is None:
            self._eval()
        elif qdot_prev is not None:
            copyto(prev, qdot_prev)
            self._eval()
        else:
            prev[:] = 0.0
            if self._free_start:
                self._lim_step[:] = self._step0
                self._eval()
                self._lim_step[:] = self._step
            else:
                self._eval()
        if out[-1] != 0.0 or not math.isfinite(qb.dot(qb)):
            return None
        return out.copy()


def qp_engine(robot: Robot, form: Formulation, law: Any) -> tuple[KernelEngine | None, str]:
    """The ``qp_step`` engine of the bound QP law ``law``, or None and why it does not apply."""
    from .kernels.closed_form import structure
    from .kernels.qp_kernel import loop_inputs, qp_kernel
    from .qp import qp_objective

    if qp_objective(form) != "weighted" or law.damper is not None:
        return None, "the compiled QP step covers the weighted objective without a damper"
    if law.solver_name != "daqp":
        return None, f"solver {law.solver_name!r} has no compiled step (DAQP has)"
    free, _ = structure(form, robot.n_q)
    kernel = qp_kernel("qp_step", robot, free, law.backend.settings)
    if kernel is None or not kernel.compiled:
        return None, "no compiled QP kernel (no C compiler, or CasADi ships no DAQP)"
    prm, *_ = loop_inputs(law, form, robot.n_q)
    return KernelEngine(kernel, prm, robot.n_q, qp=(law, form)), ""


def law_engine(robot: Robot, form: Formulation) -> tuple[KernelEngine | None, str]:
    """The ``law`` engine of a closed-form formulation, or None and why it does not apply."""
    from .kernels.closed_form import structure
    from .kernels.functions import law_kernel

    try:
        free, law_prm = structure(form, robot.n_q)
    except ConfigError as exc:
        return None, str(exc)
    kernel = law_kernel(robot, free)
    if not kernel.compiled:
        return None, "no C compiler: the closed form runs in numpy"
    return KernelEngine(kernel, np.r_[form.lambda_p, law_prm], robot.n_q), ""


def kernel_info(raw: np.ndarray, n_q: int, qp: bool) -> dict[str, Any]:
    """The step facts of a kernel output row, keyed as the numpy law's ``last_info`` (a ``qp_step``
    row holds ``[inside, primal, stationarity, eq4_distance, sensitivity, eq4_error]`` after qdot;
    the kernel hands back every step its eq. (4) certificate does not settle, so a row it returns is
    neither ill-conditioned nor regularised; ``cert_sensitivity`` and ``cert_eq4_error`` are then the
    kernel's upper bounds of the numpy certificate's sensitivity and of its error plus rounding
    bound, :mod:`wdcmm_qp.kernels.eq4_kernel`)."""
    info: dict[str, Any] = {"compiled": 1.0, "fallback_used": 0.0, "w": float(raw[3]), "w_arm": float(raw[4])}
    if qp:
        o = raw[5 + n_q:]
        info.update(solver_status="inside_box" if o[0] != 0.0 else "optimal", solver_success=1.0,
                    bound_violation=float(o[1]), cert_stationarity=float(o[2]), cert_eq4_distance=float(o[3]),
                    cert_ok=1.0, cert_row_violation=0.0, box_relaxed=0.0, cert_sensitivity=float(o[4]),
                    cert_eq4_error=float(o[5]), cert_ill_conditioned=0.0, cert_regularised=0.0,
                    cert_regularised_distance=float("nan"))
    return info


def step_batch(ctrl: Any, P: Any, r_d: Any, rdot_d: Any, qdot_prev: Any) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`wdcmm_qp.Controller.step_batch` of the controller ``ctrl`` (see there)."""
    nq, n_p = ctrl.robot.n_q, 3 + ctrl.robot.n_arm
    try:
        P = np.ascontiguousarray(P, dtype=float)
        n = P.shape[0] if P.ndim == 2 else -1
        REF = np.ascontiguousarray(np.hstack([np.asarray(r_d, dtype=float), np.asarray(rdot_d, dtype=float)]))
        PREV = None if qdot_prev is None else np.ascontiguousarray(qdot_prev, dtype=float)
    except (ValueError, TypeError):
        raise ConfigError("P, r_d, rdot_d and qdot_prev must be arrays of numbers", name="P", value=None) from None
    if (P.shape != (n, n_p) or REF.shape != (n, 6) or (PREV is not None and PREV.shape != (n, nq))
            or not (np.isfinite(P).all() and np.isfinite(REF).all() and (PREV is None or np.isfinite(PREV).all()))):
        raise ConfigError(f"step_batch takes P (N, {n_p}), r_d and rdot_d (N, 3), qdot_prev (N, {nq}) of finite "
                          f"numbers, got shapes {P.shape}, {REF.shape}, {None if PREV is None else PREV.shape}",
                          name="P", value=P.shape)
    qdot, ok = np.empty((n, nq)), np.ones(n, dtype=bool)
    todo = np.arange(n)
    if ctrl._engine is not None and getattr(ctrl._engine, "batch", True):
        OUT = _batch(ctrl)(P, REF, PREV)
        qdot[:] = OUT[:, 5:5 + nq]
        todo = np.flatnonzero(OUT[:, -1] != 0.0)
    law = ctrl.law
    for i in todo:  # the numpy path, row by row
        ks = ctrl.kinematics.evaluate(P[i])
        rp = REF[i, 3:] + ctrl.parameters.lambda_p * (REF[i, :3] - ks.position)
        x = law(ks, rp, q=np.r_[0.0, 0.0, P[i, 3:]], qdot_prev=None if PREV is None else PREV[i])
        qdot[i] = x
        ok[i] = bool(law.last_info.get("cert_ok", 0.0) == 1.0) if ctrl._qp else bool(np.isfinite(x).all())
    return qdot, ok


def _batch(ctrl: Any) -> Any:
    """The batch call of the controller's kernel (built on first use, kept on the controller)."""
    if ctrl._batch_call is None:
        from .kernels.batch_step import BatchCall, law_batch_kernel, qp_batch_kernel
        from .kernels.closed_form import structure

        free, _ = structure(ctrl.formulation, ctrl.robot.n_q)
        eng = ctrl._engine
        prm = eng._prm.copy()
        prm[0] = eng._lam
        if ctrl._qp:
            call = BatchCall(qp_batch_kernel(ctrl.robot, free, ctrl.law.backend.settings),  # type: ignore[arg-type]
                             eng._out.size, 3 + ctrl.robot.n_arm)
            lim, lim0 = eng._lim.copy(), eng._lim.copy()
            lim0[-ctrl.robot.n_q:] = eng._step0
            ctrl._batch_call = lambda P, REF, PREV: call(P, REF, prm, lim if PREV is not None else lim0, PREV)
        else:
            call = BatchCall(law_batch_kernel(ctrl.robot, free), eng._out.size, 3 + ctrl.robot.n_arm)
            ctrl._batch_call = lambda P, REF, PREV: call(P, REF, prm)
    return ctrl._batch_call
