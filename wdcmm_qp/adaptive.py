"""A closed-form law under an adaptive scipy integrator, its rate evaluated in compiled code.

:func:`wdcmm_qp.simulator.simulate_adaptive` integrates exactly as :func:`wdcmm_qp.simulator.simulate` does with an
adaptive method: scipy's ``solve_ivp`` with the same method, ``rtol`` and ``atol``, restarted at
every breakpoint of the reference with its one-sided values, recorded on the uniform grid with the
law re-evaluated at each recorded state. Only the rate ``p' = T(phi) qdot``, ``qdot`` from paper
eq. (4) at ``r' = rdot_d + lambda_p (r_d - g(p))``, is evaluated differently: by one call of the
compiled closed-form law kernel (:func:`wdcmm_qp.kernels.functions.law_kernel`; kinematics and
eq. (4) together, microseconds a call) instead of the CasADi kinematics plus the numpy SVD law.
The two agree to round-off at each evaluation; the step control then keeps the recorded arrays
within the integrator's tolerance of the Python path's (tests/test_adaptive.py).

Where the kernel cannot answer -- a degenerate state of the partitioned eq. (4) (its flag), a
non-finite rate, or the integrator giving up -- the whole run is made by the Python path instead
(SVD law; a run that stops early raises its :class:`~wdcmm_qp.errors.SimulationError`), and
``params["kernel"]["fallback"]`` says why.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from .kinematics import Kinematics
from .result import SimulationResult
from .robot import Robot

ADAPTIVE_LAWS = ("mvn", "gradient_projection", "wdcmm")
"""The laws :func:`wdcmm_qp.simulator.simulate_adaptive` evaluates in compiled code (the closed-form ones)."""


class _Fallback(Exception):
    """The kernel cannot give this rate; the run is made by the Python path."""


def applies(formulation_law: str, integrator: str) -> bool:
    """Whether :func:`wdcmm_qp.simulator.simulate_adaptive` runs this law and integrator in compiled code."""
    return integrator != "rk4" and formulation_law in ADAPTIVE_LAWS


def run_adaptive(robot: Robot, form: Any, kin: Kinematics, ref: Any, p0: np.ndarray, times: list[float],
                 params: dict[str, Any], *, integrator: str, rtol: float, atol: float,
                 cache: str | Path | None = None) -> tuple[SimulationResult | None, str]:
    """Integrate the closed-form ``form`` from p0 along the anchored reference ``ref``, recording at
    ``times`` [s] (the simulator's grid, breakpoints on it where they fall within 1e-9 h of it);
    ``(result, "")``, or ``(None, why)`` where the Python path must make the run (module docstring)."""
    from scipy.integrate import solve_ivp

    from .kernels.buffer import Buffered
    from .kernels.closed_form import structure
    from .kernels.functions import law_kernel

    free, law_prm = structure(form, robot.n_q)
    t0 = time.perf_counter()
    kernel = law_kernel(robot, free, cache=cache)
    load_s = time.perf_counter() - t0
    call = Buffered(kernel.function)
    P, R, PRM = call.inputs
    PRM[:] = np.r_[form.lambda_p, law_prm]
    out, ev = call.outputs[0], call.eval
    n_p, n_q = 3 + robot.n_arm, robot.n_q

    def law(t: float, y: np.ndarray, side: int) -> tuple[np.ndarray, np.ndarray]:
        """(r_d, qdot) at the state y and time t; the kernel's g, w, w_arm stay in ``out``."""
        r_d, v_d = ref(t, side)
        P[:] = y[:n_p]
        R[:3] = r_d
        R[3:] = v_d
        ev()
        if out[-1] != 0.0:
            raise _Fallback(f"degenerate state of the partitioned eq. (4) at t = {t:.6g} s; SVD law used")
        qdot = out[5:5 + n_q].copy()
        if not np.all(np.isfinite(qdot)):
            raise _Fallback(f"non-finite velocity at t = {t:.6g} s; Python path used")
        return r_d, qdot

    def rate(t: float, y: np.ndarray, side: int) -> np.ndarray:
        qdot = law(t, y, side)[1]
        return np.concatenate((kin.platform_rates(y[2], qdot), qdot[:2]))

    n = len(times)
    T, Y, RD, QD, REC, CT = (np.empty(n), np.empty((n, n_p + 2)), np.empty((n, 3)), np.empty((n, n_q)),
                             np.empty((n, 5)), np.empty(n))
    row = 0
    y = np.r_[p0, 0.0, 0.0]
    duration = ref.duration
    ends = [0.0, *ref.breakpoints, duration]
    try:
        for a, b in zip(ends[:-1], ends[1:], strict=True):  # restarted at every breakpoint, as simulate()
            grid = [tk for tk in times if a <= tk < b] + ([b] if b == duration else [])
            sol = solve_ivp(lambda tt, yy, b=b: rate(tt, yy, -1 if tt >= b else 1), (a, b), y,
                            method=integrator, t_eval=sorted({*grid, b}), rtol=rtol, atol=atol)
            if sol.status != 0:
                return None, f"integrator {integrator} stopped at t = {sol.t[-1]:.6g} s; Python path used"
            on_grid = set(grid)
            for tk, yk in zip(sol.t, sol.y.T, strict=True):
                if tk in on_grid:
                    c0 = time.perf_counter()
                    RD[row], QD[row] = law(float(tk), yk, 1)
                    CT[row] = time.perf_counter() - c0
                    T[row], Y[row], REC[row] = tk, yk, out[:5]
                    row += 1
            y = sol.y[:, -1]
    except _Fallback as why:
        return None, str(why)
    params = {**params, "kernel": {"name": kernel.name, "compiled": kernel.compiled, "cached": kernel.cached,
                                   "build_s": kernel.build_s, "load_s": load_s,
                                   "library": str(kernel.library) if kernel.library else None}}
    q = np.hstack([Y[:row, n_p:], Y[:row, 3:n_p]])
    res = SimulationResult(T[:row], q, Y[:row, :3].copy(), QD[:row], REC[:row, :3].copy(), RD[:row],
                           REC[:row, 3].copy(), REC[:row, 4].copy(), CT[:row], extra={}, params=params, events={})
    return res, ""
