"""The weighted QP step with the manipulability damper's row, as one compiled function.

``qpd_step``: ``(p, ref, prm, lim, prev) -> [g, w, w_arm, qdot, info, rows, flag]`` is, in one
call, what :class:`~wdcmm_qp.qp.law.QPLaw` does in Python for the ``weighted`` objective with box
limits and a ``[damper]``: the ``qp_step`` kernel of :mod:`.qp_kernel` with one general row,

1. kinematics and the QP data at p (:mod:`.qp_data`): ``x4 = G r' + n`` (paper eq. (4)), the metric
   M (floored where the numpy metric floors it), the degenerate flag;
2. the limits' box at (theta, qdot_{k-1}) (:func:`.qp_kernel._box`) and the damper's row
   ``xi_arm^T qdot >= -gain (w_arm - target)`` (:meth:`~wdcmm_qp.qp.damper.ManipulabilityDamper.row`,
   ``target = (floor + margin) w_arm(0)``), in the deviation ``d = qdot - x4``;
3. ``min 1/2 d^T M d`` over the box and the row by DAQP, polished and certified by
   :func:`.stage_qp.stage_function` (its KKT stationarity, box and row violations, as
   :func:`~wdcmm_qp.qp.step_certificate.certify` measures them), and eq. (4)'s distance where
   nothing is touched;
4. where the row is not active (as :func:`wdcmm_qp.qp.law._row_active` decides, within
   ``1e-9 (1 + |a^T d|)``), the eq. (4) certificate of :mod:`.eq4_kernel` at qdot, as the law
   checks it only then.

``info = [inside, primal, stationarity, eq4_distance, sensitivity, eq4_error]`` as ``qp_step``'s
(the last two NaN where the row is active: the law computes no eq. (4) certificate there), ``rows``
the row's violation [1/s]. ``flag`` 1.0 where the step needs the law in Python: the data's
degenerate flag, an empty box, a certificate that fails, an eq. (4) certificate that does not
settle, a non-finite value; a DAQP status other than optimal makes the call return nonzero.

``prm = [lambda_p, stationarity_tol, nu, eta, Lambda_D..., eta_floor, row_tol, gain, target]``;
``lim`` and ``prev`` as ``qp_step``'s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..qp.damper import MARGIN
from ..qp.step_certificate import EQ4_TOL, PRIMAL_TOL
from ..robot import Robot
from .cache import Kernel
from .eq4_kernel import eq4_certificate_function, settled
from .priority_kernel import _touched, _xi_arm_function, stage_options
from .qp_kernel import BIG, _box, _unsettled, lim_size, loop_inputs, memo_kernel, rk4_function, step_data
from .stage_qp import stage_function

#: Entries of ``prm`` after ``qp_step``'s.
N_EXTRA = 3
#: Activity tolerance of the damper row for the eq. (4) certificate (as the law's ``_row_active``).
ROW_ACTIVE_TOL = 1e-9


def step_function(robot: Robot, free: tuple[int, ...], settings: dict[str, Any], name: str) -> ca.Function:
    """The ``qpd_step`` function of the module docstring."""
    nq, n = robot.n_q, robot.n_arm
    n_d = nq - len(free)
    data = step_data(robot, free, name)
    xi_arm_f = _xi_arm_function(robot, f"{name}_xiarm")
    stage = stage_function(nq, 1, settings, f"{name}_qp")
    cert4 = eq4_certificate_function(nq, free, f"{name}_eq4")
    p, ref = ca.MX.sym("p", 3 + n), ca.MX.sym("ref", 6)
    prm, lim, prev = ca.MX.sym("prm", 5 + n_d + N_EXTRA), ca.MX.sym("lim", lim_size(nq)), ca.MX.sym("prev", nq)
    law_prm = prm[2:5 + n_d]
    row_tol, gain, target = prm[5 + n_d], prm[6 + n_d], prm[7 + n_d]
    g, w, w_arm, J, xi, G, nvec, M, degenerate, W = data(p, law_prm)
    rp = ref[3:6] + prm[0] * (ref[0:3] - g)
    x4 = ca.mtimes(G, rp) + nvec
    lb, ub = _box(p[3:], lim, prev, nq)
    a = xi_arm_f(p)
    lc = -gain * (w_arm - target) - ca.dot(a, x4)
    xs = ca.fmax(1.0, ca.mmax(ca.fabs(x4)))
    qdot, d, _, _, primal, rows, stat, _ = stage(M, ca.MX.zeros(nq), lb, ub, a.T, lc, math.inf, x4, xs)
    v = ca.dot(a, d)
    touched = ca.logic_or(_touched(d, lb - x4, ub - x4), _touched(v, lc, ca.MX(math.inf)))
    dist = ca.if_else(touched, math.nan, ca.mmax(ca.fabs(d)) / xs)
    ok = ca.logic_and(ca.logic_and(primal <= PRIMAL_TOL, rows <= row_tol),
                      ca.logic_and(stat <= prm[1], ca.logic_or(touched, dist <= EQ4_TOL)))
    row_active = v <= lc + ROW_ACTIVE_TOL * (1.0 + ca.fabs(v))
    e4 = cert4(J, W, xi, rp, qdot, ca.fmax(lb, -BIG), ca.fmin(ub, BIG), law_prm)
    ok = ca.logic_and(ok, ca.logic_or(row_active, settled(e4)))
    inside = ca.logic_and(ca.logic_and(ca.mmin(x4 - lb) >= 0, ca.mmin(ub - x4) >= 0), lc <= 0)
    bad = _unsettled(ca.mmax(lb - ub) > 0, p, ref, prev, x4, ca.vec(M), a, qdot, ca.vertcat(lc))
    flag = ca.fmax(ca.fmax(degenerate, ca.if_else(ok, 0.0, 1.0)), bad)
    nan = ca.MX(math.nan)
    info = ca.vertcat(ca.if_else(inside, 1.0, 0.0), primal, stat, dist, ca.if_else(row_active, nan, e4[0]),
                      ca.if_else(row_active, nan, e4[1] + e4[2]))
    return ca.Function(name, [p, ref, prm, lim, prev], [ca.vertcat(g, w, w_arm, qdot, info, rows, flag)],
                       ["p", "ref", "prm", "lim", "prev"], ["out"])


def qpd_prm(law: Any, form: Any, n_q: int, w_arm0: float) -> np.ndarray:
    """The kernel's ``prm`` (module docstring) for the bound weighted law with a damper."""
    d = law.damper
    target = (d.floor + min(MARGIN, (1.0 - d.floor) / 2)) * w_arm0
    return np.r_[loop_inputs(law, form, n_q)[0], max(PRIMAL_TOL, law.backend.tolerance), d.gain, target]


def qpd_kernel(robot: Robot, free: tuple[int, ...], settings: dict[str, Any], *, rk4: bool = False,
               extra_c: Callable[[str], str] | None = None, cache: str | Path | None = None) -> Kernel | None:
    """The compiled ``qpd_step`` kernel (``rk4``: ``qpd_rk4``, one RK4 step of four ``qpd_step``
    calls as :func:`.qp_kernel.rk4_function` takes them, with the C code ``extra_c(name)`` appended),
    cached; None when CasADi ships no DAQP to link (a one-line notice)."""
    opts = stage_options(settings)
    if rk4:
        return memo_kernel("wdcmm_qpd_rk4", robot, free, opts,
                           lambda name: rk4_function(robot, free, opts, name, step_builder=step_function),
                           extra_c=extra_c, cache=cache)
    return memo_kernel("wdcmm_qpd_step", robot, free, opts, lambda name: step_function(robot, free, opts, name),
                       cache=cache)
