"""A QP law's whole RK4 trajectory as one compiled loop (``simulate(..., compiled=True)``); the
clipped baseline's (law = ``"clipped"``) too, on its own step (eq. (4) clipped into the box).

The loop of :mod:`.trajectory`, around the ``qp_rk4`` kernel of :mod:`.qp_kernel` (kinematics, QP
data, box, DAQP and certificate of each RK4 stage in generated C): every step runs without
returning to Python. It passes each step the previous velocity as the simulator's loop does:
stage 1 of a recorded step k the velocity recorded at k - 1 (none at k = 0: zero with
``initial_velocity = "zero"``, else no acceleration bound), its stages 2-4 the velocity of stage
1, the sub-steps after a breakpoint the velocity recorded at k.

Recorded: the arrays of the Python loop, and per step the law's facts as the QP law records
them (``solver_status`` ``"inside_box"`` or ``"optimal"``, the certificates' measures,
``fallback_used`` 0), except what the loop does not measure separately: the build, set-up and
solve times (NaN; ``compute_time`` is the wall time of the whole RK4 step) and DAQP's
iteration count (NaN where it solved, 0 inside the box).

A sub-step the loop cannot settle (a degenerate state, an empty box, a solver status other than
optimal, a certificate of the QP or of eq. (4) that does not certify it, a non-finite value) is
handed back: the QP law takes it in
Python as the simulator's loop would (the lean step on the compiled step data, the numpy step at
degenerate states, the policy for empty boxes and failures), its row records the law's own facts,
and the loop resumes after it. Where the law fails there too (its policy raises, a non-finite
value) the caller runs the whole trajectory through the Python loop with a new law, which raises
the run's error (``None`` is returned, with the reason).
"""

from __future__ import annotations

import ctypes
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..result import SimulationResult
from ..robot import Robot
from .cache import Kernel
from .closed_form import structure
from .qp_kernel import N_INFO, loop_inputs, qp_kernel
from .run import to_result
from .trajectory import TrajectoryArrays, _cdll, _dp, schedule

DRIVER = """
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
CASADI_SYMBOL_EXPORT int {name}_traj(casadi_real* y_io, casadi_real* qrec_io, long long j0, long long row0,
    const casadi_real* H, const casadi_real* REF, const long long* ROW, const casadi_real* prm,
    const casadi_real* lim, const casadi_real* step, const casadi_real* step0, long long n_sub, casadi_real* Y,
    casadi_real* REC, double* CT, long long* status) {{
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  if ({name}_work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return 1;
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (size_t)(sz_arg > 9 ? sz_arg : 9));
  casadi_real** res = malloc(sizeof(casadi_real*) * (size_t)(sz_res > 1 ? sz_res : 1));
  casadi_int* iw = malloc(sizeof(casadi_int) * (size_t)(sz_iw > 0 ? sz_iw : 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (size_t)(sz_w > 0 ? sz_w : 1));
  casadi_real y[{ny}], out[{nout}], qrec[{nq}], own;
  struct timespec t0, t1;
  long long j, i, row = row0;
  int rec;
  double dt;
  status[0] = 0; status[1] = n_sub; status[2] = row0;
  memcpy(y, y_io, sizeof(y));
  memcpy(qrec, qrec_io, sizeof(qrec));
  for (j = j0; j <= n_sub; ++j) {{
    rec = ROW[j] >= 0;
    own = rec ? 1.0 : 0.0;
    arg[0] = y; arg[1] = H + j; arg[2] = REF + 18 * j; arg[3] = prm; arg[4] = lim; arg[5] = qrec;
    arg[6] = (rec && ROW[j] == 0) ? step0 : step; arg[7] = qrec; arg[8] = &own; res[0] = out;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    if ({name}(arg, res, iw, w, 0)) {{ status[0] = 4; goto stop; }}
    clock_gettime(CLOCK_MONOTONIC, &t1);
    dt = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    for (i = {ny} + 5; i < {ny} + 5 + {nq}; ++i)
      if (!isfinite(out[i])) {{ status[0] = 1; goto stop; }}
    if (out[{nout} - 1] != 0.0) {{ status[0] = 3; goto stop; }}
    for (i = 0; i < {ny}; ++i)
      if (j < n_sub && !isfinite(out[i])) {{ status[0] = 2; goto stop; }}
    if (rec) {{
      row = ROW[j];
      CT[row] = dt;
      memcpy(Y + {ny} * row, y, sizeof(y));
      memcpy(REC + {nrec} * row, out + {ny}, sizeof(casadi_real) * {nrec});
      memcpy(qrec, out + {ny} + 5, sizeof(qrec));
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
  memcpy(qrec_io, qrec, sizeof(qrec));
done:
  free(arg); free(res); free(iw); free(w);
  return 0;
}}
"""

#: Why the loop stopped (the ``status`` of the driver).
STOPS = {1: "a non-finite velocity", 2: "a non-finite state", 3: "a step the compiled step cannot settle "
         "(degenerate state, empty box, a certificate of the QP or of eq. (4) that does not hold, or a non-finite "
         "value)",
         4: "a DAQP status other than optimal"}


class _GiveUp(Exception):
    """A step the Python law cannot take either: the caller re-runs in Python for the run's error."""


def run_compiled_qp(robot: Robot, form: Any, law: Any, ref: Any, p0: np.ndarray, times: list[float],
                    inner: dict[int, list[float]], params: dict[str, Any], *,
                    cache: str | Path | None = None) -> tuple[SimulationResult | None, str]:
    """Integrate the bound QP ``law`` of ``form`` on ``robot`` as :func:`.run.run_compiled` does
    for closed forms (module docstring); ``(None, reason)`` when the loop does not apply, or when
    a step it hands back fails in Python too (then ``law`` has been used: take a new one)."""
    clipped = form.law == "clipped"
    if not clipped and law.solver_name != "daqp":
        return None, f"solver {law.solver_name!r} (the compiled loop solves with DAQP)"
    free, _ = structure(form, robot.n_q)
    n_y, nq = 5 + robot.n_arm, robot.n_q
    t0 = time.perf_counter()
    kernel = qp_kernel("clipped_rk4" if clipped else "qp_rk4", robot, free,
                       {} if clipped else law.backend.settings, cache=cache,
                       extra_c=lambda name: DRIVER.format(name=name, ny=n_y, nq=nq, nrec=5 + nq + N_INFO,
                                                          nout=n_y + 5 + nq + N_INFO + 1))
    load_s = time.perf_counter() - t0
    if kernel is None or kernel.library is None:
        return None, "no compiled library (the loop needs generated C)"
    sched = schedule(ref, times, inner, tuple(getattr(ref, "breakpoints", ())))
    loop = _Loop(kernel, sched, loop_inputs(law, form, nq), np.r_[p0, 0.0, 0.0], nq)
    python = _PythonSteps(robot, form, law, sched, loop)
    why = drive(loop, python)
    if why:
        return None, why
    facts = (_clipped_facts if clipped else _facts)(loop.rec[:, 5 + nq:])
    res, _ = loop_result(kernel, loop, python, times, params, load_s, "clipped_rk4" if clipped else "qp_rk4",
                         law=law, facts=facts)
    return res, ""


def loop_result(kernel: Kernel, loop: _Loop, python: _PythonSteps, times: list[float], params: dict[str, Any],
                load_s: float, name: str, *, law: Any = None, facts: dict[str, np.ndarray] | None = None
                ) -> tuple[SimulationResult, dict[str, Any]]:
    """The run of a finished loop ``name`` (its arrays; ``params`` with the kernel's facts) and
    those facts (``params["kernel"]``); with ``facts`` (the compiled rows' per-step facts) also the
    law's: its rows stepped in Python, its events and its description."""
    sched = python.sched
    info = {"name": kernel.name, "compiled": True, "cached": kernel.cached, "build_s": kernel.build_s,
            "load_s": load_s, "library": str(kernel.library), "loop": name,
            "python_steps": python.count, "python_reasons": sorted(python.reasons)}
    arr = TrajectoryArrays(loop.Y, loop.rec, loop.ct, 0, sched.n_rows - 1)
    nq = len(loop.qrec)
    res = to_result(arr, np.asarray(times, dtype=float), sched.REF[sched.ROW >= 0, :3], nq, {**params, "kernel": info})
    if facts is not None:
        res.extra.update(_with_python_rows(facts, python.info))
        res.events.update(dict(getattr(law, "events", {}) or {}))
        if hasattr(law, "describe"):
            law.kernel_info = info
            res.params["law"] = law.describe()
    return res, info


def drive(loop: _Loop, python: _PythonSteps, stops: dict[int, str] | None = None) -> str:
    """Run the C loop to the end, each sub-step it hands back taken by ``python`` (the reason
    recorded: ``stops`` by the driver's status, default :data:`STOPS`); "" or why a step handed
    back failed in Python too (the caller then re-runs in Python)."""
    last = len(python.sched.H) - 1
    try:
        while True:
            st, j = loop.run()
            if st == 0:
                return ""
            python.step(j, (stops or STOPS)[st])
            if j == last:
                return ""
            loop.j0 = j + 1
    except _GiveUp as exc:
        return str(exc)


def _clipped_facts(info: np.ndarray) -> dict[str, np.ndarray]:
    """The per-step facts of the clipped law: a clipped velocity lies in its box (no violation),
    and no box was relaxed."""
    return {"bound_violation": np.zeros(len(info)), "box_relaxed": np.zeros(len(info))}


def _facts(info: np.ndarray) -> dict[str, np.ndarray]:
    """The per-step facts of the QP law (module docstring)."""
    inside = info[:, 0] != 0.0
    n = len(info)
    return {
        "solver_status": np.where(inside, "inside_box", "optimal").astype(object), "solver_success": np.ones(n),
        "solver_iterations": np.where(inside, 0.0, np.nan), "build_time": np.full(n, np.nan),
        "setup_time": np.full(n, np.nan), "solve_time": np.full(n, np.nan), "bound_violation": info[:, 1].copy(),
        "cert_stationarity": info[:, 2].copy(), "cert_eq4_distance": info[:, 3].copy(), "cert_ok": np.ones(n),
        "cert_row_violation": np.zeros(n), "fallback_used": np.zeros(n), "box_relaxed": np.zeros(n),
        "cert_sensitivity": info[:, 4].copy(), "cert_eq4_error": info[:, 5].copy(), "cert_ill_conditioned": np.zeros(n),
        "cert_regularised": np.zeros(n), "cert_regularised_distance": np.full(n, np.nan)}


def _with_python_rows(facts: dict[str, np.ndarray], python: dict[int, dict[str, Any]]) -> dict[str, np.ndarray]:
    """``facts`` with the rows stepped in Python replaced by the law's own (strings as str arrays)."""
    for row, d in python.items():
        for key, v in d.items():
            if key in facts:
                facts[key][row] = np.nan if v is None else v
    return {k: np.array([str(x) for x in v]) if v.dtype == object else v for k, v in facts.items()}


class _Loop:
    """The C loop's buffers and its resumable state (sub-step j0, y, the last recorded qdot, row)."""

    def __init__(self, kernel: Kernel, sched: Any, inputs: tuple[np.ndarray, ...], y0: np.ndarray, n_q: int, *,
                 n_info: int = N_INFO) -> None:
        n_rec = 5 + n_q + n_info
        self.Y, self.rec = np.zeros((sched.n_rows, len(y0))), np.zeros((sched.n_rows, n_rec))
        self.ct = np.zeros(sched.n_rows)
        self.y, self.qrec = np.array(y0, dtype=float), np.zeros(n_q)
        self.j0, self.status = 0, np.zeros(3, dtype=np.int64)
        self.n_sub = len(sched.H) - 1
        self._const = [np.ascontiguousarray(a, dtype=float) for a in (sched.H, sched.REF, *inputs)]
        self._row = np.ascontiguousarray(sched.ROW, dtype=np.int64)
        self._fn = getattr(_cdll(str(kernel.library)), f"{kernel.name}_traj")

    def run(self) -> tuple[int, int]:
        """Run from sub-step j0; (status, the sub-step it stopped at)."""
        llp = ctypes.POINTER(ctypes.c_longlong)
        H, REF, prm, lim, step, step0 = self._const
        row0 = int(self.status[2])
        self._fn(_dp(self.y), _dp(self.qrec), ctypes.c_longlong(self.j0), ctypes.c_longlong(row0), _dp(H), _dp(REF),
                 self._row.ctypes.data_as(llp), _dp(prm), _dp(lim), _dp(step), _dp(step0),
                 ctypes.c_longlong(self.n_sub), _dp(self.Y), _dp(self.rec), _dp(self.ct),
                 self.status.ctypes.data_as(llp))
        return int(self.status[0]), int(self.status[1])


class _PythonSteps:
    """Sub-steps the C loop hands back, taken by the QP law in Python as the simulator's RK4 loop
    takes them (the lean step on the compiled step data; the numpy step at degenerate states)."""

    def __init__(self, robot: Robot, form: Any, law: Any, sched: Any, loop: _Loop) -> None:
        self.robot, self.form, self.law, self.sched, self.loop = robot, form, law, sched, loop
        self.kin: Any = None
        self.count = 0
        self.reasons: set[str] = set()
        self.info: dict[int, dict[str, Any]] = {}

    def _rates(self, y: np.ndarray, ref: np.ndarray, prev: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, Any]:
        from ..errors import WdcmmError

        n_p = len(y) - 2
        p = y[:n_p]
        ks = self.kin.evaluate(p)
        q = np.concatenate((y[n_p:], y[3:n_p]))
        try:
            qdot = self.law(ks, ref[3:6] + self.form.lambda_p * (ref[:3] - ks.position), q=q, qdot_prev=prev)
        except WdcmmError as exc:
            raise _GiveUp(f"a step handed back to Python failed there too ({type(exc).__name__})") from exc
        if not np.all(np.isfinite(qdot)):
            raise _GiveUp("a non-finite velocity")
        return np.concatenate((self.kin.platform_rates(p[2], qdot), qdot[:2])), qdot, ks

    def step(self, j: int, why: str) -> None:
        """Take sub-step j from the loop's state; record its row; leave the next state in the loop."""
        if self.kin is None:
            if self.form.law == "clipped":
                from ..kinematics import Kinematics

                self.kin = Kinematics(self.robot)
            else:
                from .run import compiled_qp_kinematics

                self.kin = compiled_qp_kinematics(self.robot, self.form, None, self.law)
        L, S = self.loop, self.sched
        self.count += 1
        self.reasons.add(why)
        t0 = time.perf_counter()
        y, h, R, k = L.y.copy(), float(S.H[j]), S.REF[j], int(S.ROW[j])
        if k >= 0:
            s1, qdot, ks = self._rates(y, R[:6], None if k == 0 else L.qrec.copy())
            nq = len(qdot)
            L.Y[k], L.rec[k, :5 + nq] = y, np.r_[ks.position, ks.w, ks.w_arm, qdot]
            L.rec[k, 5 + nq:] = 0.0
            self.info[k] = dict(getattr(self.law, "last_info", {}) or {})
            L.qrec[:] = qdot
            L.status[2] = k
        else:
            s1 = self._rates(y, R[:6], L.qrec.copy())[0]
        if j < len(S.H) - 1:
            prev = L.qrec.copy()
            s2 = self._rates(y + h / 2 * s1, R[6:12], prev)[0]
            s3 = self._rates(y + h / 2 * s2, R[6:12], prev)[0]
            s4 = self._rates(y + h * s3, R[12:], prev)[0]
            y = y + h / 6 * (s1 + 2 * s2 + 2 * s3 + s4)
            if not np.all(np.isfinite(y)):
                raise _GiveUp("a non-finite state")
            L.y[:] = y
        dt = time.perf_counter() - t0
        row = int(L.status[2])
        L.ct[row] = dt if k >= 0 else L.ct[row] + dt
