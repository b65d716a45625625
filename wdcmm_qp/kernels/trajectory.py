"""Whole-trajectory RK4 for closed-form laws in compiled code: a C loop around the ``rk4`` kernel.

The loop (:data:`DRIVER`, compiled into the same library as the step) runs every step without
returning to Python and records, per recorded step k, the state ``y_k``, the first-stage outputs
``[g, w, w_arm, qdot]`` and the wall time of the step (``clock_gettime``). Steps are split at the
trajectory's breakpoints exactly as the Python loop splits them (:func:`schedule`). It stops at
the first non-finite velocity (status 1; a recorded step whose own velocity is non-finite is not
recorded, as in the Python loop), non-finite state (status 2) or degenerate-state flag (status 3:
the caller re-runs the trajectory on the SVD law). The references ``[r_d, rdot_d]`` are evaluated
in Python beforehand (the trajectory is a Python object), at all sub-steps in one call where the
reference has a batch form (:mod:`wdcmm_qp.trajectories.batch`).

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
    const long long* ROW, const casadi_real* prm, long long n_sub, casadi_real* Y, casadi_real* REC, double* CT,
    long long* status) {{
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  if ({name}_work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return 1;
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (size_t)(sz_arg > 4 ? sz_arg : 4));
  casadi_real** res = malloc(sizeof(casadi_real*) * (size_t)(sz_res > 1 ? sz_res : 1));
  casadi_int* iw = malloc(sizeof(casadi_int) * (size_t)(sz_iw > 0 ? sz_iw : 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (size_t)(sz_w > 0 ? sz_w : 1));
  casadi_real y[{ny}], out[{nout}];
  struct timespec t0, t1;
  long long j, i, row = 0;
  int rc = 0;
  double dt;
  status[0] = 0; status[1] = n_sub;
  memcpy(y, y0, sizeof(y));
  for (j = 0; j <= n_sub; ++j) {{
    arg[0] = y; arg[1] = H + j; arg[2] = REF + 18 * j; arg[3] = prm; res[0] = out;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    if ({name}(arg, res, iw, w, 0)) {{ rc = 1; break; }}
    clock_gettime(CLOCK_MONOTONIC, &t1);
    dt = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    if (ROW[j] >= 0) {{
      row = ROW[j];
      CT[row] = dt;
      memcpy(Y + {ny} * row, y, sizeof(y));
      memcpy(REC + {nrec} * row, out + {ny}, sizeof(casadi_real) * {nrec});
    }} else {{
      CT[row] += dt;
    }}
    for (i = {ny} + 5; i < {ny} + {nrec}; ++i)
      if (!isfinite(out[i])) {{ status[0] = 1; status[1] = j; goto done; }}
    if (out[{nout} - 1] != 0.0) {{ status[0] = 3; status[1] = j; goto done; }}
    if (j == n_sub) break;
    for (i = 0; i < {ny}; ++i)
      if (!isfinite(out[i])) {{ status[0] = 2; status[1] = j; goto done; }}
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
class Schedule:
    """The sub-steps of an RK4 run, flattened (the last entry only records: h = 0).

    Attributes:
        H: (S + 1,) sub-step lengths [s]. REF: (S + 1, 18) references at each sub-step's start
            (right-hand), middle and end (left-hand). ROW: (S + 1,) recorded row of the sub-step
            (-1: an inner sub-step, not recorded). n_rows: recorded rows.
    """

    H: np.ndarray
    REF: np.ndarray
    ROW: np.ndarray
    n_rows: int


def schedule(ref: Callable[..., tuple[np.ndarray, np.ndarray]], times: list[float], inner: dict[int, list[float]],
             breakpoints: tuple[float, ...]) -> Schedule:
    """The sub-steps of the Python RK4 loop: step k from ``times[k]`` to ``times[k + 1]``, split at
    the breakpoints ``inner[k]``; references evaluated as that loop does (``ref(a, 1)``,
    ``ref(a + h/2)``, ``ref(b, -1)``; the right- and left-hand values are shared at a time that
    is no breakpoint and not the end). A reference with ``many`` (:meth:`~wdcmm_qp.trajectories.Reference.many`)
    is evaluated at every sub-step's times in one call, to the same values."""
    n = len(times) - 1
    tt = np.asarray(times, dtype=float)
    A, B, rows = tt[:-1], tt[1:], np.arange(n, dtype=np.int64)  # sub-step k: step k, when no breakpoint splits it
    if any(inner.get(k) for k in range(n)):
        knots: list[tuple[float, float, int]] = []
        for k in range(n):
            pts = [times[k], *inner.get(k, ()), times[k + 1]]
            for i, (a, b) in enumerate(zip(pts[:-1], pts[1:], strict=True)):
                knots.append((a, b, k if i == 0 else -1))
        A, B = (np.array([kn[i] for kn in knots], dtype=float) for i in (0, 1))
        rows = np.array([kn[2] for kn in knots], dtype=np.int64)
    jumps = {*breakpoints, times[-1]}
    S = len(A)
    many = getattr(ref, "many", None)
    if many is not None:
        H = np.r_[B - A, 0.0]
        ROW = np.r_[rows, n]
        end_side = np.where(np.isin(B, np.array(sorted(jumps), dtype=float)), -1, 1)
        ones = np.ones(S, dtype=np.int64)
        r, v = many(np.r_[A, A + (B - A) / 2, B, times[-1]], np.r_[ones, ones, end_side, 1])
        rv = np.hstack([r, v])  # (3 S + 1, 6): the starts, the middles, the ends, the end of the run
        REF = np.empty((S + 1, 18))
        REF[:S, 0:6], REF[:S, 6:12], REF[:S, 12:18] = rv[:S], rv[S:2 * S], rv[2 * S:3 * S]
        REF[S] = np.tile(rv[3 * S], 3)
        return Schedule(H, REF, ROW, n + 1)
    cache: dict[tuple[float, int], tuple[np.ndarray, np.ndarray]] = {}

    def at(t: float, side: int) -> tuple[np.ndarray, np.ndarray]:
        key = (t, side if t in jumps else 1)
        v = cache.get(key)
        if v is None:
            v = cache[key] = ref(t, key[1])
        return v

    H, ROW = np.zeros(S + 1), np.full(S + 1, -1, dtype=np.int64)
    parts = []
    for j, (a, b, row) in enumerate(zip(A.tolist(), B.tolist(), rows.tolist(), strict=True)):
        h = b - a
        H[j], ROW[j] = h, row
        parts.append(at(a, 1) + ref(a + h / 2) + at(b, -1))
    parts.append(at(times[-1], 1) * 3)
    ROW[S] = n
    REF = np.array(parts, dtype=float).reshape(S + 1, 18)  # one conversion of all (r_d, v_d) pairs
    return Schedule(H, REF, ROW, n + 1)


@dataclass
class TrajectoryArrays:
    """What the loop recorded: rows 0 .. n-1 are the recorded steps.

    Attributes:
        Y: (n, n_y) states y_k. rec: (n, 5 + n_q) ``[g, w, w_arm, qdot]``.
        ct: (n,) wall time of each step (all its sub-steps) [s].
        status: 0 ok, 1 non-finite velocity, 2 non-finite state after a step, 3 degenerate-state
            flag (the caller falls back to the SVD law).
        step: the recorded step during which the status arose.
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


def run_loop(kernel: Kernel, y0: np.ndarray, sched: Schedule, prm: np.ndarray, *, n_q: int) -> TrajectoryArrays:
    """Run the RK4 sub-steps of ``sched`` from y0 and record the rows."""
    n_sub = len(sched.H) - 1
    n_y, n_rec = len(y0), 5 + n_q
    Y = np.zeros((sched.n_rows, n_y))
    rec = np.zeros((sched.n_rows, n_rec))
    ct = np.zeros(sched.n_rows)
    H, REF = np.ascontiguousarray(sched.H, dtype=float), np.ascontiguousarray(sched.REF, dtype=float)
    ROW = np.ascontiguousarray(sched.ROW, dtype=np.int64)
    prm = np.ascontiguousarray(prm, dtype=float)
    if kernel.library is not None:
        fn = getattr(_cdll(str(kernel.library)), f"{kernel.name}_traj")
        status = np.zeros(2, dtype=np.int64)
        llp = ctypes.POINTER(ctypes.c_longlong)
        rc = fn(_dp(np.ascontiguousarray(y0, dtype=float)), _dp(H), _dp(REF), ROW.ctypes.data_as(llp), _dp(prm),
                ctypes.c_longlong(n_sub), _dp(Y), _dp(rec), _dp(ct), status.ctypes.data_as(llp))
        if rc != 0:
            raise RuntimeError(f"kernel {kernel.name} returned {rc}")
        st, j = int(status[0]), int(status[1])
    else:
        st, j = _python_loop(kernel, y0, H, REF, ROW, prm, Y, rec, ct)
    if st == 0:
        return TrajectoryArrays(Y, rec, ct, 0, sched.n_rows - 1)
    rows = ROW[:j + 1]
    k = int(rows[rows >= 0][-1])  # the recorded step the sub-step belongs to
    n = k if (st == 1 and ROW[j] >= 0) else k + 1
    bad = rec[k, 5:].copy() if (st == 1 and ROW[j] >= 0) else None
    return TrajectoryArrays(Y[:n], rec[:n], ct[:n], st, k, bad)


def _python_loop(kernel: Kernel, y0: np.ndarray, H: np.ndarray, REF: np.ndarray, ROW: np.ndarray,
                 prm: np.ndarray, Y: np.ndarray, rec: np.ndarray, ct: np.ndarray) -> tuple[int, int]:
    """The loop of :data:`DRIVER`, in Python over the graph step (no compiler)."""
    import time

    call = Buffered(kernel.function)
    n_y, n_sub = len(y0), len(H) - 1
    y = np.array(y0, dtype=float)
    row = 0
    for j in range(n_sub + 1):
        t0 = time.perf_counter()
        out = call(y, H[j:j + 1], REF[j], prm)[0]
        dt = time.perf_counter() - t0
        if ROW[j] >= 0:
            row = int(ROW[j])
            ct[row], Y[row], rec[row] = dt, y, out[n_y:-1]
        else:
            ct[row] += dt
        if not np.all(np.isfinite(out[n_y + 5:-1])):
            return 1, j
        if out[-1] != 0.0:
            return 3, j
        if j == n_sub:
            break
        if not np.all(np.isfinite(out[:n_y])):
            return 2, j
        y = out[:n_y].copy()
    return 0, n_sub


_LIBS: dict[str, ctypes.CDLL] = {}


def _cdll(path: str) -> ctypes.CDLL:
    lib = _LIBS.get(path)
    if lib is None:
        lib = _LIBS[path] = ctypes.CDLL(path)
    return lib
