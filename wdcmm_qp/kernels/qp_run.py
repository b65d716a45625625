"""A QP law's whole RK4 trajectory as one compiled loop (``simulate(..., compiled=True)``).

The loop of :mod:`.trajectory`, around the ``qp_rk4`` kernel of :mod:`.qp_kernel` (kinematics, QP
data, box, DAQP and certificate of each RK4 stage in generated C): every step runs without
returning to Python. It passes each step the previous velocity as the simulator's loop does:
stage 1 of a recorded step k the velocity recorded at k - 1 (none at k = 0: zero with
``initial_velocity = "zero"``, else no acceleration bound), its stages 2-4 the velocity of stage
1, the sub-steps after a breakpoint the velocity recorded at k.

Recorded: the arrays of the Python loop, and per step the law's facts as the QP law records
them (``solver_status`` ``"inside_box"`` or ``"optimal"``, the certificate's measures,
``fallback_used`` 0), except what the loop does not measure separately: the build, set-up and
solve times (NaN; ``compute_time`` is the wall time of the whole RK4 step) and DAQP's
iteration count (NaN where it solved, 0 inside the box).

The loop stops at the first step it cannot settle (a degenerate state, an empty box, a solver
status other than optimal, a certificate that fails, a non-finite value); the caller then runs
the trajectory through the Python loop with the QP law, which decides by its policy and raises
the run's error (``None`` is returned, with the reason).
"""

from __future__ import annotations

import ctypes
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..qp.eq4 import ETA_FLOOR
from ..result import SimulationResult
from ..robot import Robot
from .cache import Kernel
from .closed_form import structure
from .qp_kernel import BIG, N_INFO, qp_kernel
from .run import to_result
from .trajectory import TrajectoryArrays, _cdll, _dp, schedule

DRIVER = """
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
CASADI_SYMBOL_EXPORT int {name}_traj(const casadi_real* y0, const casadi_real* H, const casadi_real* REF,
    const long long* ROW, const casadi_real* prm, const casadi_real* lim, const casadi_real* step,
    const casadi_real* step0, long long n_sub, casadi_real* Y, casadi_real* REC, double* CT, long long* status) {{
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  if ({name}_work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return 1;
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (size_t)(sz_arg > 9 ? sz_arg : 9));
  casadi_real** res = malloc(sizeof(casadi_real*) * (size_t)(sz_res > 1 ? sz_res : 1));
  casadi_int* iw = malloc(sizeof(casadi_int) * (size_t)(sz_iw > 0 ? sz_iw : 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (size_t)(sz_w > 0 ? sz_w : 1));
  casadi_real y[{ny}], out[{nout}], qrec[{nq}], own;
  struct timespec t0, t1;
  long long j, i, row = 0;
  int rec;
  double dt;
  status[0] = 0; status[1] = n_sub;
  memcpy(y, y0, sizeof(y));
  memset(qrec, 0, sizeof(qrec));
  for (j = 0; j <= n_sub; ++j) {{
    rec = ROW[j] >= 0;
    own = rec ? 1.0 : 0.0;
    arg[0] = y; arg[1] = H + j; arg[2] = REF + 18 * j; arg[3] = prm; arg[4] = lim; arg[5] = qrec;
    arg[6] = (rec && ROW[j] == 0) ? step0 : step; arg[7] = qrec; arg[8] = &own; res[0] = out;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    if ({name}(arg, res, iw, w, 0)) {{ status[0] = 4; status[1] = j; goto done; }}
    clock_gettime(CLOCK_MONOTONIC, &t1);
    dt = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    for (i = {ny} + 5; i < {ny} + 5 + {nq}; ++i)
      if (!isfinite(out[i])) {{ status[0] = 1; status[1] = j; goto done; }}
    if (out[{nout} - 1] != 0.0) {{ status[0] = 3; status[1] = j; goto done; }}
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
    for (i = 0; i < {ny}; ++i)
      if (!isfinite(out[i])) {{ status[0] = 2; status[1] = j; goto done; }}
    memcpy(y, out, sizeof(y));
  }}
done:
  free(arg); free(res); free(iw); free(w);
  return 0;
}}
"""

#: Why the loop stopped (the ``status`` of the driver).
STOPS = {1: "a non-finite velocity", 2: "a non-finite state", 3: "a step the lean law cannot settle "
         "(degenerate state, empty box or failed certificate)", 4: "a DAQP status other than optimal"}


def loop_inputs(law: Any, form: Any, n_q: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(prm, lim, step, step0) of the kernel and its loop for the bound QP law (module docstring
    of :mod:`.qp_kernel`)."""
    free, law_prm = structure(form, n_q)
    L, n = law.limits, n_q - 2
    prm = np.r_[form.lambda_p, law.stationarity_tol, law_prm, ETA_FLOOR]
    vlb, vub = L.velocity_box()
    if L.pos_gain is not None:
        gain, plo, pup = float(L.pos_gain), np.asarray(L.pos_lower, float), np.asarray(L.pos_upper, float)
    else:
        gain, plo, pup = 1.0, np.full(n, -BIG), np.full(n, BIG)
    acc = L.acc_max is not None and law.dt is not None
    step = L.acc_max * law.dt if acc else np.full(n_q, BIG)
    step0 = step if (acc and L.initial_velocity == "zero") else np.full(n_q, BIG)
    lim = np.r_[vlb, vub, gain, plo, pup, step]
    return prm, lim, np.asarray(step, float), np.asarray(step0, float)


def run_compiled_qp(robot: Robot, form: Any, law: Any, ref: Any, p0: np.ndarray, times: list[float],
                    inner: dict[int, list[float]], params: dict[str, Any], *,
                    cache: str | Path | None = None) -> tuple[SimulationResult | None, str]:
    """Integrate the bound QP ``law`` of ``form`` on ``robot`` as :func:`.run.run_compiled` does
    for closed forms; ``(None, reason)`` when the loop does not apply or stopped (module docstring)."""
    if law.solver_name != "daqp":
        return None, f"solver {law.solver_name!r} (the compiled loop solves with DAQP)"
    free, _ = structure(form, robot.n_q)
    t0 = time.perf_counter()
    n_y, nq = 5 + robot.n_arm, robot.n_q
    kernel = qp_kernel("qp_rk4", robot, free, law.backend.settings, cache=cache,
                       extra_c=lambda name: DRIVER.format(name=name, ny=n_y, nq=nq, nrec=5 + nq + N_INFO,
                                                          nout=n_y + 5 + nq + N_INFO + 1))
    load_s = time.perf_counter() - t0
    if kernel is None or kernel.library is None:
        return None, "no compiled library (the loop needs generated C)"
    prm, lim, step, step0 = loop_inputs(law, form, robot.n_q)
    sched = schedule(ref, times, inner, tuple(getattr(ref, "breakpoints", ())))
    arr = _run(kernel, np.r_[p0, 0.0, 0.0], sched, prm, lim, step, step0, n_q=robot.n_q)
    if arr.status != 0:
        return None, f"stopped at step {arr.step} by {STOPS[arr.status]}"
    nq = robot.n_q
    law.kernel_info = {"name": kernel.name, "compiled": True, "cached": kernel.cached, "build_s": kernel.build_s,
                       "load_s": load_s, "library": str(kernel.library), "loop": "qp_rk4"}
    res = to_result(arr, np.asarray(times, dtype=float), sched.REF[sched.ROW >= 0, :3], nq,
                    {**params, "kernel": law.kernel_info})
    info = arr.rec[:, 5 + nq:]
    inside = info[:, 0] != 0.0
    n = len(info)
    nan, zero, one = np.full(n, np.nan), np.zeros(n), np.ones(n)
    res.extra.update(
        solver_status=np.where(inside, "inside_box", "optimal"), solver_success=one,
        solver_iterations=np.where(inside, 0.0, np.nan), build_time=nan, setup_time=nan.copy(),
        solve_time=nan.copy(), bound_violation=info[:, 1].copy(), cert_stationarity=info[:, 2].copy(),
        cert_eq4_distance=info[:, 3].copy(), cert_ok=one.copy(), cert_row_violation=zero, fallback_used=zero.copy(),
        box_relaxed=zero.copy())
    res.events.update(dict(getattr(law, "events", {}) or {}))
    res.params["law"] = law.describe()
    return res, ""


def _run(kernel: Kernel, y0: np.ndarray, sched: Any, prm: np.ndarray, lim: np.ndarray, step: np.ndarray,
         step0: np.ndarray, *, n_q: int) -> TrajectoryArrays:
    n_sub = len(sched.H) - 1
    n_y, n_rec = len(y0), 5 + n_q + N_INFO
    Y, rec, ct = np.zeros((sched.n_rows, n_y)), np.zeros((sched.n_rows, n_rec)), np.zeros(sched.n_rows)
    f64 = [np.ascontiguousarray(a, dtype=float) for a in (y0, sched.H, sched.REF, prm, lim, step, step0)]
    ROW = np.ascontiguousarray(sched.ROW, dtype=np.int64)
    fn = getattr(_cdll(str(kernel.library)), f"{kernel.name}_traj")
    status = np.zeros(2, dtype=np.int64)
    llp = ctypes.POINTER(ctypes.c_longlong)
    y0c, H, REF, prmc, limc, stepc, step0c = f64
    fn(_dp(y0c), _dp(H), _dp(REF), ROW.ctypes.data_as(llp), _dp(prmc), _dp(limc), _dp(stepc), _dp(step0c),
       ctypes.c_longlong(n_sub), _dp(Y), _dp(rec), _dp(ct), status.ctypes.data_as(llp))
    st, j = int(status[0]), int(status[1])
    if st == 0:
        return TrajectoryArrays(Y, rec, ct, 0, sched.n_rows - 1)
    rows = ROW[:j + 1]
    return TrajectoryArrays(Y[:0], rec[:0], ct[:0], st, int(rows[rows >= 0][-1]) if (rows >= 0).any() else 0)

