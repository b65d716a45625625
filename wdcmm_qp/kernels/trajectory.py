"""Whole-trajectory RK4 for closed-form laws in compiled code: a C loop around the ``rk4`` kernel.

The loop (:data:`DRIVER`, compiled into the same library as the step) runs every step without
returning to Python and records, per step k, the state ``y_k``, the first-stage outputs
``[g, w, w_arm, qdot]`` and the wall time of the step call (``clock_gettime``). It stops at the
first non-finite velocity (status 1, step k not recorded, as the Python loop), non-finite state
after a step (status 2) or degenerate-state flag (status 3: the caller re-runs the trajectory on
the SVD law). The references ``[r_d, rdot_d]`` at t_k, t_k + h/2, t_{k+1} are evaluated in Python
beforehand (the task is a Python object).

Without a compiled library (no compiler) the same loop runs in Python over the graph step.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .buffer import Buffered
from .cache import Kernel

DRIVER = """
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
CASADI_SYMBOL_EXPORT int {name}_traj(const casadi_real* y0, const casadi_real* H, const casadi_real* REF,
    const casadi_real* prm, long long n_steps, casadi_real* Y, casadi_real* REC, double* CT, long long* status) {{
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  if ({name}_work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return 1;
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (size_t)(sz_arg > 4 ? sz_arg : 4));
  casadi_real** res = malloc(sizeof(casadi_real*) * (size_t)(sz_res > 1 ? sz_res : 1));
  casadi_int* iw = malloc(sizeof(casadi_int) * (size_t)(sz_iw > 0 ? sz_iw : 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (size_t)(sz_w > 0 ? sz_w : 1));
  casadi_real y[{ny}], out[{nout}];
  struct timespec t0, t1;
  long long k, i;
  int rc = 0;
  status[0] = 0; status[1] = n_steps;
  memcpy(y, y0, sizeof(y));
  for (k = 0; k <= n_steps; ++k) {{
    arg[0] = y; arg[1] = H + k; arg[2] = REF + 18 * k; arg[3] = prm; res[0] = out;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    if ({name}(arg, res, iw, w, 0)) {{ rc = 1; break; }}
    clock_gettime(CLOCK_MONOTONIC, &t1);
    CT[k] = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    memcpy(Y + {ny} * k, y, sizeof(y));
    memcpy(REC + {nrec} * k, out + {ny}, sizeof(casadi_real) * {nrec});
    for (i = {ny} + 5; i < {ny} + {nrec}; ++i)
      if (!isfinite(out[i])) {{ status[0] = 1; status[1] = k; goto done; }}
    if (out[{nout} - 1] != 0.0) {{ status[0] = 3; status[1] = k; goto done; }}
    if (k == n_steps) break;
    for (i = 0; i < {ny}; ++i)
      if (!isfinite(out[i])) {{ status[0] = 2; status[1] = k; goto done; }}
    memcpy(y, out, sizeof(y));
  }}
done:
  free(arg); free(res); free(iw); free(w);
  return rc;
}}
"""


def driver_c(n_y: int, n_q: int) -> Callable[[str], str]:
    """The C source of the loop for a state of ``n_y`` and ``n_q`` velocities."""
    n_rec = 5 + n_q
    return lambda name: DRIVER.format(name=name, ny=n_y, nrec=n_rec, nout=n_y + n_rec + 1)


@dataclass
class TrajectoryArrays:
    """What the loop recorded: rows 0 .. n-1 are the recorded steps.

    Attributes:
        Y: (n, n_y) states y_k. rec: (n, 5 + n_q) ``[g, w, w_arm, qdot]``.
        ct: (n,) wall time of each step call [s].
        status: 0 ok, 1 non-finite velocity at ``step`` (not recorded), 2 non-finite state after
            ``step``, 3 degenerate-state flag at ``step``.
        step: the step the status refers to.
        bad: the non-finite velocity of status 1 (None otherwise).
    """

    Y: np.ndarray
    rec: np.ndarray
    ct: np.ndarray
    status: int
    step: int
    bad: np.ndarray | None = None


def _dp(a: np.ndarray) -> Any:
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def run_loop(kernel: Kernel, y0: np.ndarray, H: np.ndarray, REF: np.ndarray, prm: np.ndarray, *,
             n_q: int) -> TrajectoryArrays:
    """Run ``len(H) - 1`` RK4 steps (``H[-1]`` is unused: the last row is recorded only)."""
    n_steps = len(H) - 1
    n_y, n_rec = len(y0), 5 + n_q
    Y = np.zeros((n_steps + 1, n_y))
    rec = np.zeros((n_steps + 1, n_rec))
    ct = np.zeros(n_steps + 1)
    H = np.ascontiguousarray(H, dtype=float)
    REF = np.ascontiguousarray(REF, dtype=float)
    prm = np.ascontiguousarray(prm, dtype=float)
    if kernel.library is not None:
        fn = getattr(_cdll(str(kernel.library)), f"{kernel.name}_traj")
        status = np.zeros(2, dtype=np.int64)
        rc = fn(_dp(np.ascontiguousarray(y0, dtype=float)), _dp(H), _dp(REF), _dp(prm), ctypes.c_longlong(n_steps),
                _dp(Y), _dp(rec), _dp(ct), status.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)))
        if rc != 0:
            raise RuntimeError(f"kernel {kernel.name} returned {rc}")
        st, k = int(status[0]), int(status[1])
    else:
        st, k = _python_loop(kernel, y0, H, REF, prm, Y, rec, ct)
    n = k if st == 1 else k + 1
    bad = rec[k, 5:].copy() if st == 1 else None
    return TrajectoryArrays(Y[:n], rec[:n], ct[:n], st, k, bad)


def _python_loop(kernel: Kernel, y0: np.ndarray, H: np.ndarray, REF: np.ndarray, prm: np.ndarray,
                 Y: np.ndarray, rec: np.ndarray, ct: np.ndarray) -> tuple[int, int]:
    """The loop of :data:`DRIVER`, in Python over the graph step (no compiler)."""
    import time

    call = Buffered(kernel.function)
    n_y, n_steps = len(y0), len(H) - 1
    y = np.array(y0, dtype=float)
    for k in range(n_steps + 1):
        t0 = time.perf_counter()
        out = call(y, H[k:k + 1], REF[k], prm)[0]
        ct[k] = time.perf_counter() - t0
        Y[k], rec[k] = y, out[n_y:-1]
        if not np.all(np.isfinite(out[n_y + 5:-1])):
            return 1, k
        if out[-1] != 0.0:
            return 3, k
        if k == n_steps:
            break
        if not np.all(np.isfinite(out[:n_y])):
            return 2, k
        y = out[:n_y].copy()
    return 0, n_steps


_LIBS: dict[str, ctypes.CDLL] = {}


def _cdll(path: str) -> ctypes.CDLL:
    lib = _LIBS.get(path)
    if lib is None:
        lib = _LIBS[path] = ctypes.CDLL(path)
    return lib


def references(ref: Callable[[float], tuple[np.ndarray, np.ndarray]], times: np.ndarray,
               H: np.ndarray) -> np.ndarray:
    """(N + 1, 18) ``[r_d, rdot_d]`` at t_k, t_k + h_k/2 and t_{k+1} for the step times ``times``
    [s] and steps ``H`` [s] (the last row: t_N three times)."""
    n = len(times) - 1
    at = np.array([np.concatenate(ref(float(t))) for t in times])
    half = np.array([np.concatenate(ref(float(times[k] + H[k] / 2))) for k in range(n)])
    out = np.empty((n + 1, 18))
    out[:n, :6], out[:n, 6:12], out[:n, 12:] = at[:n], half, at[1:]
    out[n] = np.tile(at[n], 3)
    return out
