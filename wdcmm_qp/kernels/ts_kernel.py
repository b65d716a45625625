"""The time-scaled QP control step (:class:`wdcmm_qp.qp.priority_law.TimeScaledLaw`), its two
stages and their certificates included, as one compiled function.

``ts_step``: ``(y, ref, prm, lim, prev, damp) -> [ydot, g, w, w_arm, qdot, info, flag]`` is, in
one call, what :meth:`TimeScaledLaw.step` does in Python at the state y = [p, phi_l, phi_r, tau]:

1. kinematics and the QP data at p (:mod:`.qp_data`: G, n, the metric M floored as the numpy
   metric floors it), and eq. (4) as a function of the progress rate sigma,
   ``x4(sigma) = sigma p_v + q0`` with ``p_v = G v`` (v: the path's tangent at tau) and
   ``q0 = G lambda_p (r_d(tau) - g) + n``; ``ref = [r_d(tau), v]`` [m], [m/s];
2. the limits' box at (theta, qdot_{k-1}) (:func:`.qp_kernel._box`) and the damper row
   ``a^T x >= lower`` with ``a = xi_arm``, ``lower = -gain (w_arm - c)``
   (:mod:`wdcmm_qp.qp.damper`; ``damp = [on, gain, c]``, c the floor with its margin times
   w_arm(0); off: the row ``0 >= -BIG``);
3. eq. (4) at sigma = 1 inside the box and the row: the step is x4(1) (no solver, d = 0 and its
   exact certificate, as the law's "closed form feasible");
4. otherwise the progress stage of :func:`wdcmm_qp.qp.priority.progress_stage` in z = (d0, s),
   then the WDCMM stage of :func:`~wdcmm_qp.qp.priority.wdcmm_stage` at sigma = 1 - s (the
   tracking slab of width tau around stage 1's ``delta = J (xp - x4)``, the damper row), each by
   DAQP with its certificate (:mod:`.stage_qp`), judged as
   :func:`~wdcmm_qp.qp.step_certificate.judge` judges it (``row_tol`` as the law's).

``ydot = [T(phi) qdot, qdot_wheels, sigma]``; ``info = [solved, primal, stationarity,
eq4_distance, row_violation, tracking_loss, sigma]`` (solved 0: step 3; the worst of both stages'
measures, as the law's certificate; eq4_distance NaN where a bound or the damper row is touched or
a stage was solved). ``flag`` is 1.0 when the step needs the Python law: a degenerate state, an
empty box, a stage whose certificate does not hold, or a non-finite input or result; a DAQP status
other than optimal makes the whole call return nonzero (the same hand-back).

``prm = [lambda_p, stationarity_tol, nu, eta, Lambda_D..., eta_floor, row_tol]``, ``lim`` and
``prev`` as in :mod:`.qp_kernel`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import casadi as ca

from ..kinematics import Kinematics, symbolic
from ..qp.priority import MU_LP, TAU_REL
from ..qp.step_certificate import PRIMAL_TOL
from ..robot import Robot
from .cache import Kernel
from .functions import _Parts
from .qp_data import qp_data_function
from .qp_kernel import BIG, _box, _floor_switch, _unsettled, daqp_options, lim_size, memo_kernel
from .stage_qp import stage_function

#: Entries of ``info``.
N_INFO = 7


def prm_size(n_q: int, n_free: int) -> int:
    return 6 + n_q - n_free


def _touched(d: ca.MX, lo: ca.MX, hi: ca.MX | float) -> ca.MX:
    """Whether d (here 0) lies within 1e-12 (1 + |d|) of lo or hi (as step_certificate._touches)."""
    tol = 1e-12 * (1.0 + ca.fabs(d))
    return ca.logic_or(ca.mmax(lo + tol - d) >= 0, ca.mmax(d - hi + tol) >= 0)


def stages_function(nq: int, settings: dict[str, Any], name: str, *, progress_only: bool = False) -> ca.Function:
    """``(J, M, p_v, q0, lb, ub, a, lower, stationarity_tol, row_tol) -> [qdot, sigma, primal,
    stationarity, row_violation, tracking_loss, ok]``: step 4 of the module docstring, the progress
    stage then the WDCMM stage at its sigma (ok: both certificates hold); ``progress_only``: the
    progress stage alone, ``[sigma, ok]`` (ok: its certificate holds)."""
    progress = stage_function(nq + 1, 4, settings, f"{name}_progress")
    wdcmm = stage_function(nq, 4, settings, f"{name}_wdcmm")
    J, M, pv, q0 = ca.MX.sym("J", 3, nq), ca.MX.sym("M", nq, nq), ca.MX.sym("pv", nq), ca.MX.sym("q0", nq)
    lb, ub, a, lower = ca.MX.sym("lb", nq), ca.MX.sym("ub", nq), ca.MX.sym("a", nq), ca.MX.sym("lower")
    stat_tol, row_tol = ca.MX.sym("stationarity_tol"), ca.MX.sym("row_tol")
    x4n = pv + q0
    # progress stage in z = (d0, s): min s + MU_LP/2 (d0^T M d0 + s^2), J d0 + s J p_v = 0, box, damper
    Hz = ca.diagcat(MU_LP * M, MU_LP)
    fz = ca.vertcat(ca.MX.zeros(nq), 1.0)
    Az = ca.vertcat(ca.horzcat(J, ca.mtimes(J, pv)), ca.horzcat(a.T, 0.0))
    zlo, zhi = ca.vertcat(lb - x4n, 0.0), ca.vertcat(ub - x4n, 1.0)
    row_lo = ca.vertcat(ca.MX.zeros(3), lower - ca.dot(a, x4n))
    row_hi = ca.vertcat(ca.MX.zeros(3), BIG)
    xs_n = ca.fmax(1.0, ca.mmax(ca.fabs(x4n)))
    z, _, _, _, p0_, r0_, s0_, _ = progress(Hz, fz, zlo, zhi, Az, row_lo, row_hi, ca.MX.zeros(nq + 1), xs_n)
    ok0 = ca.logic_and(ca.logic_and(p0_ <= PRIMAL_TOL, r0_ <= row_tol), s0_ <= stat_tol)
    sigma = ca.fmin(1.0, ca.fmax(0.0, 1.0 - z[-1]))
    if progress_only:
        return ca.Function(name, [J, M, pv, q0, lb, ub, a, lower, stat_tol, row_tol],
                           [ca.vertcat(sigma, ca.if_else(ok0, 1.0, 0.0))])
    x4 = sigma * pv + q0
    xp = ca.fmin(ca.fmax(x4n + z[:-1], lb), ub)  # on the path at rate sigma, inside the box
    delta = ca.mtimes(J, xp - x4)
    tau = TAU_REL * ca.fmax(1.0, ca.mmax(ca.fabs(ca.mtimes(J, x4))))
    A2 = ca.vertcat(J, a.T)
    lo2 = ca.vertcat(delta - tau, lower - ca.dot(a, x4))
    hi2 = ca.vertcat(delta + tau, BIG)
    xs = ca.fmax(1.0, ca.mmax(ca.fabs(x4)))
    x2, _, _, _, p2_, r2_, s2_, _ = wdcmm(M, ca.MX.zeros(nq), lb, ub, A2, lo2, hi2, x4, xs)
    ok2 = ca.logic_and(ca.logic_and(p2_ <= PRIMAL_TOL, r2_ <= row_tol), s2_ <= stat_tol)
    out = ca.vertcat(x2, sigma, ca.fmax(p0_, p2_), ca.fmax(s0_, s2_), ca.fmax(r0_, r2_),
                     ca.norm_2(ca.mtimes(J, x2 - x4)), ca.if_else(ca.logic_and(ok0, ok2), 1.0, 0.0))
    return ca.Function(name, [J, M, pv, q0, lb, ub, a, lower, stat_tol, row_tol], [out])


def ts_step_function(robot: Robot, free: tuple[int, ...], settings: dict[str, Any], name: str, *,
                     feedback: bool = False, progress_only: bool = False) -> ca.Function:
    """The ``ts_step`` function of the module docstring; ``feedback``: ``ref[:3]`` is the feedback
    ``lambda_p (r_d(tau) - g)`` [m/s] itself (the ``ts_fb_step`` kernel; ``prm[0]`` unused);
    ``progress_only``: the ``ts_progress`` function of the same inputs, ``[settled, unsettled]``:
    settled 1.0 where x4(1) is feasible or the progress stage certifies, 0.0 where it does not (the
    law then leaves the path, :meth:`~wdcmm_qp.qp.priority_law.TimeScaledLaw.step`); unsettled
    1.0 at a state the Python law takes anyway (a degenerate state, an empty box, a non-finite
    input: part of ``ts_step``'s flag)."""
    parts = _Parts(robot)
    nq, n_p = robot.n_q, parts.n_p
    data = qp_data_function(robot, free, f"{name}_data")
    floor = _floor_switch(robot, free, f"{name}_floor")
    sym = symbolic(Kinematics(robot))
    xi_arm = ca.Function(f"{name}_xi_arm", [sym["p"]], [sym["xi_arm"]])
    y, ref = ca.MX.sym("y", n_p + 3), ca.MX.sym("ref", 6)
    prm, lim, prev = ca.MX.sym("prm", prm_size(nq, len(free))), ca.MX.sym("lim", lim_size(nq)), ca.MX.sym("prev", nq)
    damp = ca.MX.sym("damp", 3)
    p = y[:n_p]
    out = data(p, prm[2:-1])
    o = 5 + 4 * nq
    g, w, w_arm = out[0:3], out[3], out[4]
    J = ca.reshape(out[5:5 + 3 * nq], 3, nq)
    G = ca.reshape(out[o:o + 3 * nq], nq, 3)
    nvec = out[o + 3 * nq:o + 4 * nq]
    M = floor(out[-1] != 0, J, prm[2:-1], ca.reshape(out[o + 4 * nq:o + 4 * nq + nq * nq], nq, nq))
    degenerate = out[-2]
    pv = ca.mtimes(G, ref[3:6])
    q0 = ca.mtimes(G, ref[0:3] if feedback else prm[0] * (ref[0:3] - g)) + nvec
    x4n = pv + q0
    lb, ub = _box(p[3:], lim, prev, nq)
    on = damp[0] != 0
    a = ca.if_else(on, xi_arm(p), ca.MX.zeros(nq))
    lower = ca.if_else(on, -damp[1] * (w_arm - damp[2]), -BIG)
    feasible = ca.logic_and(ca.logic_and(ca.mmin(x4n - lb) >= 0, ca.mmin(ub - x4n) >= 0), ca.dot(a, x4n) >= lower)
    # the stages only where needed: not at a feasible x4(1), nor where the step goes to Python anyway
    unsettled = ca.fmax(degenerate, _unsettled(ca.mmax(lb - ub) > 0, y, ref, prev, x4n, ca.vec(M), a, lower))
    if progress_only:
        prog = stages_function(nq, settings, f"{name}_progress", progress_only=True)
        res = ca.if_else(ca.logic_or(feasible, unsettled != 0), ca.vertcat(1.0, 1.0),
                         prog(J, M, pv, q0, lb, ub, a, lower, prm[1], prm[-1]), True)
        return ca.Function(name, [y, ref, prm, lim, prev, damp], [ca.vertcat(res[1], unsettled != 0)],
                           ["y", "ref", "prm", "lim", "prev", "damp"], ["out"])
    stages = stages_function(nq, settings, f"{name}_stages")
    skip = ca.vertcat(x4n, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    res = ca.if_else(ca.logic_or(feasible, unsettled != 0), skip,
                     stages(J, M, pv, q0, lb, ub, a, lower, prm[1], prm[-1]), True)
    qdot, sig = res[:nq], res[nq]
    primal, stat, rows, loss, ok = (res[nq + 1 + i] for i in range(5))
    # the certificate of d = 0 at a feasible x4(1): exact; its distance to eq. (4) NaN when touched
    touch = ca.logic_or(_touched(ca.MX.zeros(nq), lb - x4n, ub - x4n),
                        _touched(ca.MX(0.0), lower - ca.dot(a, x4n), BIG))
    dist = ca.if_else(ca.logic_and(feasible, ca.logic_not(touch)), 0.0, math.nan)
    solved = ca.if_else(feasible, 0.0, 1.0)
    flag = ca.fmax(ca.fmax(unsettled, ca.if_else(ok != 0, 0.0, 1.0)), _unsettled(ca.MX(0), qdot))
    ydot = ca.vertcat(parts.platform_rates(p[2], qdot), qdot[:2], sig)
    info = ca.vertcat(solved, primal, stat, dist, rows, loss, sig)
    return ca.Function(name, [y, ref, prm, lim, prev, damp], [ca.vertcat(ydot, g, w, w_arm, qdot, info, flag)],
                       ["y", "ref", "prm", "lim", "prev", "damp"], ["out"])


def ts_kernel(robot: Robot, free: tuple[int, ...], settings: dict[str, Any], *, feedback: bool = False,
              progress_only: bool = False, cache: str | Path | None = None) -> Kernel | None:
    """The compiled ``ts_step`` kernel (``feedback``: ``ts_fb_step``; ``progress_only``: ``ts_progress``;
    :func:`ts_step_function`), cached; None when CasADi ships no DAQP to link (a notice)."""
    opts = daqp_options(settings)
    base = "wdcmm_ts_fb_step" if feedback else "wdcmm_ts_step"
    if progress_only:
        base = "wdcmm_ts_progress_fb" if feedback else "wdcmm_ts_progress"
    return memo_kernel(base, robot, free, opts, lambda name: ts_step_function(
        robot, free, opts, name, feedback=feedback, progress_only=progress_only), cache=cache)
