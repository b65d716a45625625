"""The whole QP control step, DAQP solve and certificate included, as one compiled function.

``qp_step``: ``(p, ref, prm, lim, prev) -> [g, w, w_arm, qdot, info, flag]`` is, in one call,
what the QP law of :mod:`.qp_law` does in Python for the ``weighted`` objective with box limits:

1. kinematics and the QP data at p (:mod:`.qp_data`): ``x4 = G r' + n`` (paper eq. (4)) with
   ``r' = rdot_d + lambda_p (r_d - g(p))``, the metric M (its spectrum floored as the numpy
   metric floors it, evaluated only where the data's ``low`` test says it may be needed) and the
   degenerate flag;
2. the limits' box at (theta, qdot_{k-1}), the operations of :meth:`.qp_step.FastBox.__call__`:
   velocity box, joint-position bounds clamped into it, acceleration bound ``prev -+ a dt``;
3. ``min 1/2 d^T M d`` over ``lb - x4 <= d <= ub - x4`` by DAQP (CasADi's ``conic`` plugin,
   generated C; its exit status other than optimal makes the whole call return nonzero, which
   the caller treats as a failed step), the bounds capped at ``+-DAQP_INF`` as the backend does;
4. ``qdot = clip(x4 + d, lb, ub)`` and the box certificate of :func:`.qp_step.box_certificate`
   at ``qdot - x4``, judged as :func:`~wdcmm_qp.qp.step_certificate.judge` judges it, and the
   certificate of eq. (4) itself at qdot (:mod:`.eq4_kernel`).

``info = [inside, primal, stationarity, eq4_distance, sensitivity, eq4_error]``: eq. (4) inside
the box (then d = 0 exactly: DAQP's unconstrained point with f = 0), the certificate's measures
(distance NaN when a bound is touched), and those of eq. (4) itself (:mod:`.eq4_kernel`: upper
bounds of the numpy certificate's sensitivity to rounding of J and of its forward error with its
rounding bound). ``flag`` is 1.0 when the step needs the
generic law: the degenerate flag of the data, an empty box, a certificate that fails, a step the
eq. (4) certificate does not settle (ill-conditioned, regularised, not checkable in double), or
a non-finite input or result (C's ``fmin`` / ``fmax`` would drop a NaN silently).

``prm = [lambda_p, stationarity_tol, nu, eta, Lambda_D..., eta_floor]``;
``lim = [vlb, vub, gain, pos_lower, pos_upper, step]`` (2+n, 2+n, 1, n, n, 2+n): the velocity
box [rad/s], the joint-position gain [1/s] and window [rad] (off: gain 1 and the window
``-+BIG``), the acceleration half-width ``a_max dt`` [rad/s] (off: ``BIG``); ``prev`` the
previous velocity [rad/s] (none: zeros with ``step = BIG``). ``BIG = 1e300``: finite, so no
``0 * inf``; a bound at ``-+BIG`` is inactive as the infinite one it stands for.

``qp_rk4``: ``(y, h, ref, prm, lim, prev1, step1, prev2, own) -> [y_next, g, w, w_arm, qdot,
info, flag]``: one RK4 step of four ``qp_step`` evaluations, as the simulator's loop takes it.
Stage 1 uses ``prev1`` with the half-width ``step1`` (the recorded previous velocity); stages
2-4 use stage 1's velocity when ``own`` is 1 (the first sub-step of a recorded step), else
``prev2`` (a sub-step after a breakpoint). Recorded: stage 1's outputs; flag: any stage's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..qp.eq4 import ETA_FLOOR
from ..robot import Robot
from .cache import Kernel, cache_dir, load_kernel, notice
from .closed_form import structure
from .eq4_kernel import eq4_certificate_function, settled
from .functions import _LOADED, _Parts, robot_description
from .qp_data import floored_metric_function, qp_data_function
from .qp_step import certificate_function, verdict_expr

#: Stand-in for an absent bound (finite, see module docstring).
BIG = 1e300
#: DAQP's infinity (as :data:`wdcmm_qp.qp.backends.daqp_backend.DAQP_INF`).
DAQP_INF = 1e30
#: DAQP settings passed to the generated solver (the keys CasADi's plugin takes).
DAQP_KEYS = ("primal_tol", "dual_tol", "zero_tol", "pivot_tol", "progress_tol", "cycle_tol", "iter_limit",
             "fval_bound", "rel_subopt", "abs_subopt")
#: Entries of ``info``.
N_INFO = 6


def daqp_options(settings: dict[str, Any]) -> dict[str, Any]:
    """The backend's DAQP settings that the generated solver takes."""
    return {k: settings[k] for k in DAQP_KEYS if k in settings}


def lim_size(n_q: int) -> int:
    return 3 * n_q + 1 + 2 * (n_q - 2)


def _floor_switch(robot: Robot, free: tuple[int, ...], name: str) -> ca.Function:
    """``(low, J, prm, M) -> M``: :func:`~.qp_data.floored_metric_function` where ``low`` is
    nonzero, else M itself; a switch on its own inputs, so that neither branch recomputes the data."""
    fl = floored_metric_function(robot, free, f"{name}_on")
    J, prm, M = (ca.MX.sym(n, fl.size1_in(i), fl.size2_in(i)) for i, n in enumerate(("J", "prm", "M")))
    keep = ca.Function(f"{name}_off", [J, prm, M], [M])
    return ca.Function.conditional(name, [keep], fl)


def step_data(robot: Robot, free: tuple[int, ...], name: str) -> Callable[[ca.MX, ca.MX], tuple[ca.MX, ...]]:
    """``(p, law_prm) -> (g, w, w_arm, J, xi, G, n, M, degenerate, W)``: the QP data at p
    (:func:`~.qp_data.qp_data_function` with J's SVD rows W, 3 x nq) unpacked, M floored only
    where the data's ``low`` flag says it may need to be (:func:`_floor_switch`)."""
    nq = robot.n_q
    data = qp_data_function(robot, free, f"{name}_data", rows=True)
    floor = _floor_switch(robot, free, f"{name}_floor")

    def call(p: ca.MX, law_prm: ca.MX) -> tuple[ca.MX, ...]:
        out, W = data(p, law_prm)
        o = 5 + 4 * nq
        J = ca.reshape(out[5:5 + 3 * nq], 3, nq)
        M = floor(out[-1] != 0, J, law_prm, ca.reshape(out[o + 4 * nq:o + 4 * nq + nq * nq], nq, nq))
        return (out[0:3], out[3], out[4], J, out[5 + 3 * nq:5 + 4 * nq], ca.reshape(out[o:o + 3 * nq], nq, 3),
                out[o + 3 * nq:o + 4 * nq], M, out[-2], ca.reshape(W, 3, nq))

    return call


def _box(th: ca.MX, lim: ca.MX, prev: ca.MX, nq: int) -> tuple[ca.MX, ca.MX]:
    """(lb, ub) of the limits at the joint angles th and the previous velocity (the operations of
    :meth:`.qp_step.FastBox.__call__`; ``lim`` as in the module docstring)."""
    n = nq - 2
    vlb, vub, gain = lim[0:nq], lim[nq:2 * nq], lim[2 * nq]
    plo, pup, step = lim[2 * nq + 1:2 * nq + 1 + n], lim[2 * nq + 1 + n:2 * nq + 1 + 2 * n], lim[-nq:]
    lo_p = ca.fmin(ca.fmax(gain * (plo - th), vlb[2:]), vub[2:])
    hi_p = ca.fmin(ca.fmax(gain * (pup - th), vlb[2:]), vub[2:])
    lb = ca.fmax(ca.vertcat(vlb[:2], ca.fmax(vlb[2:], lo_p)), prev - step)
    ub = ca.fmin(ca.vertcat(vub[:2], ca.fmin(vub[2:], hi_p)), prev + step)
    return lb, ub


def _unsettled(empty: ca.MX, *values: ca.MX) -> ca.MX:
    """1.0 for an empty box or a non-finite value among ``values`` (C's fmin / fmax drop a NaN, so
    a non-finite input would otherwise pass silently), else 0.0."""
    finite = ca.fabs(sum((ca.sum1(v) for v in values), ca.MX(0.0))) < math.inf
    return ca.if_else(ca.logic_or(empty, ca.logic_not(finite)), 1.0, 0.0)


def clipped_step_function(robot: Robot, free: tuple[int, ...], settings: dict[str, Any], name: str) -> ca.Function:
    """``clipped_step``: the inputs and outputs of ``qp_step`` for the clipped baseline (law =
    ``"clipped"``): eq. (4) in the closed form of :mod:`.closed_form`, clipped into the box.
    ``info = [inside, 0, NaN, NaN]`` (no QP, no certificate); ``flag``: the closed form's degenerate
    state, an empty box (the law relaxes it, in Python) or a non-finite value. ``settings``: unused."""
    from .functions import law_function

    nq, n = robot.n_q, robot.n_arm
    n_d = nq - len(free)
    law = law_function(robot, free, f"{name}_law")
    p, ref = ca.MX.sym("p", 3 + n), ca.MX.sym("ref", 6)
    prm, lim, prev = ca.MX.sym("prm", 5 + n_d), ca.MX.sym("lim", lim_size(nq)), ca.MX.sym("prev", nq)
    out = law(p, ref, ca.vertcat(prm[0], prm[2:-1]))
    g, w, w_arm, x4, degenerate = out[0:3], out[3], out[4], out[5:5 + nq], out[-1]
    lb, ub = _box(p[3:], lim, prev, nq)
    qdot = ca.fmin(ca.fmax(x4, lb), ub)
    inside = ca.logic_and(ca.mmin(x4 - lb) >= 0, ca.mmin(ub - x4) >= 0)
    flag = ca.fmax(degenerate, _unsettled(ca.mmax(lb - ub) > 0, p, ref, prev, x4))
    info = ca.vertcat(ca.if_else(inside, 1.0, 0.0), 0.0, math.nan, math.nan, math.nan, math.nan)
    return ca.Function(name, [p, ref, prm, lim, prev], [ca.vertcat(g, w, w_arm, qdot, info, flag)],
                       ["p", "ref", "prm", "lim", "prev"], ["out"])


def step_function(robot: Robot, free: tuple[int, ...], settings: dict[str, Any], name: str) -> ca.Function:
    """The ``qp_step`` function of the module docstring."""
    nq, n = robot.n_q, robot.n_arm
    n_d = nq - len(free)
    data = step_data(robot, free, name)
    cert = certificate_function(nq, f"{name}_cert")
    cert4 = eq4_certificate_function(nq, free, f"{name}_eq4")
    solver = ca.conic(f"{name}_daqp", "daqp", {"h": ca.Sparsity.dense(nq, nq), "a": ca.Sparsity(0, nq)},
                      {"daqp": daqp_options(settings), "error_on_fail": False})
    p, ref = ca.MX.sym("p", 3 + n), ca.MX.sym("ref", 6)
    prm, lim, prev = ca.MX.sym("prm", 5 + n_d), ca.MX.sym("lim", lim_size(nq)), ca.MX.sym("prev", nq)
    g, w, w_arm, J, xi, G, nvec, M, degenerate, W = data(p, prm[2:])
    rp = ref[3:6] + prm[0] * (ref[0:3] - g)
    x4 = ca.mtimes(G, rp) + nvec
    lb, ub = _box(p[3:], lim, prev, nq)
    lo, hi = lb - x4, ub - x4
    sol = solver(h=M, g=ca.DM.zeros(nq), lbx=ca.fmin(ca.fmax(lo, -DAQP_INF), DAQP_INF),
                 ubx=ca.fmin(ca.fmax(hi, -DAQP_INF), DAQP_INF))
    qdot = ca.fmin(ca.fmax(x4 + sol["x"], lb), ub)
    primal, stat, dist, ok = verdict_expr(cert(M, qdot - x4, lo, hi, x4), prm[1])
    # eq. (4) itself (:mod:`.eq4_kernel`): a step it does not settle goes to the law in Python
    e4 = cert4(J, W, xi, rp, qdot, ca.fmax(lb, -BIG), ca.fmin(ub, BIG), prm[2:])
    ok = ca.logic_and(ok, settled(e4))
    inside = ca.logic_and(ca.mmax(lo) <= 0, ca.mmin(hi) >= 0)
    empty = ca.mmax(lb - ub) > 0
    bad = _unsettled(empty, p, ref, prev, x4, ca.vec(M), qdot)
    flag = ca.fmax(ca.fmax(degenerate, ca.if_else(ok, 0.0, 1.0)), bad)
    info = ca.vertcat(ca.if_else(inside, 1.0, 0.0), primal, stat, dist, e4[0], e4[1] + e4[2])
    return ca.Function(name, [p, ref, prm, lim, prev], [ca.vertcat(g, w, w_arm, qdot, info, flag)],
                       ["p", "ref", "prm", "lim", "prev"], ["out"])


def rk4_function(robot: Robot, free: tuple[int, ...], settings: dict[str, Any], name: str, *,
                 clipped: bool = False, step_builder: Callable[..., ca.Function] | None = None) -> ca.Function:
    """The ``qp_rk4`` function of the module docstring (``clipped``: of :func:`clipped_step_function`;
    ``step_builder``: of another step function with ``qp_step``'s inputs, its row ``[g, w, w_arm,
    qdot, ..., flag]`` recorded whole but the flag)."""
    parts = _Parts(robot)
    nq, n_p = robot.n_q, parts.n_p
    build = step_builder or (clipped_step_function if clipped else step_function)
    step = build(robot, free, settings, f"{name}_step")
    y, h, ref = ca.MX.sym("y", n_p + 2), ca.MX.sym("h"), ca.MX.sym("ref", 18)
    prm, lim = ca.MX.sym("prm", step.size1_in(2)), ca.MX.sym("lim", lim_size(nq))
    prev1, step1, prev2, own = ca.MX.sym("prev1", nq), ca.MX.sym("step1", nq), ca.MX.sym("prev2", nq), ca.MX.sym("own")
    lim1 = ca.vertcat(lim[:-nq], step1)
    nrec = step.size1_out(0) - 1  # 5 + nq + N_INFO for qp_step

    def rates(yy: ca.MX, stage: int, lim_s: ca.MX, prev: ca.MX) -> tuple[ca.MX, ca.MX, ca.MX]:
        out = step(yy[:n_p], ref[6 * stage:6 * stage + 6], prm, lim_s, prev)
        qdot = out[5:5 + nq]
        return ca.vertcat(parts.platform_rates(yy[2], qdot), qdot[:2]), out, out[-1]

    k1, out1, f1 = rates(y, 0, lim1, prev1)
    prev = ca.if_else(own != 0, out1[5:5 + nq], prev2)
    k2, _, f2 = rates(y + h / 2 * k1, 1, lim, prev)
    k3, _, f3 = rates(y + h / 2 * k2, 1, lim, prev)
    k4, _, f4 = rates(y + h * k3, 2, lim, prev)
    y_next = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    flag = ca.fmax(ca.fmax(f1, f2), ca.fmax(f3, f4))
    return ca.Function(name, [y, h, ref, prm, lim, prev1, step1, prev2, own],
                       [ca.vertcat(y_next, out1[:nrec], flag)],
                       ["y", "h", "ref", "prm", "lim", "prev1", "step1", "prev2", "own"], ["out"])


def loop_inputs(law: Any, form: Any, n_q: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(prm, lim, step, step0) of the kernel and its loop for the bound QP law (module docstring
    of :mod:`.qp_kernel`)."""
    free, law_prm = structure(form, n_q)
    L, n = law.limits, n_q - 2
    prm = np.r_[form.lambda_p, getattr(law, "stationarity_tol", 1.0), law_prm, ETA_FLOOR]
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


def daqp_flags() -> tuple[str, ...] | None:
    """Compiler arguments for CasADi's bundled DAQP (headers, static library), or None if absent."""
    root = Path(ca.__file__).parent
    lib, inc = root / "libdaqpstat.a", root / "include" / "daqp"
    if not (lib.is_file() and inc.is_dir()):
        return None
    return (f"-I{root / 'include'}", str(lib))


def memo_kernel(base: str, robot: Robot, free: tuple[int, ...], opts: dict[str, Any],
                build: Callable[[str], ca.Function], *, daqp: bool = True, extra_c: Callable[[str], str] | None = None,
                cache: str | Path | None = None, what: str = "compiled QP steps") -> Kernel | None:
    """The kernel ``base`` of (robot, free coordinates, DAQP options ``opts``) built by ``build(name)``
    (with the C code ``extra_c`` appended), cached on disk and loaded once a process and cache
    directory; None when it links CasADi's DAQP (``daqp``) and CasADi ships none (a one-line notice
    that ``what`` run in Python)."""
    flags = daqp_flags() if daqp else ()
    if flags is None:
        notice(f"wdcmm-qp: CasADi ships no DAQP library to link; {what} run in Python",
               once="no-daqp" if what == "compiled QP steps" else f"no-daqp:{what}")
        return None
    desc = {"kind": base, "robot": robot_description(robot), "free": list(free), "daqp": opts}
    memo = (base, json.dumps(desc, sort_keys=True, default=str), str(cache_dir(cache)))
    k = _LOADED.get(memo)
    if k is None:
        k = load_kernel(base, desc, build, extra_c=extra_c, flags=flags, cache=cache)
        _LOADED[memo] = k
    return k


def qp_kernel(kind: str, robot: Robot, free: tuple[int, ...], settings: dict[str, Any], *,
              extra_c: Callable[[str], str] | None = None, cache: str | Path | None = None) -> Kernel | None:
    """The compiled ``qp_step``, ``qp_rk4``, ``clipped_step`` or ``clipped_rk4`` kernel (``kind``;
    with the C code ``extra_c`` appended), cached; None when a QP kernel cannot link CasADi's DAQP
    (a one-line notice)."""
    clipped = kind.startswith("clipped")
    opts = {} if clipped else daqp_options(settings)

    def build(name: str) -> ca.Function:
        if kind.endswith("_step"):
            return (clipped_step_function if clipped else step_function)(robot, free, opts, name)
        return rk4_function(robot, free, opts, name, clipped=clipped)

    return memo_kernel(f"wdcmm_{kind}", robot, free, opts, build, daqp=not clipped, extra_c=extra_c, cache=cache)
