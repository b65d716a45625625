"""A time-scaled QP run (``[qp] objective = "time_scaled"``) on the compiled step of
:mod:`.ts_kernel`: the simulator's time-scaled RK4 loop, each stage one in-place kernel call.

The loop is the simulator's own (:func:`wdcmm_qp.simulator.simulate`, time-scaled branch), the
same operations in the same order: the state ``y = [p, phi_l, phi_r, tau]``; each RK4 stage reads
the path's point and tangent at its own progress tau (``ref.path``, a Python object, so the loop
stays in Python), the recorded step's stage 1 is given the previous recorded velocity (none at
k = 0), its stages 2-4 stage 1's velocity; steps of h until tau reaches the path's end after the
nominal duration, at most ``MAX_TIME_FACTOR`` times as many.

A stage the kernel cannot settle (its flag, or a DAQP status other than optimal) is first asked
whether DAQP solves its progress stage (the ``ts_progress`` kernel: the same data, box and progress
stage). Where it does not (DAQP finds it infeasible: not even sigma = 0 keeps the path inside the
limits), the law leaves the path: tracking first at sigma = 0, i.e. the
compiled tracking-first step (:mod:`.priority_kernel`, ``tf_step``) at ``r' = lambda_p (r_d(tau) -
g)`` (eq. (4) at sigma = 0 is ``q0``), with the same box, damper row and certificates, and a
``path_left_steps`` event (a ``secondary_failures`` one where its WDCMM stage does not certify), as
:meth:`~wdcmm_qp.qp.priority_law.TimeScaledLaw.step` counts them. Anything else either kernel
cannot settle is taken by the formulation's :class:`~wdcmm_qp.qp.priority_law.TimeScaledLaw` in
Python at the same state, with the same w_arm(0) for the damper, so every integrated velocity is
certified (or the law's policy applies, as in the Python loop); ``params["kernel"]["python_steps"]``
counts those, ``params["kernel"]["path_left_compiled"]`` the compiled path-left stages.

Recorded: the arrays of the Python loop (``compute_time``: the recorded stage, the path's
evaluation and the kernel call) and the law's per-step facts as the law records them,
``solver_status`` ``"closed form feasible"`` or ``"optimal"`` for a compiled step; not measured
separately for those: build, set-up and solve times and DAQP's iteration count (NaN).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ..infra.progress import tick
from ..kinematics import Kinematics
from ..qp.damper import MARGIN
from ..qp.step_certificate import PRIMAL_TOL
from ..result import SimulationResult
from ..robot import Robot
from .buffer import Buffered
from .closed_form import structure
from .priority_kernel import tf_kernel
from .priority_run import tf_prm
from .qp_kernel import loop_inputs
from .ts_kernel import N_INFO, ts_kernel

#: Keys of the law's per-step facts, in the recorded order.
FACTS = ("solver_status", "solver_success", "solver_iterations", "build_time", "setup_time", "solve_time",
         "bound_violation", "cert_stationarity", "cert_eq4_distance", "cert_ok", "cert_row_violation",
         "fallback_used", "box_relaxed", "progress_rate", "tracking_loss")

#: Why the kernel hands a stage back when its flag is set.
FLAGGED = ("the kernel's flag (a degenerate state, an empty box, a stage certificate that does not hold, or a "
           "non-finite value)")


class _Stage:
    """The kernel's in-place call, and the law in Python for what it hands back."""

    def __init__(self, kernel: Any, law: Any, form: Any, robot: Robot, kin: Kinematics, ref: Any,
                 y0: np.ndarray, *, cache: str | Path | None = None) -> None:
        nq = robot.n_q
        prm, lim, _, step0 = loop_inputs(law, form, nq)
        self.call = Buffered(kernel.function)
        self.y_in, self.ref_in, prm_in, self.lim_in, self.prev_in, damp_in = self.call.inputs
        prm_in[:] = np.r_[prm, max(PRIMAL_TOL, law.backend.tolerance)]  # the law's row tolerance
        self.lim, self.lim0 = lim, np.r_[lim[:-nq], step0]
        self.out = self.call.outputs[0]
        self._ret = self.call._buf.ret
        self.law, self.kin, self.ref, self.lam, self.nq = law, kin, ref, form.lambda_p, nq
        self.n_p = 3 + robot.n_arm
        self.count = 0
        self.reasons: set[str] = set()
        if law.damper is not None:
            w0 = kin.evaluate(y0[:self.n_p]).w_arm
            law.damper.w_arm0 = w0
            d = law.damper
            damp_in[:] = (1.0, d.gain, (d.floor + min(MARGIN, (1.0 - d.floor) / 2)) * w0)  # as damper.row
        self._prev: np.ndarray | None = None
        self._left: tuple[Buffered, Buffered, np.ndarray] | None = None  # ts_progress, tf_step, tf_step's prm
        self.robot, self.form, self.cache, self.left = robot, form, cache, 0
        self.set_prev(None)

    def _left_calls(self) -> tuple[Buffered, Buffered, np.ndarray] | None:
        """The ``ts_progress`` and ``tf_step`` calls (loaded at the first hand-back); None without them."""
        if self._left is None:
            free, _ = structure(self.form, self.nq)
            settings = self.law.backend.settings
            prog = ts_kernel(self.robot, free, settings, progress_only=True, cache=self.cache)
            tf = tf_kernel(self.robot, free, settings, step=True, cache=self.cache)
            if prog is None or tf is None:
                return None
            w0 = float(self.law.damper.w_arm0 or 0.0) if self.law.damper is not None else 0.0
            self._left = (Buffered(prog.function), Buffered(tf.function), tf_prm(self.law, self.form, self.nq, w0))
        return self._left

    def _path_left(self, y: np.ndarray, r_d: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(ydot, output row) of the law's path-left step where the progress stage does not settle
        and the compiled tracking-first step at sigma = 0 does (module docstring), else None."""
        calls = self._left_calls()
        if calls is None:
            return None
        prog, tf, tf_prm_ = calls
        for dst, src in zip(prog.inputs, self.call.inputs, strict=True):
            dst[:] = src
        prog.eval()
        if prog._buf.ret() == 0:
            return None  # DAQP solved the progress stage: not a path-left step (or one for the law)
        n_p, nq = self.n_p, self.nq
        p_in, ref_in, prm_in, lim_in, prev_in = tf.inputs
        p_in[:] = y[:n_p]
        ref_in[:3], ref_in[3:] = r_d, 0.0
        prm_in[:], lim_in[:], prev_in[:] = tf_prm_, self.lim_in, self.prev_in
        if self.law.damper is not None:
            prm_in[-1] = self.call.inputs[5][2]  # the damper's target, as ts_step's own (damp[2])
        tf.eval()
        out = tf.outputs[0]
        if tf._buf.ret() != 0 or out[-1] != 0.0:
            return None
        qdot = out[5:5 + nq]
        status, primal, stat, dist, rows, loss = out[5 + nq:5 + nq + 6]
        events = self.law.events
        events["path_left_steps"] += 1
        events["secondary_failures"] += int(status == 2.0)
        ydot = np.r_[self.kin.platform_rates(y[2], qdot), qdot[:2], 0.0]
        row = np.r_[ydot, out[:5], qdot, float(status != 0.0), primal, stat, dist, rows, loss, 0.0, 0.0]
        self.left += 1
        return ydot, row

    def set_prev(self, prev: np.ndarray | None) -> None:
        """The previous velocity [rad/s] the next stages are given (None: none, as at k = 0)."""
        self.prev_in[:] = 0.0 if prev is None else prev
        self.lim_in[:] = self.lim0 if prev is None else self.lim
        self._prev = prev

    def __call__(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any] | None]:
        """(ydot, the kernel's output row, r_d, the law's facts when Python took the stage)."""
        r_d, tangent = self.ref.path(y[-1])
        self.y_in[:] = y
        self.ref_in[:3] = r_d
        self.ref_in[3:] = tangent
        self.call.eval()
        failed = self._ret() != 0  # its outputs are not to be used
        if not failed and self.out[-1] == 0.0:
            return self.out[:self.n_p + 3], self.out, r_d, None
        left = self._path_left(y, r_d)
        if left is not None:
            return left[0], left[1], r_d, None
        return self._python(y, r_d, tangent, "a DAQP status other than optimal" if failed else FLAGGED)

    def _python(self, y: np.ndarray, r_d: np.ndarray, tangent: np.ndarray, why: str
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any] | None]:
        self.count += 1
        self.reasons.add(why)
        n_p = self.n_p
        p = y[:n_p]
        ks = self.kin.evaluate(p)
        q = np.concatenate((y[n_p:n_p + 2], y[3:n_p]))
        qdot, sigma = self.law.step(ks, tangent, self.lam * (r_d - ks.position), q=q, qdot_prev=self._prev)
        if not np.all(np.isfinite(qdot)):
            raise _NonFinite(qdot)
        ydot = np.r_[np.concatenate((self.kin.platform_rates(p[2], qdot), qdot[:2])), sigma]
        row = np.r_[ydot, ks.position, ks.w, ks.w_arm, qdot, np.zeros(N_INFO + 1)]
        return ydot, row, r_d, dict(self.law.last_info)


class _NonFinite(Exception):
    pass


def run_compiled_ts(robot: Robot, form: Any, law: Any, kin: Kinematics, ref: Any, p0: np.ndarray, n_steps: int,
                    h: float, max_factor: int, params: dict[str, Any], *, cache: str | Path | None = None
                    ) -> tuple[SimulationResult | None, str]:
    """The time-scaled run of ``law`` (module docstring); ``(None, reason)`` where it does not
    apply or a stage fails in Python too (then ``law`` has been used: take a new one)."""
    from ..errors import WdcmmError

    if law.solver_name != "daqp":
        return None, f"solver {law.solver_name!r} (the compiled time-scaled step solves with DAQP)"
    free, _ = structure(form, robot.n_q)
    t0 = time.perf_counter()
    kernel = ts_kernel(robot, free, law.backend.settings, cache=cache)
    load_s = time.perf_counter() - t0
    if kernel is None:
        return None, "no DAQP library to link"
    nq, n_p, D = robot.n_q, 3 + robot.n_arm, ref.duration
    y = np.r_[p0, 0.0, 0.0, 0.0]
    stage = _Stage(kernel, law, form, robot, kin, ref, y, cache=cache)
    n_max = max_factor * n_steps + 1
    Y, REC, RD = np.zeros((n_max, n_p + 2)), np.zeros((n_max, 5 + nq + N_INFO)), np.zeros((n_max, 3))
    CT, TAU = np.zeros(n_max), np.zeros(n_max)
    python_rows: dict[int, dict[str, Any]] = {}
    o = n_p + 3
    k = 0
    try:
        for k in range(n_max):
            c0 = time.perf_counter()
            k1, out, r_d, facts = stage(y)
            CT[k] = time.perf_counter() - c0
            Y[k], REC[k], RD[k], TAU[k] = y[:n_p + 2], out[o:o + 5 + nq + N_INFO], r_d, y[-1]
            if facts is not None:
                python_rows[k] = facts
            tick(k * h)
            qprev = REC[k, 5:5 + nq].copy()
            stage.set_prev(qprev)
            if k >= n_steps and y[-1] >= D - 1e-9 * h:
                break
            k1 = k1.copy()
            s2 = stage(y + h / 2 * k1)[0].copy()
            s3 = stage(y + h / 2 * s2)[0].copy()
            s4 = stage(y + h * s3)[0]
            y = y + h / 6 * (k1 + 2 * s2 + 2 * s3 + s4)
            if not np.all(np.isfinite(y)):
                return None, "a non-finite state"
    except (WdcmmError, _NonFinite) as exc:
        return None, f"a stage handed back to Python failed there too ({type(exc).__name__})"
    n = k + 1
    info = {"name": kernel.name, "compiled": kernel.compiled, "cached": kernel.cached, "build_s": kernel.build_s,
            "load_s": load_s, "library": str(kernel.library) if kernel.library else None, "loop": "ts_step",
            "python_steps": stage.count, "python_reasons": sorted(stage.reasons), "path_left_compiled": stage.left}
    res = _result(Y[:n], REC[:n], RD[:n], CT[:n], TAU[:n], h, nq, python_rows, {**params, "kernel": info})
    res.events.update(dict(getattr(law, "events", {}) or {}))
    res.events.update(path_completed=bool(TAU[n - 1] >= D - 1e-9 * h),
                      lag_at_nominal_end_s=float(D - TAU[min(n_steps, n - 1)]), extra_time_s=float((n - 1) * h - D))
    res.params["law"] = law.describe()
    return res, ""


def _result(Y: np.ndarray, REC: np.ndarray, RD: np.ndarray, CT: np.ndarray, TAU: np.ndarray, h: float, nq: int,
            python_rows: dict[int, dict[str, Any]], params: dict[str, Any]) -> SimulationResult:
    n, n_p = len(Y), Y.shape[1] - 2
    info = REC[:, 5 + nq:]
    solved = info[:, 0] != 0.0
    nan = np.full(n, np.nan)
    extra: dict[str, Any] = {
        "solver_status": np.where(solved, "optimal", "closed form feasible").astype(object),
        "solver_success": np.ones(n), "solver_iterations": nan.copy(), "build_time": nan.copy(),
        "setup_time": np.where(solved, np.nan, 0.0), "solve_time": np.where(solved, np.nan, 0.0),
        "bound_violation": info[:, 1].copy(), "cert_stationarity": info[:, 2].copy(),
        "cert_eq4_distance": info[:, 3].copy(), "cert_ok": np.ones(n), "cert_row_violation": info[:, 4].copy(),
        "fallback_used": np.zeros(n), "box_relaxed": np.zeros(n), "progress_rate": info[:, 6].copy(),
        "tracking_loss": info[:, 5].copy()}
    for row, d in python_rows.items():
        for key in FACTS:
            v = d.get(key)
            extra[key][row] = np.nan if v is None else v
    extra = {k: (np.array([str(x) for x in v]) if v.dtype == object else v) for k, v in extra.items()}
    extra["progress_tau"] = TAU.copy()
    t = np.arange(n) * h
    q = np.hstack([Y[:, n_p:], Y[:, 3:n_p]])
    return SimulationResult(t, q, Y[:, :3].copy(), REC[:, 5:5 + nq].copy(), REC[:, :3].copy(), RD.copy(),
                            REC[:, 3].copy(), REC[:, 4].copy(), CT, extra=extra, params=params, events={})
