"""N control steps in one call: the closed-form ``law`` kernel or the ``qp_step`` kernel over N states.

A C driver appended to the generated kernel loops over the rows of row-major arrays
(``P`` (N, 3+n), ``REF`` (N, 6) = ``[r_d, rdot_d]``, for the QP step ``PREV`` (N, 2+n)) and
writes one output row each (``[g, w, w_arm, qdot, ..., flag]``, as one call of the kernel). The
closed form's rows are split over the cores by OpenMP (the kernel has no memory: each thread has
its own work vectors); the QP step's rows run in one thread (DAQP inside keeps per-call memory).
A row whose call returns nonzero (e.g. a DAQP status other than optimal) gets flag 1. The caller
takes flagged rows in numpy (:meth:`wdcmm_qp.Controller.step_batch`).

Without OpenMP (a compiler that refuses ``-fopenmp``) the closed form is built without it, one
thread. Without a compiled library the rows are stepped one kernel call at a time.
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

from ..robot import Robot
from .cache import Kernel, load_kernel
from .functions import _LOADED, law_function, robot_description
from .trajectory import _cdll, _dp

#: Compiler flags of the closed form's batch kernel: OpenMP, and code for this machine's CPU
#: (the cache key includes the flags and the machine).
BATCH_FLAGS = ("-fopenmp", "-O3", "-march=native")

DRIVER = """
#include <stdlib.h>
CASADI_SYMBOL_EXPORT int {name}_batch(const casadi_real* P, const casadi_real* REF, const casadi_real* prm,
    const casadi_real* lim, const casadi_real* PREV, casadi_real* OUT, long long n) {{
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  if ({name}_work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return 1;
  int bad = 0;
  {pragma}
  {{
    const casadi_real** arg = malloc(sizeof(casadi_real*) * (size_t)(sz_arg > 5 ? sz_arg : 5));
    casadi_real** res = malloc(sizeof(casadi_real*) * (size_t)(sz_res > 1 ? sz_res : 1));
    casadi_int* iw = malloc(sizeof(casadi_int) * (size_t)(sz_iw > 0 ? sz_iw : 1));
    casadi_real* w = malloc(sizeof(casadi_real) * (size_t)(sz_w > 0 ? sz_w : 1));
    if (!arg || !res || !iw || !w) bad = 1;
    {pragma_for}
    for (long long i = 0; i < n; i++) {{
      if (bad) continue;
      arg[0] = P + i * {np}; arg[1] = REF + i * 6; arg[2] = prm;
      arg[3] = lim; arg[4] = PREV ? PREV + i * {nq} : 0;
      res[0] = OUT + i * {nout};
      if ({name}(arg, res, iw, w, 0)) OUT[i * {nout} + {nout} - 1] = 1.0;
    }}
    free(arg); free(res); free(iw); free(w);
  }}
  return bad;
}}
"""


def _driver(robot: Robot, nout: int, parallel: bool) -> Any:
    return lambda name: DRIVER.format(
        name=name, np=3 + robot.n_arm, nq=robot.n_q, nout=nout,
        pragma="#pragma omp parallel reduction(|:bad)" if parallel else "",
        pragma_for="#pragma omp for schedule(static)" if parallel else "")


def law_batch_kernel(robot: Robot, free: tuple[int, ...]) -> Kernel:
    """The closed-form ``law`` kernel with the OpenMP batch driver (cached; without OpenMP: one thread)."""
    desc = {"kind": "wdcmm_law_batch", "robot": robot_description(robot), "free": list(free)}
    memo = ("wdcmm_law_batch", repr(desc), "")
    k = _LOADED.get(memo)
    if k is None:
        nout = 5 + robot.n_q + 1
        k = load_kernel("wdcmm_law_batch", desc, lambda name: law_function(robot, free, name),
                        extra_c=_driver(robot, nout, True), flags=BATCH_FLAGS)
        if k.library is None:  # no OpenMP (or no compiler): one thread
            k = load_kernel("wdcmm_law_batch1", desc, lambda name: law_function(robot, free, name),
                            extra_c=_driver(robot, nout, False))
        _LOADED[memo] = k
    return k


class BatchCall:
    """One call of a kernel's batch driver over N rows (see module docstring).

    Args:
        kernel: a kernel built with the driver (``law`` or ``qp_step``). n_out: entries of its output row.
        n_p: entries of p (3 + n).
    """

    def __init__(self, kernel: Kernel, n_out: int, n_p: int) -> None:
        self.kernel, self.n_out, self.n_p = kernel, n_out, n_p
        self._fn = getattr(_cdll(str(kernel.library)), f"{kernel.name}_batch") if kernel.library else None

    def __call__(self, P: np.ndarray, REF: np.ndarray, prm: np.ndarray, lim: np.ndarray | None = None,
                 PREV: np.ndarray | None = None) -> np.ndarray:
        """The (N, n_out) output rows (inputs: float row-major arrays of N rows)."""
        n = P.shape[0]
        OUT = np.empty((n, self.n_out))
        if self._fn is None:  # the CasADi graph: one evaluation a row
            f = self.kernel.function
            for i in range(n):
                args = [P[i], REF[i], prm] + ([] if lim is None else [lim, PREV[i]])  # type: ignore[index]
                OUT[i] = np.asarray(f(*args)).ravel()
            return OUT
        null = ctypes.POINTER(ctypes.c_double)()
        rc = self._fn(_dp(P), _dp(REF), _dp(prm), null if lim is None else _dp(lim),
                      null if PREV is None else _dp(PREV), _dp(OUT), ctypes.c_longlong(n))
        if rc != 0:
            raise MemoryError(f"kernel {self.kernel.name}: no memory for the work vectors")
        return OUT


def qp_batch_kernel(robot: Robot, free: tuple[int, ...], settings: dict[str, Any]) -> Kernel | None:
    """The ``qp_step`` kernel with the (one-thread) batch driver, cached; None without CasADi's DAQP."""
    from .qp_kernel import daqp_flags, daqp_options, step_function

    flags = daqp_flags()
    if flags is None:
        return None
    opts = daqp_options(settings)
    desc = {"kind": "wdcmm_qp_step_batch", "robot": robot_description(robot), "free": list(free), "daqp": opts}
    memo = ("wdcmm_qp_step_batch", repr(desc), "")
    k = _LOADED.get(memo)
    if k is None:
        from .qp_kernel import N_INFO

        nout = 5 + robot.n_q + N_INFO + 1
        k = load_kernel("wdcmm_qp_step_batch", desc, lambda name: step_function(robot, free, opts, name),
                        extra_c=_driver(robot, nout, False), flags=flags)
        _LOADED[memo] = k
    return k
