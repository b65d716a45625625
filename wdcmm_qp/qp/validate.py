"""Validation of a :class:`~.problem.QPProblem` before any backend sees it.

:func:`problem_defect` finds the first bad value (what :meth:`QPProblem.check` raises as a
ConfigError); :func:`quick_defect` is the cheap per-solve guard the backends run (shapes,
finiteness of H, f, C, symmetry of H; the bounds are checked by each backend while it
sanitises them).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .problem import QPProblem

#: (message, name of the bad field, offending value)
Defect = tuple[str, str, Any]

#: H counts as symmetric when max |H - H^T| <= SYMMETRY_RTOL * max(1, max |H|).
SYMMETRY_RTOL = 1e-12


def _shape_defect(p: QPProblem) -> Defect | None:
    H, f = p.H, p.f
    if f.ndim != 1:
        return f"QP vector f must be 1-D, got shape {f.shape}", "f", f.shape
    n = f.shape[0]
    if H.shape != (n, n):
        return f"QP matrix H must be ({n}, {n}) like f, got shape {H.shape}", "H", H.shape
    for name in ("lb", "ub"):
        v = getattr(p, name)
        if v is not None and v.shape != (n,):
            return f"QP bound {name} must have shape ({n},), got {v.shape}", name, v.shape
    C = p.C
    if C is None:
        for name in ("lc", "uc"):
            if getattr(p, name) is not None:
                return f"QP row bound {name} given without a constraint matrix C", name, getattr(p, name)
        return None
    if C.ndim != 2 or C.shape[1] != n:
        return f"QP constraint matrix C must be (m, {n}), got shape {C.shape}", "C", C.shape
    m = C.shape[0]
    for name in ("lc", "uc"):
        v = getattr(p, name)
        if v is not None and v.shape != (m,):
            return f"QP row bound {name} must have shape ({m},) like the rows of C, got {v.shape}", name, v.shape
    return None


def _finite_defect(name: str, a: np.ndarray) -> Defect | None:
    bad = ~np.isfinite(a)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        return f"QP {name}{list(idx)} = {a[idx]} is not finite", name, float(a[idx])
    return None


def _symmetry_defect(H: np.ndarray) -> Defect | None:
    if not H.size:
        return None
    D = np.abs(H - H.T)
    asym = float(D.max())
    if asym > SYMMETRY_RTOL * max(1.0, float(np.max(np.abs(H)))):
        i, j = (int(k) for k in np.unravel_index(np.argmax(D), H.shape))
        return f"QP matrix H is not symmetric: H[{i}, {j}] = {H[i, j]:.17g} != H[{j}, {i}] = {H[j, i]:.17g}", "H", asym
    return None


def quick_defect(p: QPProblem) -> Defect | None:
    """Shapes, NaN or inf in H, f or C, an asymmetric H [~3 us at n = 9].

    Fast path: ``d = vec(H - H^T)`` has ``d . d == 0`` exactly when H is symmetric and finite (a
    NaN or inf makes it NaN), and ``f . f + vec(C) . vec(C)`` is finite when f and C are; only
    otherwise is each check made one by one (a sum of squares that merely overflows passes)."""
    bad = _shape_defect(p)
    if bad is not None:
        return bad
    H, C = p.H, p.C
    d = (H - H.T).ravel()
    rest = float(p.f @ p.f) + (float(C.ravel() @ C.ravel()) if C is not None else 0.0)
    if float(d @ d) == 0.0 and math.isfinite(rest):
        return None
    for name in ("H", "f", "C"):
        a = getattr(p, name)
        if a is not None and (bad := _finite_defect(name, a)) is not None:
            return bad
    return _symmetry_defect(H)


def _bound_pair_defect(lo: np.ndarray | None, up: np.ndarray | None, names: tuple[str, str]) -> Defect | None:
    for name, v, wrong in ((names[0], lo, np.inf), (names[1], up, -np.inf)):
        if v is None:
            continue
        if np.isnan(v).any():
            i = int(np.argmax(np.isnan(v)))
            return f"QP bound {name}[{i}] is NaN", name, v
        if (v == wrong).any():
            i = int(np.argmax(v == wrong))
            return f"infeasible bound: {name}[{i}] = {v[i]}", name, float(v[i])
    if lo is not None and up is not None and (lo > up).any():
        i = int(np.argmax(lo - up))
        return (f"infeasible bounds: {names[0]}[{i}] = {lo[i]:.6g} > {names[1]}[{i}] = {up[i]:.6g}", names[0],
                (float(lo[i]), float(up[i])))
    return None


def problem_defect(p: QPProblem) -> Defect | None:
    """The first bad value of p (see :meth:`QPProblem.check`), or None."""
    bad = quick_defect(p)
    if bad is not None:
        return bad
    return _bound_pair_defect(p.lb, p.ub, ("lb", "ub")) or _bound_pair_defect(p.lc, p.uc, ("lc", "uc"))
