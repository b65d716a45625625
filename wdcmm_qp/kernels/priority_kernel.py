"""The tracking-first QP step, both stages and their certificates, as one compiled function.

``tf_step``: ``(p, ref, prm, lim, prev) -> [g, w, w_arm, qdot, info, flag]`` is, in one call, what
:class:`~wdcmm_qp.qp.priority_law.TrackingFirstLaw` does in Python (stages of
:mod:`wdcmm_qp.qp.priority`):

1. kinematics and the QP data at p (:mod:`.qp_data`: ``x4 = G r' + n``, paper eq. (4), the metric
   M floored as the numpy metric floors it), ``xi_arm = d w_arm / dq`` and the box of the limits
   (:func:`.qp_kernel._box`: velocity box, joint-position bounds, acceleration bound ``prev -+ a dt``);
2. the damper row ``xi_arm^T x >= -gain (w_arm - target w_arm(0))`` (:mod:`wdcmm_qp.qp.damper`;
   off: its lower side at ``-BIG``);
3. x4 inside the box and the row: x = x4 (status 0, no solve; distance to eq. (4) 0, NaN when a
   bound or the row is touched, as :func:`~wdcmm_qp.qp.step_certificate.certify` measures it);
4. else the tracking stage ``min 1/2 |J d|^2 + mu/2 |d|^2`` over the box and the row, then the
   WDCMM stage ``min 1/2 d^T M d`` with the kept tracking (the strict slab ``|J d - delta| <= tau``,
   or with kappa > 0 the cube of :func:`~wdcmm_qp.qp.priority.tolerance_rows`) and the row, each
   one DAQP stage of :mod:`.stage_qp` (clipped into the box, KKT certificate): stage 1 judged at
   ``max(stationarity, STAGE1_STATIONARITY)``, stage 2 at the formulation's stationarity, both
   with primal <= ``PRIMAL_TOL`` and rows <= the row tolerance (status 1); a stage 2 that does not
   certify leaves stage 1's certified point (status 2, the law's ``secondary_failures``).

``info = [status, primal, stationarity, eq4_distance, row_violation, tracking_loss, secondary]``:
the status above, the certificate's measures (the worse of the two stages), ``|J (x - x4)|``
[m/s] and (in ``tf_rk4`` only) the number of status-2 stages of the RK4 step. ``flag`` 1.0: a
step the Python law takes instead (a degenerate state of the data, an empty box, a stage 1 that
does not certify, a non-finite value). A DAQP status other than optimal in either stage makes the
generated function return nonzero: the caller hands that step to the Python law too.

``prm = [lambda_p, stationarity, nu, eta, Lambda_D..., eta_floor, stage1_stationarity, row_tol,
kappa, damper, gain, target_w0]`` (``target_w0 = (floor + margin) w_arm(0)`` [-], ``damper`` 1.0
when on); ``lim``, ``prev`` as in :mod:`.qp_kernel`.

``tf_rk4``: the inputs and outputs of :func:`.qp_kernel.rk4_function` around ``tf_step``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import casadi as ca

from ..kinematics import Kinematics, symbolic
from ..qp.priority import MU_TRACK, TAU_REL
from ..qp.step_certificate import PRIMAL_TOL
from ..robot import Robot
from .cache import Kernel
from .functions import _Parts
from .qp_data import qp_data_function
from .qp_kernel import BIG, _box, _floor_switch, _unsettled, daqp_options, lim_size, memo_kernel
from .stage_qp import stage_function

#: Entries of ``info``.
N_INFO = 7
#: Largest ``primal_tol`` the compiled stages give DAQP (:func:`stage_options`) [rad/s].
STAGE_PRIMAL_TOL = 1e-12
#: Entries of ``prm`` after the weighted kernel's (``5 + n_d``).
N_EXTRA = 6


def prm_size(n_q: int, n_free: int) -> int:
    return 5 + n_q - n_free + N_EXTRA


def _xi_arm_function(robot: Robot, name: str) -> ca.Function:
    """``p -> xi_arm`` (2+n,): d w_arm / dq of :class:`~wdcmm_qp.kinematics.Kinematics`."""
    sym = symbolic(Kinematics(robot))
    return ca.Function(name, [sym["p"]], [sym["xi_arm"]])


def _householder(u: ca.MX) -> ca.MX:
    """The orthonormal basis of :func:`wdcmm_qp.qp.priority._basis_along` (columns, the first u)."""
    s = ca.if_else(u[0] <= 0.0, 1.0, -1.0)
    v = u + ca.vertcat(-s, 0.0, 0.0)
    return s * (ca.MX.eye(3) - 2.0 * ca.mtimes(v, v.T) / ca.dot(v, v))


def tolerance_rows(J: ca.MX, delta: ca.MX, kappa: ca.MX, tau: ca.MX) -> tuple[ca.MX, ca.MX, ca.MX]:
    """``(C, lc, uc)`` of :func:`wdcmm_qp.qp.priority.tolerance_rows` (the strict slab for kappa
    <= 0 or delta = 0, else the cube of half-width w along the basis of delta)."""
    rho = ca.norm_2(delta)
    cube = ca.logic_and(kappa > 0.0, rho > 0.0)
    R = (1.0 + kappa) * rho
    w = ca.fmax(math.sqrt(3.0) * tau, (ca.sqrt(ca.fmax(3.0 * R * R - 2.0 * rho * rho, 0.0)) - rho) / 3.0)
    Q = _householder(delta / ca.if_else(cube, rho, 1.0))
    C = ca.if_else(cube, ca.mtimes(Q.T, J), J)
    c0 = ca.if_else(cube, ca.mtimes(Q.T, delta), delta)
    half = ca.if_else(cube, w, tau)
    return C, c0 - half, c0 + half


def _touched(v: ca.MX, lo: ca.MX, hi: ca.MX) -> ca.MX:
    """Whether v is within ``1e-12 (1 + |v|)`` of a side (as the certificate's ``_touches``)."""
    tol = 1e-12 * (1.0 + ca.fabs(v))
    return ca.logic_or(ca.mmax(lo + tol - v) >= 0, ca.mmin(hi - tol - v) <= 0)


def _resolve_function(nq: int, settings: dict[str, Any], name: str) -> ca.Function:
    """``(J, M, x4, lb, ub, a, lo_row, xs, tol) -> [qdot, info[:6], ok1]``: items 4 of the module
    docstring (``tol = [stationarity, stage1_stationarity, row_tol, kappa]``)."""
    stage1 = stage_function(nq, 1, settings, f"{name}_s1")
    stage2 = stage_function(nq, 4, settings, f"{name}_s2")
    J, M, x4 = ca.MX.sym("J", 3, nq), ca.MX.sym("M", nq, nq), ca.MX.sym("x4", nq)
    lb, ub, a, lo_row = ca.MX.sym("lb", nq), ca.MX.sym("ub", nq), ca.MX.sym("a", nq), ca.MX.sym("lo_row")
    xs, tol = ca.MX.sym("xs"), ca.MX.sym("tol", 4)
    tol2, tol1, row_tol, kappa = ca.vertsplit(tol)
    inf, zero = ca.MX(math.inf), ca.MX.zeros(nq)
    # stage 1: the best tracking the box and the row allow
    H1 = ca.mtimes(J.T, J) + MU_TRACK * ca.MX.eye(nq)
    x1, d1, _, _, pr1, rw1, st1, _ = stage1(H1, zero, lb, ub, a.T, lo_row, inf, x4, xs)
    ok1 = ca.logic_and(ca.logic_and(pr1 <= PRIMAL_TOL, rw1 <= row_tol), st1 <= tol1)
    # stage 2: the eq. (4) metric with stage 1's tracking kept (slab or tolerance cube) and the row
    tau = TAU_REL * ca.fmax(1.0, ca.mmax(ca.fabs(ca.mtimes(J, x4))))
    C, lc, uc = tolerance_rows(J, ca.mtimes(J, d1), kappa, tau)
    x2, _, _, _, pr2, rw2, st2, _ = stage2(M, zero, lb, ub, ca.vertcat(C, a.T), ca.vertcat(lc, lo_row),
                                           ca.vertcat(uc, inf), x4, xs)
    ok2 = ca.logic_and(ca.logic_and(pr2 <= PRIMAL_TOL, rw2 <= row_tol), st2 <= tol2)
    qdot = ca.if_else(ok2, x2, x1)
    info = ca.vertcat(ca.if_else(ok2, 1.0, 2.0), ca.if_else(ok2, ca.fmax(pr1, pr2), pr1),
                      ca.if_else(ok2, ca.fmax(st1, st2), st1), math.nan, ca.if_else(ok2, ca.fmax(rw1, rw2), rw1),
                      ca.norm_2(ca.mtimes(J, qdot - x4)))
    ins = [J, M, x4, lb, ub, a, lo_row, xs, tol]
    return ca.Function(name, ins, [qdot, info, ca.if_else(ok1, 1.0, 0.0)])


def _inside_function(nq: int, name: str) -> ca.Function:
    """The same signature as :func:`_resolve_function` for x4 inside the box and the row: x4
    itself (status 0, no solve)."""
    J, M, x4 = ca.MX.sym("J", 3, nq), ca.MX.sym("M", nq, nq), ca.MX.sym("x4", nq)
    lb, ub, a, lo_row = ca.MX.sym("lb", nq), ca.MX.sym("ub", nq), ca.MX.sym("a", nq), ca.MX.sym("lo_row")
    xs, tol = ca.MX.sym("xs"), ca.MX.sym("tol", 4)
    touched = ca.logic_or(_touched(ca.MX.zeros(nq), lb - x4, ub - x4), _touched(ca.MX(0.0), lo_row, ca.MX(math.inf)))
    info = ca.vertcat(0.0, 0.0, 0.0, ca.if_else(touched, math.nan, 0.0), 0.0, 0.0)
    return ca.Function(name, [J, M, x4, lb, ub, a, lo_row, xs, tol], [x4, info, ca.MX(1.0)])


def step_function(robot: Robot, free: tuple[int, ...], settings: dict[str, Any], name: str) -> ca.Function:
    """The ``tf_step`` function of the module docstring."""
    nq, n = robot.n_q, robot.n_arm
    n_d = nq - len(free)
    data = qp_data_function(robot, free, f"{name}_data")
    floor = _floor_switch(robot, free, f"{name}_floor")
    xi_arm_f = _xi_arm_function(robot, f"{name}_xiarm")
    # x4 inside: no stage is solved (a switch on its own inputs, so neither branch runs the other)
    resolve = ca.Function.conditional(f"{name}_resolve", [_inside_function(nq, f"{name}_inside")],
                                      _resolve_function(nq, settings, f"{name}_stages"))
    p, ref = ca.MX.sym("p", 3 + n), ca.MX.sym("ref", 6)
    prm, lim, prev = ca.MX.sym("prm", prm_size(nq, len(free))), ca.MX.sym("lim", lim_size(nq)), ca.MX.sym("prev", nq)
    law_prm = prm[2:5 + n_d]
    extra = prm[5 + n_d:]
    tol = ca.vertcat(prm[1], extra[0:3])
    damper, gain, target = extra[3], extra[4], extra[5]
    out = data(p, law_prm)
    o = 5 + 4 * nq
    g, w, w_arm = out[0:3], out[3], out[4]
    J = ca.reshape(out[5:5 + 3 * nq], 3, nq)
    G = ca.reshape(out[o:o + 3 * nq], nq, 3)
    nvec = out[o + 3 * nq:o + 4 * nq]
    M = floor(out[-1] != 0, J, law_prm, ca.reshape(out[o + 4 * nq:o + 4 * nq + nq * nq], nq, nq))
    degenerate = out[-2]
    x4 = ca.mtimes(G, ref[3:6] + prm[0] * (ref[0:3] - g)) + nvec
    lb, ub = _box(p[3:], lim, prev, nq)
    a = xi_arm_f(p)
    lower = ca.if_else(damper != 0, -gain * (w_arm - target), -BIG)
    ax4 = ca.dot(a, x4)
    xs = ca.fmax(1.0, ca.mmax(ca.fabs(x4)))
    feasible = ca.logic_and(ca.logic_and(ca.mmin(x4 - lb) >= 0, ca.mmin(ub - x4) >= 0), ax4 >= lower)
    qdot, info, ok = resolve(ca.if_else(feasible, 0, 1), J, M, x4, lb, ub, a, lower - ax4, xs, tol)
    empty = ca.mmax(lb - ub) > 0
    bad = _unsettled(empty, p, ref, prev, x4, ca.vec(M), a, qdot, ca.vertcat(lower))
    flag = ca.fmax(ca.fmax(degenerate, 1.0 - ok), bad)
    return ca.Function(name, [p, ref, prm, lim, prev], [ca.vertcat(g, w, w_arm, qdot, info, 0.0, flag)],
                       ["p", "ref", "prm", "lim", "prev"], ["out"])


def tf_rk4_function(robot: Robot, free: tuple[int, ...], settings: dict[str, Any], name: str) -> ca.Function:
    """The ``tf_rk4`` function of the module docstring, as :func:`.qp_kernel.rk4_function` takes
    the weighted step: stage 1 with ``prev1`` and ``step1``, stages 2-4 with stage 1's velocity
    (``own`` 1) or ``prev2``; recorded: stage 1's outputs, info's last entry the number of
    status-2 evaluations of the four; flag: any stage's."""
    parts = _Parts(robot)
    nq, n_p = robot.n_q, parts.n_p
    step = step_function(robot, free, settings, f"{name}_step")
    y, h, ref = ca.MX.sym("y", n_p + 2), ca.MX.sym("h"), ca.MX.sym("ref", 18)
    prm, lim = ca.MX.sym("prm", prm_size(nq, len(free))), ca.MX.sym("lim", lim_size(nq))
    prev1, step1, prev2, own = ca.MX.sym("prev1", nq), ca.MX.sym("step1", nq), ca.MX.sym("prev2", nq), ca.MX.sym("own")
    lim1 = ca.vertcat(lim[:-nq], step1)
    nrec = 5 + nq + N_INFO

    def rates(yy: ca.MX, stage: int, lim_s: ca.MX, prev: ca.MX) -> tuple[ca.MX, ca.MX, ca.MX, ca.MX]:
        out = step(yy[:n_p], ref[6 * stage:6 * stage + 6], prm, lim_s, prev)
        qdot = out[5:5 + nq]
        second = ca.if_else(out[5 + nq] == 2.0, 1.0, 0.0)
        return ca.vertcat(parts.platform_rates(yy[2], qdot), qdot[:2]), out, out[-1], second

    k1, out1, f1, s1 = rates(y, 0, lim1, prev1)
    prev = ca.if_else(own != 0, out1[5:5 + nq], prev2)
    k2, _, f2, s2 = rates(y + h / 2 * k1, 1, lim, prev)
    k3, _, f3, s3 = rates(y + h / 2 * k2, 1, lim, prev)
    k4, _, f4, s4 = rates(y + h * k3, 2, lim, prev)
    y_next = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    flag = ca.fmax(ca.fmax(f1, f2), ca.fmax(f3, f4))
    return ca.Function(name, [y, h, ref, prm, lim, prev1, step1, prev2, own],
                       [ca.vertcat(y_next, out1[:nrec - 1], s1 + s2 + s3 + s4, flag)],
                       ["y", "h", "ref", "prm", "lim", "prev1", "step1", "prev2", "own"], ["out"])


def stage_options(settings: dict[str, Any]) -> dict[str, Any]:
    """The DAQP settings of the compiled stages: the backend's (:func:`.qp_kernel.daqp_options`)
    with ``primal_tol`` at most ``STAGE_PRIMAL_TOL``. CasADi's DAQP leaves a bound violated by
    more than the given ``primal_tol`` inactive on these stages (measured: 3.2e-8 at 1e-9, a
    WDCMM stage on the circle), which the certificate then refuses; the Python backend's DAQP
    activates it at 1e-9."""
    opts = daqp_options(settings)
    opts["primal_tol"] = min(float(opts.get("primal_tol", STAGE_PRIMAL_TOL)), STAGE_PRIMAL_TOL)
    return opts


def tf_kernel(robot: Robot, free: tuple[int, ...], settings: dict[str, Any], *, extra_c: Any = None,
              step: bool = False, cache: str | Path | None = None) -> Kernel | None:
    """The compiled ``tf_rk4`` kernel (with the C code ``extra_c(name)`` appended; ``step``: the
    ``tf_step`` kernel of one control step instead), cached; None when CasADi ships no DAQP to link
    (a one-line notice)."""
    opts = stage_options(settings)
    build = step_function if step else tf_rk4_function
    return memo_kernel("wdcmm_tf_step" if step else "wdcmm_tf_rk4", robot, free, opts,
                       lambda name: build(robot, free, opts, name), extra_c=extra_c, cache=cache)
