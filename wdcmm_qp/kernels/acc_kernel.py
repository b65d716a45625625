"""The acceleration-level laws' control step and RK4 step as compiled functions (acc_derivation.md).

``acc_step``: ``(x, ref, prm, lim) -> [g, w, w_arm, qddot, info, flag]`` is, in one call, what
:mod:`wdcmm_qp.acc_simulation` does at one state ``x = [p, q']`` with the law of
:mod:`wdcmm_qp.acceleration`:

1. kinematics at p and the drift ``J' q'`` (acc. eq. (A1), CasADi's ``jtimes``, as
   :class:`~wdcmm_qp.acceleration.kinematics_term.AccelerationKinematics`);
2. the commanded acceleration ``a_d = r_d'' + K_v (r_d' - J q') + K_p (r_d - g)`` (eq. (A2)) and
   the closed form ``y = k_n (x4(r'_eff) - q')``, ``r'_eff = J q' + (a_d - J' q') / k_n``
   (eq. (A5); x4 = paper eq. (4) in the stable closed form of :mod:`.closed_form`);
3. ``acc_qp`` only: the box (A8) ``max(-a_max, (-v_max - q') / dt) <= q'' <= min(a_max, (v_max - q')
   / dt)``, the QP (A7) ``min 1/2 d^T M d`` over ``lb - y <= d <= ub - y`` with eq. (4)'s metric
   M (:func:`~.qp_data.metric_expr`, from the same Jacobi SVD of J as y), solved by DAQP
   (CasADi's ``conic`` plugin, generated C; a status other than optimal makes the call return
   nonzero), ``q'' = clip(y + d, lb, ub)`` and the certificate the Python
   law makes (:func:`~wdcmm_qp.qp.step_certificate.certify` on the deviation from y: bound
   violation, KKT stationarity, distance to y where no bound is touched).

``info = [inside, primal, stationarity, distance]`` (QP; zeros for the closed form). ``flag`` is
1.0 when the step needs the Python law: the closed form's degenerate state (wheel columns
parallel), dependent undamped columns, a metric whose spectrum the numpy metric floors (``low``
of :mod:`.qp_data`: near those states only; the floor is not compiled, which keeps the kernel
small), an empty box, a certificate that fails, a non-finite value.

``ref = [r_d, r_d', r_d'']`` [m, m/s, m/s^2]; ``prm = [kp, kv, kn, stationarity_tol, nu, eta,
Lambda_D..., eta_floor]``; ``lim = [a_max, v_max, dt]`` (2+n, 2+n, 1) [rad/s^2, rad/s, s], inf
where a limit is absent.

``acc_rk4``: ``(y, h, ref, prm, lim) -> [y_next, g, w, w_arm, qddot, info, flag]`` with
``y = [p, phi_l, phi_r, q']``: one RK4 step as the Python loop takes it. ``"continuous"``: the law
at each of the four stages (``ref`` holds the references at the start, middle and end, 27
numbers); ``"sampled"``: q'' of the first stage held, the plant integrated under it and
``q'_next = q' + h q''``. Recorded: the first stage's outputs; flag: any stage's.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..formulation import Formulation
from ..kinematics import Kinematics, symbolic
from ..qp.eq4 import ETA_FLOOR
from ..robot import Robot
from .cache import Kernel
from .closed_form import _damped, law_expr
from .functions import _Parts
from .linalg import pinv_apply, row_svd
from .qp_data import metric_expr
from .qp_kernel import DAQP_INF, _unsettled, daqp_options, memo_kernel
from .qp_step import certificate_function, verdict_expr

#: Entries of ``info``.
N_INFO = 4
#: The two ways the law acts on the plant (as :data:`wdcmm_qp.acc_simulation.CONTROLS`).
MODES = ("continuous", "sampled")


def structure(form: Formulation, n_q: int) -> tuple[tuple[int, ...], np.ndarray]:
    """(F, ``[nu, eta, Lambda_D...]``) of an acceleration-level formulation: the undamped coordinates
    (Lambda_i = 0) and eq. (4)'s runtime parameters.

    Raises:
        ConfigError: more than 2 undamped coordinates.
    """
    from ..errors import ConfigError

    lam = form.Lambda_diag(n_q)
    free = tuple(int(i) for i in np.flatnonzero(lam == 0.0))
    if len(free) > 2:
        raise ConfigError(f"the compiled kernel supports at most 2 undamped coordinates (Lambda_i = 0), "
                          f"got {len(free)}: {list(lam)}", name="Lambda", value=list(lam))
    return free, np.r_[form.nu, form.eta, lam[lam != 0.0]]


def step_inputs(law: Any, form: Formulation, n_q: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(prm, lim) of the kernel for the bound acceleration law (module docstring)."""
    _, law_prm = structure(form, n_q)
    g = law.gains
    prm = np.r_[g.kp, g.kv, g.kn, getattr(law, "stationarity_tol", 1.0), law_prm, ETA_FLOOR]
    acc = getattr(law, "acc_max", None)
    vel = getattr(law, "vel_max", None)
    full = [np.full(n_q, math.inf) if v is None else np.broadcast_to(np.asarray(v, dtype=float), (n_q,))
            for v in (acc, vel)]
    return prm, np.r_[full[0], full[1], dt]


class _Data:
    """The symbolic pieces of the step: kinematics, drift, a_d, r'_eff (SX)."""

    def __init__(self, robot: Robot) -> None:
        sym = symbolic(Kinematics(robot))
        self.parts = _Parts(robot)
        self.n_p, self.n_q = self.parts.n_p, robot.n_q
        p = ca.SX.sym("p", self.n_p)
        qd = ca.SX.sym("qd", self.n_q)
        g, J, w, w_arm, xi = self.parts.kinematics(p)
        drift = ca.jtimes(J @ qd, p, sym["T"] @ qd)  # eq. (A1), as AccelerationKinematics
        self._f = ca.Function("acc_kin", [p, qd], [g, J, w, w_arm, xi, drift])

    def at(self, x: ca.SX, ref: ca.SX, prm: ca.SX) -> tuple[ca.SX, ...]:
        """g, J, w, w_arm, xi, q', r'_eff at x = [p, q']."""
        p, qd = x[:self.n_p], x[self.n_p:]
        g, J, w, w_arm, xi, drift = self._f(p, qd)
        kp, kv, kn = prm[0], prm[1], prm[2]
        rdot = J @ qd
        a_d = ref[6:9] + kv * (ref[3:6] - rdot) + kp * (ref[0:3] - g)  # eq. (A2)
        return g, J, w, w_arm, xi, qd, rdot + (a_d - drift) / kn  # eq. (A5)


def closed_step_function(robot: Robot, free: tuple[int, ...], name: str) -> ca.Function:
    """``acc_step`` of the closed-form law ``acc_wdcmm`` (module docstring)."""
    data = _Data(robot)
    nq, n_d = robot.n_q, robot.n_q - len(free)
    x, ref = ca.SX.sym("x", data.n_p + nq), ca.SX.sym("ref", 9)
    prm, lim = ca.SX.sym("prm", 7 + n_d), ca.SX.sym("lim", 2 * nq + 1)
    g, J, w, w_arm, xi, qd, r_eff = data.at(x, ref, prm)
    x4, degenerate = law_expr(J, xi, r_eff, prm[4:-1], free)
    qdd = prm[2] * (x4 - qd)
    finite = ca.fabs(ca.sum1(x) + ca.sum1(ref) + ca.sum1(qdd)) < math.inf
    flag = ca.fmax(degenerate, ca.if_else(finite, 0.0, 1.0))
    return ca.Function(name, [x, ref, prm, lim], [ca.vertcat(g, w, w_arm, qdd, ca.SX.zeros(N_INFO), flag)],
                       ["x", "ref", "prm", "lim"], ["out"])


def _qp_data_function(robot: Robot, free: tuple[int, ...], name: str) -> ca.Function:
    """``(x, ref, prm) -> [g, w, w_arm, y, vec(M), dep, low]``: the closed form y (eq. (A5))
    and eq. (4)'s metric M with its flags (:func:`~.qp_data.metric_expr`), from one Jacobi SVD of J."""
    data = _Data(robot)
    nq, n_d = robot.n_q, robot.n_q - len(free)
    x, ref, prm = ca.SX.sym("x", data.n_p + nq), ca.SX.sym("ref", 9), ca.SX.sym("prm", 7 + n_d)
    g, J, w, w_arm, xi, qd, r_eff = data.at(x, ref, prm)
    law_prm = prm[4:]
    nu, eta = law_prm[0], law_prm[1]
    V, rows = row_svd(J)
    jp_r, jpj_xi = pinv_apply(V, rows, r_eff, xi)
    x_damped, degenerate = _damped(J, r_eff, eta, law_prm[2:-1], free)
    damped = eta > 0
    x4 = ca.if_else(damped, x_damped, jp_r) + nu * (xi - jpj_xi)  # paper eq. (4), as law_expr
    M, free_dep, low = metric_expr(J, rows, law_prm, free)
    dep = ca.if_else(damped, ca.fmax(degenerate, free_dep), 0.0)
    y = prm[2] * (x4 - qd)
    return ca.Function(name, [x, ref, prm], [ca.vertcat(g, w, w_arm, y, ca.vec(M), dep, low)])


def qp_step_function(robot: Robot, free: tuple[int, ...], settings: dict[str, Any], name: str) -> ca.Function:
    """``acc_step`` of the QP law ``acc_qp`` (module docstring)."""
    nq, n_p, n_d = robot.n_q, 3 + robot.n_arm, robot.n_q - len(free)
    pre = _qp_data_function(robot, free, f"{name}_data")
    cert = certificate_function(nq, f"{name}_cert")
    solver = ca.conic(f"{name}_daqp", "daqp", {"h": ca.Sparsity.dense(nq, nq), "a": ca.Sparsity(0, nq)},
                      {"daqp": daqp_options(settings), "error_on_fail": False})
    x, ref = ca.MX.sym("x", n_p + nq), ca.MX.sym("ref", 9)
    prm, lim = ca.MX.sym("prm", 7 + n_d), ca.MX.sym("lim", 2 * nq + 1)
    out = pre(x, ref, prm)
    y = out[5:5 + nq]
    M = ca.reshape(out[5 + nq:5 + nq + nq * nq], nq, nq)  # unfloored: a step that needs the floor is flagged
    qd = x[n_p:]
    amax, vmax, dt = lim[:nq], lim[nq:2 * nq], lim[2 * nq]
    lb = ca.fmax(-amax, (-vmax - qd) / dt)  # eq. (A8)
    ub = ca.fmin(amax, (vmax - qd) / dt)
    lo, hi = lb - y, ub - y
    sol = solver(h=M, g=ca.DM.zeros(nq), lbx=ca.fmin(ca.fmax(lo, -DAQP_INF), DAQP_INF),
                 ubx=ca.fmin(ca.fmax(hi, -DAQP_INF), DAQP_INF))
    qdd = ca.fmin(ca.fmax(y + sol["x"], lb), ub)
    primal, stat, dist, ok = verdict_expr(cert(M, qdd - y, lo, hi, y), prm[3])
    inside = ca.logic_and(ca.mmax(lo) <= 0, ca.mmin(hi) >= 0)
    bad = _unsettled(ca.mmax(lb - ub) > 0, x, ref, y, ca.vec(M), qdd)
    flag = ca.fmax(ca.fmax(ca.fmax(out[-2], out[-1]), ca.if_else(ok, 0.0, 1.0)), bad)
    info = ca.vertcat(ca.if_else(inside, 1.0, 0.0), primal, stat, dist)
    return ca.Function(name, [x, ref, prm, lim], [ca.vertcat(out[:5], qdd, info, flag)],
                       ["x", "ref", "prm", "lim"], ["out"])


def rk4_function(robot: Robot, free: tuple[int, ...], settings: dict[str, Any], name: str, *, qp: bool,
                 mode: str) -> ca.Function:
    """``acc_rk4`` of the module docstring (``qp``: the law ``acc_qp``; ``mode``: one of :data:`MODES`)."""
    parts = _Parts(robot)
    nq, n_p, n_d = robot.n_q, parts.n_p, robot.n_q - len(free)
    step = (qp_step_function(robot, free, settings, f"{name}_step") if qp
            else closed_step_function(robot, free, f"{name}_step"))
    ny = n_p + 2 + nq
    y, h, ref = ca.MX.sym("y", ny), ca.MX.sym("h"), ca.MX.sym("ref", 27)
    prm, lim = ca.MX.sym("prm", 7 + n_d), ca.MX.sym("lim", 2 * nq + 1)

    def law(yy: ca.MX, stage: int) -> ca.MX:
        return step(ca.vertcat(yy[:n_p], yy[n_p + 2:]), ref[9 * stage:9 * stage + 9], prm, lim)

    def plant(yy: ca.MX, qdd: ca.MX) -> ca.MX:
        qd = yy[n_p + 2:]
        return ca.vertcat(parts.platform_rates(yy[2], qd), qd[:2], qdd)

    out1 = law(y, 0)
    u = out1[5:5 + nq]
    nrec = 5 + nq + N_INFO
    flag = out1[-1]
    s1 = plant(y, u)
    if mode == "sampled":
        s2 = plant(y + h / 2 * s1, u)
        s3 = plant(y + h / 2 * s2, u)
        s4 = plant(y + h * s3, u)
        y_next = y + h / 6 * (s1 + 2 * s2 + 2 * s3 + s4)
        y_next = ca.vertcat(y_next[:n_p + 2], y[n_p + 2:] + h * u)
    else:  # the law at each stage, as the Python loop's rates
        y2 = y + h / 2 * s1
        o2 = law(y2, 1)
        s2 = plant(y2, o2[5:5 + nq])
        y3 = y + h / 2 * s2
        o3 = law(y3, 1)
        s3 = plant(y3, o3[5:5 + nq])
        y4 = y + h * s3
        o4 = law(y4, 2)
        s4 = plant(y4, o4[5:5 + nq])
        y_next = y + h / 6 * (s1 + 2 * s2 + 2 * s3 + s4)
        flag = ca.fmax(ca.fmax(flag, o2[-1]), ca.fmax(o3[-1], o4[-1]))
    return ca.Function(name, [y, h, ref, prm, lim], [ca.vertcat(y_next, out1[:nrec], flag)],
                       ["y", "h", "ref", "prm", "lim"], ["out"])


def acc_kernel(robot: Robot, free: tuple[int, ...], settings: dict[str, Any] | None, *, mode: str,
               extra_c: Any = None, cache: str | Path | None = None) -> Kernel | None:
    """The compiled ``acc_rk4`` kernel (with the C loop ``extra_c``) of the closed form
    (``settings`` None) or of the QP (DAQP ``settings``), cached; None when the QP kernel cannot
    link CasADi's DAQP (a one-line notice)."""
    qp = settings is not None
    opts = daqp_options(settings) if settings is not None else {}
    return memo_kernel(f"wdcmm_acc_{'qp' if qp else 'cf'}_{mode}", robot, free, opts,
                       lambda name: rk4_function(robot, free, opts, name, qp=qp, mode=mode), daqp=qp,
                       extra_c=extra_c, cache=cache, what="compiled acceleration-level QP runs")
