"""An acceleration-level run as one compiled loop (``simulate_acceleration(..., compiled=True)``).

A C loop around the ``acc_rk4`` kernel of :mod:`.acc_kernel` (kinematics, ``J' q'``, the law's
q'' and, for ``acc_qp``, the box, DAQP and the certificate, at each stage) takes every RK4 step of
:func:`wdcmm_qp.acc_simulation.simulate_acceleration` without returning to Python: the
continuous mode's four law stages, the sampled mode's held q''. The sub-steps and the references
``[r_d, r_d', r_d'']`` at their start, middle and end are those of the Python loop (a step split
at the trajectory's acceleration breakpoints, one-sided values there), evaluated beforehand.

Recorded: the arrays of the Python loop (``qdot`` the state's velocity, ``extra["qddot"]`` the
law's q'' at each recorded state) and, for the QP, the law's per-step facts as it records them
(``solver_status`` ``"optimal"``, the certificate's measures), except what the loop does not
measure: the build, set-up and solve times and DAQP's iteration count (NaN). ``compute_time`` is
the wall time of the whole compiled step.

A sub-step the kernel flags (module docstring of :mod:`.acc_kernel`), or a DAQP status other than
optimal, is handed back: the Python law takes it as the Python loop would, its row records the
law's own facts, and the loop resumes after it; ``params["kernel"]["python_steps"]`` counts them.
Where the law fails there too, the caller runs the whole trajectory in the Python loop with a new
law, which raises the run's error (``None`` is returned, with the reason).
"""

from __future__ import annotations

import ctypes
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..result import SimulationResult
from ..robot import Robot
from .acc_kernel import N_INFO, acc_kernel, step_inputs, structure
from .trajectory import _cdll, _dp

DRIVER = """
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
CASADI_SYMBOL_EXPORT int {name}_traj(casadi_real* y_io, long long j0, const casadi_real* H,
    const casadi_real* REF, const long long* ROW, const casadi_real* prm, const casadi_real* lim, long long n_sub,
    casadi_real* Y, casadi_real* REC, double* CT, long long* status) {{
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  if ({name}_work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return 1;
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (size_t)(sz_arg > 5 ? sz_arg : 5));
  casadi_real** res = malloc(sizeof(casadi_real*) * (size_t)(sz_res > 1 ? sz_res : 1));
  casadi_int* iw = malloc(sizeof(casadi_int) * (size_t)(sz_iw > 0 ? sz_iw : 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (size_t)(sz_w > 0 ? sz_w : 1));
  casadi_real y[{ny}], out[{nout}];
  struct timespec t0, t1;
  long long j, i, row = status[2];
  double dt;
  status[0] = 0; status[1] = n_sub;
  memcpy(y, y_io, sizeof(y));
  for (j = j0; j <= n_sub; ++j) {{
    arg[0] = y; arg[1] = H + j; arg[2] = REF + 27 * j; arg[3] = prm; arg[4] = lim; res[0] = out;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    if ({name}(arg, res, iw, w, 0)) {{ status[0] = 4; goto stop; }}
    clock_gettime(CLOCK_MONOTONIC, &t1);
    dt = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    for (i = {ny} + 5; i < {ny} + 5 + {nq}; ++i)
      if (!isfinite(out[i])) {{ status[0] = 1; goto stop; }}
    if (out[{nout} - 1] != 0.0) {{ status[0] = 3; goto stop; }}
    for (i = 0; i < {ny}; ++i)
      if (j < n_sub && !isfinite(out[i])) {{ status[0] = 2; goto stop; }}
    if (ROW[j] >= 0) {{
      row = ROW[j];
      CT[row] = dt;
      memcpy(Y + {ny} * row, y, sizeof(y));
      memcpy(REC + {nrec} * row, out + {ny}, sizeof(casadi_real) * {nrec});
    }} else {{
      CT[row] += dt;
    }}
    if (j == n_sub) break;
    memcpy(y, out, sizeof(y));
  }}
  goto done;
stop:
  status[1] = j; status[2] = row;
  memcpy(y_io, y, sizeof(y));
done:
  free(arg); free(res); free(iw); free(w);
  return 0;
}}
"""

#: Why the loop stopped (the ``status`` of the driver).
STOPS = {1: "a non-finite acceleration", 2: "a non-finite state",
         3: "a step the compiled step cannot settle (degenerate state, a metric to floor, empty box, a certificate "
            "that does not hold, or a non-finite value)",
         4: "a DAQP status other than optimal"}


class _GiveUp(Exception):
    """A step the Python law cannot take either: the caller re-runs in Python for the run's error."""


def acc_schedule(ref: Any, times: list[float], inner: dict[int, list[float]], *, sampled: bool
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(H, REF, ROW) of the Python loop's sub-steps: step k from ``times[k]`` to ``times[k + 1]``,
    split at ``inner[k]`` (continuous control); per sub-step ``[r_d, r_d', r_d'']`` at its start
    (right-hand), middle and end (left-hand), as that loop evaluates them (shared at a time that
    is no acceleration breakpoint and not the end); sampled control reads the start only."""
    jumps = {*ref.acceleration_breakpoints, times[-1]}
    memo: dict[tuple[float, int], tuple[np.ndarray, ...]] = {}

    def at(t: float, side: int) -> tuple[np.ndarray, ...]:
        key = (t, side if t in jumps else 1)
        v = memo.get(key)
        if v is None:
            v = memo[key] = (*ref(t, key[1]), ref.acceleration(t, key[1]))
        return v

    knots: list[tuple[float, float, int]] = []
    n = len(times) - 1
    for k in range(n):
        pts = [times[k], times[k + 1]] if sampled else [times[k], *inner.get(k, ()), times[k + 1]]
        for i, (a, b) in enumerate(zip(pts[:-1], pts[1:], strict=True)):
            knots.append((a, b, k if i == 0 else -1))
    S = len(knots)
    H, ROW = np.zeros(S + 1), np.full(S + 1, -1, dtype=np.int64)
    REF = np.empty((S + 1, 27))
    for j, (a, b, row) in enumerate(knots):
        H[j], ROW[j] = b - a, row
        s = at(a, 1)
        if sampled:
            REF[j] = np.concatenate(s * 3)
        else:
            m = a + (b - a) / 2
            REF[j] = np.concatenate((*s, *ref(m), ref.acceleration(m), *at(b, -1)))
    ROW[S] = n
    REF[S] = np.concatenate(at(times[-1], 1) * 3)
    return H, REF, ROW


def run_compiled_acc(robot: Robot, form: Any, law: Any, ref: Any, y0: np.ndarray, times: list[float],
                     inner: dict[int, list[float]], params: dict[str, Any], *, mode: str, dt: float,
                     kinematics: Any, cache: str | Path | None = None) -> tuple[SimulationResult | None, str]:
    """Integrate the acceleration law ``law`` of ``form`` from ``y0 = [p, phi_l, phi_r, q']`` on
    the grid ``times``, ``inner`` [s] (module docstring); ``dt`` [s] is the step the law's box holds
    q'' over. ``(None, reason)`` when the loop does not apply, or when a step it hands back fails in
    Python too (then ``law`` has been used: take a new one)."""
    qp = form.law == "acc_qp"
    if qp and law.solver_name != "daqp":
        return None, f"solver {law.solver_name!r} (the compiled loop solves with DAQP)"
    if qp and law.form != "deviation":
        return None, f"QP form {law.form!r} (the compiled loop solves the deviation form)"
    nq = robot.n_q
    free, _ = structure(form, nq)
    n_y = 5 + robot.n_arm + nq
    nrec = 5 + nq + N_INFO
    t0 = time.perf_counter()
    kernel = acc_kernel(robot, free, law.backend.settings if qp else None, mode=mode, cache=cache,
                        extra_c=lambda name: DRIVER.format(name=name, ny=n_y, nq=nq, nrec=nrec, nout=n_y + nrec + 1))
    load_s = time.perf_counter() - t0
    if kernel is None or kernel.library is None:
        return None, "no compiled library (the loop needs generated C)"
    H, REF, ROW = acc_schedule(ref, times, inner, sampled=mode == "sampled")
    n_rows = len(times)
    prm, lim = step_inputs(law, form, nq, dt)
    loop = _Loop(kernel, H, REF, ROW, prm, lim, y0, n_rows, nrec)
    python = _PythonSteps(law, kinematics, H, REF, ROW, loop, mode=mode, dt=dt)
    while True:
        st, j = loop.run()
        if st == 0:
            break
        try:
            python.step(j, STOPS[st])
        except _GiveUp as exc:
            return None, str(exc)
        if j == len(H) - 1:
            break
        loop.j0 = j + 1
    info = {"name": kernel.name, "compiled": True, "cached": kernel.cached, "build_s": kernel.build_s,
            "load_s": load_s, "library": str(kernel.library), "loop": "acc_rk4", "control": mode,
            "python_steps": python.count, "python_reasons": sorted(python.reasons)}
    Y, rec = loop.Y, loop.rec
    n_p = 3 + robot.n_arm
    res = SimulationResult(np.asarray(times, dtype=float), np.hstack([Y[:, n_p:n_p + 2], Y[:, 3:n_p]]),
                           Y[:, :3].copy(), Y[:, n_p + 2:].copy(), rec[:, :3].copy(), REF[ROW >= 0, :3].copy(),
                           rec[:, 3].copy(), rec[:, 4].copy(), loop.ct.copy(), extra={},
                           params={**params, "kernel": info}, events={})
    if qp:
        res.extra.update(_with_python_rows(_facts(rec[:, 5 + nq:]), python.info))
    res.extra["qddot"] = rec[:, 5:5 + nq].copy()
    res.events.update(dict(getattr(law, "events", {}) or {}))
    if hasattr(law, "describe"):
        res.params["law"] = law.describe()
    return res, ""


def _facts(info: np.ndarray) -> dict[str, np.ndarray]:
    """The per-step facts of the QP law (module docstring)."""
    n = len(info)
    return {
        "solver_status": np.full(n, "optimal", dtype=object), "solver_success": np.ones(n),
        "solver_iterations": np.full(n, np.nan), "build_time": np.full(n, np.nan), "setup_time": np.full(n, np.nan),
        "solve_time": np.full(n, np.nan), "bound_violation": info[:, 1].copy(), "cert_stationarity": info[:, 2].copy(),
        "cert_eq4_distance": info[:, 3].copy(), "cert_ok": np.ones(n), "cert_row_violation": np.zeros(n),
        "fallback_used": np.zeros(n), "box_relaxed": np.zeros(n)}


def _with_python_rows(facts: dict[str, np.ndarray], python: dict[int, dict[str, Any]]) -> dict[str, np.ndarray]:
    """``facts`` with the rows stepped in Python replaced by the law's own (strings as str arrays)."""
    for row, d in python.items():
        for key, v in d.items():
            if key in facts:
                facts[key][row] = np.nan if v is None else v
    return {k: np.array([str(x) for x in v]) if v.dtype == object else v for k, v in facts.items()}


class _Loop:
    """The C loop's buffers and its resumable state (sub-step j0, y, row)."""

    def __init__(self, kernel: Any, H: np.ndarray, REF: np.ndarray, ROW: np.ndarray, prm: np.ndarray,
                 lim: np.ndarray, y0: np.ndarray, n_rows: int, nrec: int) -> None:
        self.Y, self.rec = np.zeros((n_rows, len(y0))), np.zeros((n_rows, nrec))
        self.ct = np.zeros(n_rows)
        self.y = np.array(y0, dtype=float)
        self.j0, self.status = 0, np.zeros(3, dtype=np.int64)
        self.n_sub = len(H) - 1
        self._const = [np.ascontiguousarray(a, dtype=float) for a in (H, REF, prm, lim)]
        self._row = np.ascontiguousarray(ROW, dtype=np.int64)
        self._fn = getattr(_cdll(str(kernel.library)), f"{kernel.name}_traj")

    def run(self) -> tuple[int, int]:
        """Run from sub-step j0; (status, the sub-step it stopped at)."""
        llp = ctypes.POINTER(ctypes.c_longlong)
        H, REF, prm, lim = self._const
        rc = self._fn(_dp(self.y), ctypes.c_longlong(self.j0), _dp(H), _dp(REF), self._row.ctypes.data_as(llp),
                      _dp(prm), _dp(lim), ctypes.c_longlong(self.n_sub), _dp(self.Y), _dp(self.rec), _dp(self.ct),
                      self.status.ctypes.data_as(llp))
        if rc != 0:
            raise RuntimeError(f"acceleration loop returned {rc}")
        return int(self.status[0]), int(self.status[1])


class _PythonSteps:
    """Sub-steps the C loop hands back, taken by the law in Python as the Python loop takes them."""

    def __init__(self, law: Any, kinematics: Any, H: np.ndarray, REF: np.ndarray, ROW: np.ndarray, loop: _Loop, *,
                 mode: str, dt: float) -> None:
        from ..acceleration.kinematics_term import AccelerationKinematics

        self.law, self.H, self.REF, self.ROW, self.loop = law, H, REF, ROW, loop
        self.akin = AccelerationKinematics(kinematics)
        self.kin = kinematics
        self.sampled, self.dt = mode == "sampled", dt
        self.count = 0
        self.reasons: set[str] = set()
        self.info: dict[int, dict[str, Any]] = {}

    def _law(self, y: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, Any]:
        from ..acceleration.law import commanded_acceleration
        from ..errors import WdcmmError

        n_p = self.akin.n + 3
        p, qdot = y[:n_p], y[n_p + 2:]
        ks, drift = self.akin.evaluate(p, qdot)
        g = self.law.gains
        a_d = commanded_acceleration(R[6:9], R[3:6], R[0:3], ks.position, ks.J @ qdot, kp=g.kp, kv=g.kv)
        try:
            qddot = self.law.accelerate(ks, a_d - drift, qdot=qdot, dt=self.dt)
        except WdcmmError as exc:
            raise _GiveUp(f"a step handed back to Python failed there too ({type(exc).__name__})") from exc
        if not np.all(np.isfinite(qddot)):
            raise _GiveUp("a non-finite acceleration")
        return qddot, ks

    def _plant(self, y: np.ndarray, qddot: np.ndarray) -> np.ndarray:
        n_p = self.akin.n + 3
        qdot = y[n_p + 2:]
        return np.r_[self.kin.platform_rates(y[2], qdot), qdot[:2], qddot]

    def step(self, j: int, why: str) -> None:
        """Take sub-step j from the loop's state; record its row; leave the next state in the loop."""
        L = self.loop
        self.count += 1
        self.reasons.add(why)
        t0 = time.perf_counter()
        y, h, R, k = L.y.copy(), float(self.H[j]), self.REF[j], int(self.ROW[j])
        u, ks = self._law(y, R[:9])
        if k >= 0:
            nq = len(u)
            L.Y[k], L.rec[k, :5 + nq] = y, np.r_[ks.position, ks.w, ks.w_arm, u]
            L.rec[k, 5 + nq:] = 0.0
            self.info[k] = dict(getattr(self.law, "last_info", {}) or {})
            L.status[2] = k
        if j < len(self.H) - 1:
            n_p = self.akin.n + 3
            s1 = self._plant(y, u)
            if self.sampled:
                s2 = self._plant(y + h / 2 * s1, u)
                s3 = self._plant(y + h / 2 * s2, u)
                s4 = self._plant(y + h * s3, u)
                y_next = y + h / 6 * (s1 + 2 * s2 + 2 * s3 + s4)
                y_next[n_p + 2:] = y[n_p + 2:] + h * u
            else:
                y2 = y + h / 2 * s1
                s2 = self._plant(y2, self._law(y2, R[9:18])[0])
                y3 = y + h / 2 * s2
                s3 = self._plant(y3, self._law(y3, R[9:18])[0])
                y4 = y + h * s3
                s4 = self._plant(y4, self._law(y4, R[18:27])[0])
                y_next = y + h / 6 * (s1 + 2 * s2 + 2 * s3 + s4)
            if not np.all(np.isfinite(y_next)):
                raise _GiveUp("a non-finite state")
            L.y[:] = y_next
        dt = time.perf_counter() - t0
        row = int(L.status[2])
        L.ct[row] = dt if k >= 0 else L.ct[row] + dt
