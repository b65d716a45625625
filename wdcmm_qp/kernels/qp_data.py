"""The data of one QP control step (paper eq. (4) as a QP in deviation form) as CasADi expressions.

The QP of :mod:`wdcmm_qp.qp.eq4` is ``min 1/2 d^T M d`` over ``lb - x4 <= d <= ub - x4`` with
``x4`` = eq. (4). Everything but the box (which depends on q and the previous velocity, computed
by the law) comes from one call ``(p, prm) -> [g, w, w_arm, J, xi, G, n, M, dep, low]``:

* ``x4 = G r' + n``: eq. (4) is linear in r', so the kernel returns ``G = A^+ [I; 0]``
  ((2+n) x 3, the columns ``A^+ [e_i; 0]`` of the stable form of :mod:`.closed_form`) and
  ``n = nu (I - J^+ J) xi``; r' (which needs g) is applied by the caller.
* ``M``, the metric of :func:`wdcmm_qp.qp.eq4.metric`: for eta > 0,
  ``J^T J + max(eta, eta_floor)^2 Lambda^2``; for eta = 0,
  ``V diag(max(s, eta_floor)^2) V^T + N_J`` over the kept singular pairs of J, from the same
  Jacobi SVD, with its spectrum floor in closed form (every eigenvalue raised to
  ``c = eta_floor^2 max(1, lambda_max)``), so it is the numpy metric at every state.
* ``dep``: the degenerate state of the closed form, or undamped columns of J with
  ``sigma_min(J_F) <= 1e-8 max(sigma_max(J_F), 1)`` (then the metric needs ``N_A``): the caller
  uses the numpy QP step.
* ``low`` (eta > 0): a metric whose spectrum the numpy metric floors
  (``lambda_min(M) < eta_floor^2 max(1, lambda_max)``, always for eta well below eta_floor), detected
  without an eigen-decomposition: an LDL^T factorization of ``M - c I`` with
  ``c = eta_floor^2 max(1, trace M)`` (>= that floor) has a pivot <= 0 exactly when
  ``lambda_min(M) <= c``. Then M is the unfloored one; :func:`floored_metric_function` floors it (the
  compiled QP step evaluates it only then), or the caller uses the numpy QP step.

``prm = [nu, eta, Lambda_D..., eta_floor]``. Units: p as in :mod:`.functions`, G [rad/m], n and
x4 [rad/s].
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca

from ..robot import Robot
from .cache import Kernel
from .closed_form import _damped
from .functions import _load, _Parts
from .linalg import RCOND, SWEEPS, gram, pinv_apply, row_svd

#: Dependence threshold of the undamped columns (as :func:`wdcmm_qp.qp.eq4.metric`).
FREE_TOL = 1e-8
#: Jacobi sweeps of the floored metric's eigen-pairs (8 rows; 6 reach rounding, measured).
FLOOR_SWEEPS = 6


def _free_dependent(J: ca.SX, free: tuple[int, ...]) -> ca.SX:
    """1.0 when the undamped columns are (nearly) dependent (|F| <= 2)."""
    if not free:
        return ca.SX(0.0)
    if len(free) == 1:
        s = ca.norm_2(J[:, free[0]])
        return ca.if_else(s <= FREE_TOL * ca.fmax(s, 1.0), 1.0, 0.0)
    j1, j2 = J[:, free[0]], J[:, free[1]]
    a, b, c = ca.dot(j1, j1), ca.dot(j2, j2), ca.dot(j1, j2)
    smax = ca.sqrt((a + b) / 2 + ca.sqrt(((a - b) / 2) ** 2 + c * c))
    smin = ca.norm_2(ca.cross(j1, j2)) / ca.fmax(smax, 1e-300)  # sigma_min sigma_max = |j1 x j2|
    return ca.if_else(smin <= FREE_TOL * ca.fmax(smax, 1.0), 1.0, 0.0)


def _spectrum_low(M: ca.SX, c: ca.SX) -> ca.SX:
    """1.0 when ``M - c I`` is not positive definite (an LDL^T pivot <= 0), else 0.0."""
    n = M.shape[0]
    A = M - c * ca.SX.eye(n)
    L = [[ca.SX(0.0)] * n for _ in range(n)]
    d: list[ca.SX] = []
    low = ca.SX(0.0)
    for k in range(n):
        dk = A[k, k] - sum((L[k][j] * L[k][j] * d[j] for j in range(k)), ca.SX(0.0))
        low = ca.fmax(low, ca.if_else(dk <= 0, 1.0, 0.0))
        d.append(dk)
        for i in range(k + 1, n):
            L[i][k] = (A[i, k] - sum((L[i][j] * L[k][j] * d[j] for j in range(k)), ca.SX(0.0))) / dk
    return low


def qp_data_expr(J: ca.SX, xi: ca.SX, prm: ca.SX, free: tuple[int, ...], *,
                 svd: tuple[ca.SX, list[ca.SX]] | None = None, case: str | None = None
                 ) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """G, n, M, dep, low of the module docstring and the rows W (3 x nq) of J's Jacobi SVD
    (``svd``: that SVD, ``(V, rows)`` of :func:`~.linalg.row_svd`, computed by the caller).
    ``case``: ``"damped"`` (eta > 0) or ``"plain"`` (eta = 0) builds that case only; None both,
    chosen by eta at run time."""
    nq = J.shape[1]
    nu, eta, lam_d = prm[0], prm[1], prm[2:-1]
    V, rows = row_svd(J) if svd is None else svd
    damped = eta > 0
    cols: list[ca.SX] = []
    flags = []
    for i in range(3):
        e = ca.SX.zeros(3, 1)
        e[i] = 1.0
        fl = ca.SX(0.0)
        if case != "damped":
            jp_e, _ = pinv_apply(V, rows, e, ca.SX.zeros(nq, 1))
            cols.append(jp_e)
        if case != "plain":
            xd, fl = _damped(J, e, eta, lam_d, free)
            cols.append(xd if case == "damped" else ca.if_else(damped, xd, cols.pop()))
        flags.append(fl)
    _, jpj_xi = pinv_apply(V, rows, ca.SX.zeros(3, 1), xi)
    n = nu * (xi - jpj_xi)
    M, free_dep, low = metric_expr(J, rows, prm, free, case=case)
    dep = ca.SX(0.0) if case == "plain" else ca.fmax(ca.fmax(flags[0], flags[1]), ca.fmax(flags[2], free_dep))
    if case is None:
        dep = ca.if_else(damped, dep, 0.0)
    return ca.horzcat(*cols), n, M, dep, low, ca.vertcat(*rows)


def metric_expr(J: ca.SX, rows: list[ca.SX], prm: ca.SX, free: tuple[int, ...], *, case: str | None = None
                ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """M, the dependence flag of the undamped columns and ``low`` (module docstring) from J and the
    rows of its Jacobi SVD (:func:`~.linalg.row_svd`); ``prm = [nu, eta, Lambda_D..., eta_floor]``;
    ``case`` as for :func:`qp_data_expr`."""
    nq = J.shape[1]
    eta, lam_d, floor = prm[1], prm[2:-1], prm[-1]
    damped = eta > 0
    lam = ca.SX.zeros(nq, 1)
    dmp = [i for i in range(nq) if i not in free]
    for k, i in enumerate(dmp):
        lam[i] = lam_d[k]
    e_eff = ca.fmax(eta, floor)
    M_damped = gram(J) + ca.diag((e_eff * lam) ** 2)
    low_damped = _spectrum_low(M_damped, floor * floor * ca.fmax(1.0, ca.trace(M_damped)))
    if case == "damped":
        return M_damped, _free_dependent(J, free), low_damped
    s2 = [ca.dot(w, w) for w in rows]
    smax2 = s2[0]
    for v in s2[1:]:
        smax2 = ca.fmax(smax2, v)
    # eta = 0: eigenvalues max(sigma_i, floor)^2 on the kept rows, 1 on the rest, each floored at
    # c = floor^2 max(1, lambda_max) (the numpy metric's spectrum floor, in closed form)
    keeps = [v > RCOND * RCOND * smax2 for v in s2]
    lmax = ca.SX(1.0)
    for v, keep in zip(s2, keeps, strict=True):
        lmax = ca.fmax(lmax, ca.if_else(keep, ca.fmax(v, floor * floor), 0.0))
    c = floor * floor * lmax
    one = ca.fmax(1.0, c)
    M_plain = one * ca.SX.eye(nq)
    for w, v, keep in zip(rows, s2, keeps, strict=True):
        # (max(sigma^2, floor^2, c) - max(1, c)) v_i v_i^T with v_i = w_i / sigma_i
        M_plain += ca.if_else(keep, (ca.fmax(ca.fmax(v, floor * floor), c) - one) / v, 0.0) * (w.T @ w)
    if case == "plain":
        return M_plain, _free_dependent(J, free), ca.SX(0.0)
    return ca.if_else(damped, M_damped, M_plain), _free_dependent(J, free), ca.if_else(damped, low_damped, 0.0)


def _sweep_function(m: int, k: int, name: str) -> ca.Function:
    """One cyclic sweep of :func:`~.linalg.row_svd` as a function ``(W, V) -> (W', V')`` (W m x k,
    V m x m), so that the sweeps of :func:`floored_metric_function` are one generated routine."""
    W, V = ca.SX.sym("W", m, k), ca.SX.sym("V", m, m)
    Vn, rows = row_svd(W, sweeps=1, start=V)
    return ca.Function(name, [W, V], [ca.vertcat(*rows), Vn])


def _floor_from_rows(W: ca.SX, V: ca.SX, prm: ca.SX, M: ca.SX) -> ca.SX:
    """``V max(lambda, c) V^T`` with ``lambda_i = |w_i|^2`` (the rows of W), ``c = eta_floor^2
    max(1, lambda_max)``, when ``lambda_min < c``; else M."""
    nq, floor = M.shape[0], prm[-1]
    ev = [ca.dot(W[i, :], W[i, :]) for i in range(nq)]
    lmax, lmin = ev[0], ev[0]
    for v in ev[1:]:
        lmax, lmin = ca.fmax(lmax, v), ca.fmin(lmin, v)
    c = floor * floor * ca.fmax(1.0, lmax)
    Mf = ca.SX.zeros(nq, nq)
    for i, v in enumerate(ev):
        Mf += ca.fmax(v, c) * (V[:, i] @ V[:, i].T)
    return ca.if_else(lmin < c, 0.5 * (Mf + Mf.T), M)


def floored_metric_function(robot: Robot, free: tuple[int, ...], name: str, *, sweeps: int = FLOOR_SWEEPS
                            ) -> ca.Function:
    """``(J, prm, M) -> M_floored``: the damped metric M (eta > 0) with its spectrum floored as the
    numpy metric floors it: ``Q max(lambda, c) Q^T``, ``c = eta_floor^2 max(1, lambda_max)``, when
    ``lambda_min < c``, else M itself. The eigen-pairs of ``M = A^T A``, ``A = [J; e Lambda]``,
    from the one-sided Jacobi SVD of the rows of A^T (no squaring of A's condition number; each
    sweep one call of the same generated routine). J 3 x (2+n), M column-major."""
    nq = robot.n_q
    n_d = nq - len(free)
    J, prm, M = ca.SX.sym("J", 3, nq), ca.SX.sym("prm", 3 + n_d), ca.SX.sym("M", nq, nq)
    eta, lam_d, floor = prm[1], prm[2:-1], prm[-1]
    lam = ca.SX.zeros(nq, 1)
    for k, i in enumerate(i for i in range(nq) if i not in free):
        lam[i] = lam_d[k]
    start = ca.Function(f"{name}_a", [J, prm], [ca.horzcat(J.T, ca.diag(ca.fmax(eta, floor) * lam))])
    Wx, Vx = ca.SX.sym("W", nq, 3 + nq), ca.SX.sym("V", nq, nq)
    end = ca.Function(f"{name}_m", [Wx, Vx, prm, M], [_floor_from_rows(Wx, Vx, prm, M)])
    sweep = _sweep_function(nq, 3 + nq, f"{name}_sweep")
    Jm, pm, Mm = ca.MX.sym("J", 3, nq), ca.MX.sym("prm", 3 + n_d), ca.MX.sym("M", nq, nq)
    W, V = start(Jm, pm), ca.MX.eye(nq)
    for _ in range(sweeps):
        W, V = sweep(W, V)
    return ca.Function(name, [Jm, pm, Mm], [end(W, V, pm, Mm)], ["J", "prm", "M"], ["M_floored"])


def qp_data_function(robot: Robot, free: tuple[int, ...], name: str, *, rows: bool = False) -> ca.Function:
    """``(p, prm) -> [g, w, w_arm, vec(J), xi, vec(G), n, vec(M), dep, low]`` (column-major);
    ``rows``: a second output ``vec(W)``, the rows of J's Jacobi SVD (:func:`~.linalg.row_svd`,
    ``J = V W``), for the eq. (4) certificate (:mod:`.eq4_kernel`), which then does not repeat it.
    Common subexpressions are merged (CasADi's ``cse``: the same operations, fewer of them)."""
    parts = _Parts(robot)
    nq, n_d = parts.n_q, parts.n_q - len(free)
    p, prm = ca.SX.sym("p", parts.n_p), ca.SX.sym("prm", 3 + n_d)
    g, J, w, w_arm, xi = parts.kinematics(p)
    kin = ca.Function(f"{name}_kin", [p], [ca.vertcat(g, w, w_arm, ca.vec(J), xi)], {"cse": True})
    Js, xis, Vs, Ws = ca.SX.sym("J", 3, nq), ca.SX.sym("xi", nq), ca.SX.sym("V", 3, 3), ca.SX.sym("W", 3, nq)
    cases = []
    for case in ("plain", "damped"):  # one generated function a case of eta; a call runs one
        G, n, M, dep, low, W = qp_data_expr(Js, xis, prm, free, svd=(Vs, [Ws[i, :] for i in range(3)]), case=case)
        cases.append(ca.Function(f"{name}_qp_{case}", [Js, xis, Vs, Ws, prm],
                                 [ca.vertcat(ca.vec(G), n, ca.vec(M), dep, low)], {"cse": True}))
    rest = ca.Function.conditional(f"{name}_qp", [cases[0]], cases[1])
    sweep = _sweep_function(3, nq, f"{name}_sweep")
    pm, prm_m = ca.MX.sym("p", parts.n_p), ca.MX.sym("prm", 3 + n_d)
    head = kin(pm)
    Jm, xim = ca.reshape(head[5:5 + 3 * nq], 3, nq), head[5 + 3 * nq:5 + 4 * nq]
    Wm, Vm = Jm, ca.MX.eye(3)
    for _ in range(SWEEPS):  # one generated sweep routine, called SWEEPS times
        Wm, Vm = sweep(Wm, Vm)
    out = ca.vertcat(head, rest(ca.if_else(prm_m[1] > 0, 1.0, 0.0), Jm, xim, Vm, Wm, prm_m))
    if rows:
        return ca.Function(name, [pm, prm_m], [out, ca.vec(Wm)], ["p", "prm"], ["out", "W"])
    return ca.Function(name, [pm, prm_m], [out], ["p", "prm"], ["out"])


def qp_data_kernel(robot: Robot, free: tuple[int, ...], *, cache: str | Path | None = None) -> Kernel:
    """The compiled QP-data kernel (:mod:`.qp_data`) of ``robot`` (cached)."""
    return _load("wdcmm_qp_data", robot, free, qp_data_function, cache)
