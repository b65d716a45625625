"""Every backend on QPs with general rows ``lc <= C x <= uc`` (equalities and inequalities).

Reference: :func:`wdcmm_qp.bench.exact_qp.exact_qp`, the exact rational solution certified by its
KKT conditions (a wrong working set is never accepted). Problems (n = 9, seeded): a random H
(positive definite, cond ~1e2..1e3, or singular of rank 6), a box ~[-1, 1], and rows through a
point inside the box, so every set is feasible; the reduced Hessian on the active constraints
has cond <= 88. rel. error = max|x - x*| / max(1, max|x*|).

Accuracy statements tested (settings in :data:`SOLVERS`):

* exact solvers (daqp, quadprog, qpsolvers:daqp): <= 1e-9 (measured <= 4.1e-14);
* tolerance-based ones at tolerance 1e-12 (proxqp, osqp, clarabel, piqp, also through
  qpsolvers): <= 1e-9 (measured max: proxqp 2.8e-12, osqp 5.8e-12, clarabel 1.6e-10, piqp
  3.9e-10);
* singular H: DAQP's proximal iterations stop at a tolerance: <= 1e-6 at its defaults (measured
  3.6e-9 here, median 4.8e-11; 8.3e-8 on another seed) and <= 1e-9 with ``eta_prox = 1e-10``
  (measured 3.7e-11); the other solvers that claim it as above; quadprog refuses it.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl

from wdcmm_qp.bench.exact_qp import ExactQP, exact_qp
from wdcmm_qp.qp.backends import available_solvers, capabilities, make_backend
from wdcmm_qp.qp.problem import QPProblem

N = 9
_P = {"eps_abs": 1e-12, "check_duality_gap": True, "eps_duality_gap_abs": 1e-12}
_O = {"eps_abs": 1e-12, "eps_rel": 1e-12, "max_iter": 1_000_000}
#: solver -> settings for the accuracy tests
SOLVERS = {
    "daqp": {}, "quadprog": {}, "qpsolvers:daqp": {}, "proxqp": _P, "osqp": _O, "qpsolvers:proxqp": _P,
    "qpsolvers:osqp": _O, "clarabel": {"tol_feas": 1e-12, "tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12},
    "piqp": {"eps_abs": 1e-12, "eps_rel": 1e-12, "eps_duality_gap_abs": 1e-12, "eps_duality_gap_rel": 1e-12},
}
INSTALLED = [s for s in SOLVERS if s in available_solvers()]
DIRECT = [s for s in ("daqp", "proxqp", "osqp") if s in INSTALLED]
WORKSPACE_SETS = 1  # one workspace along a sequence of problems with the same structure


def rel_err(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(x - ref)) / max(1.0, float(np.max(np.abs(ref)))))


def rows_problem(rng: np.random.Generator, kind: str) -> QPProblem:
    """kind "eq": 3 equality rows; "ineq": 2 equalities, a two-sided row, an upper-only, a
    lower-only and a free row; "psd": as "eq" with H of rank 6."""
    if kind == "psd":
        J = rng.standard_normal((6, N))
        H, f = J.T @ J, 3 * rng.standard_normal(N)
    else:
        M = rng.standard_normal((N, N))
        H = M.T @ M + 0.1 * np.eye(N)
        f = -H @ rng.uniform(-2, 2, N)
    lb, ub = -rng.uniform(0.5, 1.5, N), rng.uniform(0.5, 1.5, N)
    xf = rng.uniform(-0.4, 0.4, N)  # a point inside the box that every row admits
    if kind == "ineq":
        C = rng.standard_normal((6, N))
        r = C @ xf
        lc = np.array([r[0], r[1], r[2] - 0.3, -np.inf, r[4] - 0.2, -np.inf])
        uc = np.array([r[0], r[1], r[2] + 0.3, r[3] + 0.1, np.inf, np.inf])
    else:
        C = rng.standard_normal((3, N))
        lc = C @ xf
        uc = lc.copy()
    return QPProblem(H, f, lb, ub, C=C, lc=lc, uc=uc)


def reduced_cond(p: QPProblem, ex: ExactQP) -> float:
    """cond of H on the null space of the constraints active at the exact solution."""
    rows = [np.eye(N)[k] if k < N else p.C[k - N] for k in ex.active]  # type: ignore[index]
    Z = sl.null_space(np.array(rows)) if rows else np.eye(N)
    return 1.0 if Z.shape[1] == 0 else float(np.linalg.cond(Z.T @ p.H @ Z))


_SETS: dict[str, list[tuple[QPProblem, ExactQP]]] = {}


def cached_set(kind: str, count: int = 15) -> list[tuple[QPProblem, ExactQP]]:
    if kind not in _SETS:
        rng = np.random.default_rng({"eq": 1, "ineq": 2, "psd": 3}[kind])
        probs = [rows_problem(rng, kind) for _ in range(count)]
        _SETS[kind] = [(p, exact_qp(p)) for p in probs]
    return _SETS[kind]


_SEQ_REF: dict[tuple[int, int], np.ndarray] = {}


def seq_reference(seed: int, k: int, p: QPProblem) -> np.ndarray:
    if (seed, k) not in _SEQ_REF:
        _SEQ_REF[(seed, k)] = exact_qp(p).x
    return _SEQ_REF[(seed, k)]


def sequence(seed: int, steps: int = 40) -> list[QPProblem]:
    """Slowly varying "ineq"-type problems (same structure), t = 0.02 k."""
    rng = np.random.default_rng(seed)
    M0, dM = rng.standard_normal((N, N)), rng.standard_normal((N, N))
    C0, dC = rng.standard_normal((6, N)), rng.standard_normal((6, N))
    xu, dxu = rng.uniform(-2, 2, N), rng.standard_normal(N)
    xf, dxf = rng.uniform(-0.3, 0.3, N), 0.3 * rng.standard_normal(N)
    out = []
    for k in range(steps):
        t = 0.02 * k
        M, C = M0 + t * dM, C0 + t * dC
        H = M.T @ M + 0.1 * np.eye(N)
        r = C @ (xf + t * dxf)
        lc = np.array([r[0], r[1], r[2] - 0.3, -np.inf, r[4] - 0.2, -1e25])
        uc = np.array([r[0], r[1], r[2] + 0.3, r[3] + 0.1, np.inf, 1e25])
        w = 1.0 + 0.2 * np.sin(3 * t)
        out.append(QPProblem(H, -H @ (xu + t * dxu), -w * np.ones(N), w * np.ones(N), C=C, lc=lc, uc=uc))
    return out


# ---------------------------------------------------------------------------------------------


def test_problem_sets_are_what_they_claim() -> None:
    for kind in ("eq", "ineq", "psd"):
        s = cached_set(kind)
        assert max(reduced_cond(p, ex) for p, ex in s) < 300
        assert sum(any(k < N for k in ex.active) for _, ex in s) >= len(s) // 2  # bounds bind
        if kind == "psd":
            assert all(np.linalg.matrix_rank(p.H) == 6 for p, _ in s)
    # inequality rows bind in most "ineq" problems (not only the equalities)
    binding = [sum(1 for k, side in ex.active.items() if k >= N and side != "eq") for _, ex in cached_set("ineq")]
    assert sum(b > 0 for b in binding) >= 10, binding


@pytest.mark.parametrize("kind", ["eq", "ineq", "psd"])
@pytest.mark.parametrize("name", INSTALLED)
def test_accuracy_against_exact_reference(name: str, kind: str) -> None:
    b = make_backend(name, N, settings=SOLVERS[name])
    assert b.supports_constraints and capabilities(name)["constraints"]
    if kind == "psd" and not b.supports_semidefinite:
        s = b.solve(cached_set(kind)[0][0])
        assert not s.success and s.x is None and "positive definite" in s.status, s.status
        return
    bound = 1e-6 if (kind == "psd" and name.endswith("daqp")) else 1e-9
    for p, ex in cached_set(kind):
        s = b.solve(p)
        assert s.success, (name, s.status)
        err = rel_err(s.x, ex.x)
        assert err <= bound, (name, kind, err)
        eq = p.equality_rows()
        assert np.max(np.abs(p.C[eq] @ s.x - p.lc[eq])) <= 1e-9  # type: ignore[index]
        assert p.bound_violation(s.x) <= 1e-9


def test_daqp_singular_h_to_rounding_with_a_tight_proximal_tolerance() -> None:
    pytest.importorskip("daqp")
    b = make_backend("daqp", N, settings={"eta_prox": 1e-10})
    worst = max(rel_err(b.solve(p).x, ex.x) for p, ex in cached_set("psd"))
    assert worst <= 1e-9, worst
    # eps_prox = 0 switches the regularisation off: DAQP then refuses the singular H
    p = cached_set("psd")[0][0]
    s = make_backend("daqp", N, settings={"eps_prox": 0.0}).solve(p)
    assert not s.success and s.x is None


@pytest.mark.parametrize("kind", ["eq", "ineq"])
@pytest.mark.parametrize("name", INSTALLED)
def test_returned_duals_follow_the_project_convention(name: str, kind: str) -> None:
    """Where a backend returns duals they are H x + f + dual_box + C^T dual_rows = 0 with > 0 at
    upper sides: compared with the exact multipliers (unique here), loosely (1e-6; a wrong sign or
    row order would be O(1) off)."""
    b = make_backend(name, N, settings=SOLVERS[name])
    for p, ex in cached_set(kind):
        s = b.solve(p)
        if s.dual_rows is not None:
            assert np.max(np.abs(s.dual_rows - ex.dual_rows)) <= 1e-6 * max(1.0, np.max(np.abs(ex.dual_rows)))
        if s.dual_box is not None:
            assert np.max(np.abs(s.dual_box - ex.dual_box)) <= 1e-6 * max(1.0, np.max(np.abs(ex.dual_box)))
    if name in DIRECT:
        assert s.dual_rows is not None and s.dual_box is not None


@pytest.mark.parametrize("warm", [False, True], ids=["cold", "warm"])
@pytest.mark.parametrize("name", DIRECT)
def test_sequence_reuses_the_workspace(name: str, warm: bool) -> None:
    b = make_backend(name, N, settings=SOLVERS[name], warm_start=warm)
    iters = 0
    for k, p in enumerate(sequence(5)):
        s = b.solve(p)
        assert s.success, s.status
        err = rel_err(s.x, seq_reference(5, k, p))
        assert err <= 1e-9, err
        iters += s.iterations
    assert b.setups == WORKSPACE_SETS
    if name == "daqp" and warm:  # the working set is carried over: fewer iterations than cold
        cold = make_backend("daqp", N)
        assert iters < 0.8 * sum(cold.solve(p).iterations for p in sequence(5))


def test_warm_proxqp_retries_a_spurious_infeasibility_cold() -> None:
    """Warm-started from an unrelated problem with rows, ProxQP 0.8.0 reports PRIMAL_INFEASIBLE
    on some feasible ones (9 of these 45); the backend retries them cold (a new workspace each)."""
    pytest.importorskip("proxsuite")
    b = make_backend("proxqp", N, settings=SOLVERS["proxqp"], warm_start=True)
    for kind in ("eq", "ineq", "psd"):
        for p, ex in cached_set(kind):
            s = b.solve(p)
            assert s.success and rel_err(s.x, ex.x) <= 1e-9, s.status
    assert b.setups > 1  # some solves were retried


@pytest.mark.parametrize("name", DIRECT)
def test_structure_change_sets_up_again(name: str) -> None:
    b = make_backend(name, N, settings=SOLVERS[name], warm_start=True)
    seq = sequence(6, steps=3)
    p0 = seq[0]
    lc, uc = p0.lc.copy(), p0.uc.copy()  # type: ignore[union-attr]
    uc[2] = lc[2]  # row 2 becomes an equality
    changed = QPProblem(p0.H, p0.f, p0.lb, p0.ub, C=p0.C, lc=lc, uc=uc)
    box_only = QPProblem(p0.H, p0.f, p0.lb, p0.ub)
    for p, setups in ((p0, 1), (seq[1], 1), (changed, 2), (box_only, 3), (seq[2], 4)):
        s = b.solve(p)
        assert s.success and rel_err(s.x, exact_qp(p).x) <= 1e-9
        assert b.setups == setups


@pytest.mark.parametrize("name", INSTALLED)
def test_fixed_coordinates_and_rows_without_a_box(name: str) -> None:
    """lb == ub on two coordinates (with rows); rows with no bounds at all on x; also one side
    beyond every solver's infinity (1e25: absent)."""
    rng = np.random.default_rng(5)
    cases = []
    for kind in ("eq", "ineq"):
        p = rows_problem(rng, kind)
        lb, ub = p.lb.copy(), p.ub.copy()  # type: ignore[union-attr]
        lb[2] = ub[2] = 0.1
        lb[5] = ub[5] = -0.2
        cases.append(QPProblem(p.H, p.f, lb, ub, C=p.C, lc=p.lc, uc=p.uc))
        cases.append(QPProblem(p.H, p.f, np.full(N, -1e25), None, C=p.C, lc=p.lc, uc=p.uc))
    for warm in ([False, True] if name in DIRECT else [False]):
        b = make_backend(name, N, settings=SOLVERS[name], warm_start=warm)
        for p in cases + cases:
            s = b.solve(p)
            assert s.success and rel_err(s.x, exact_qp(p).x) <= 1e-9, (name, warm, s.status)


def test_redundant_equalities_are_solved() -> None:
    """Dependent equality rows (a rank-deficient J in J x = r'): the solution of the problem
    without the dependent row."""
    rng = np.random.default_rng(8)
    M = rng.standard_normal((N, N))
    H = M.T @ M + 0.1 * np.eye(N)
    f = rng.standard_normal(N)
    J = rng.standard_normal((2, N))
    r = J @ rng.uniform(-0.3, 0.3, N)
    full = QPProblem(H, f, -np.ones(N), np.ones(N), C=np.vstack([J, J.sum(axis=0)]), lc=np.r_[r, r.sum()],
                     uc=np.r_[r, r.sum()])
    ref = exact_qp(QPProblem(H, f, -np.ones(N), np.ones(N), C=J, lc=r, uc=r.copy())).x
    for name in INSTALLED:
        s = make_backend(name, N, settings=SOLVERS[name]).solve(full)
        assert s.success and rel_err(s.x, ref) <= 1e-8, (name, s.status)


def _infeasible() -> dict[str, QPProblem]:
    rng = np.random.default_rng(3)
    M = rng.standard_normal((N, N))
    H, f = M.T @ M + 0.1 * np.eye(N), rng.standard_normal(N)
    box = (-np.ones(N), np.ones(N))
    C1 = rng.standard_normal((3, N))
    e0 = np.eye(N)[0]
    return {
        "contradictory equalities": QPProblem(H, f, *box, C=np.vstack([C1, C1[0]]), lc=np.r_[0.1, 0.2, 0.3, 0.5],
                                              uc=np.r_[0.1, 0.2, 0.3, 0.5]),
        "equality outside the box": QPProblem(H, f, *box, C=np.ones((1, N)), lc=np.array([20.0]),
                                              uc=np.array([20.0])),
        "inequality against the box": QPProblem(H, f, *box, C=(e0 + np.eye(N)[1])[None, :], lc=np.array([3.0]),
                                                uc=np.array([np.inf])),
        "two inequalities, no box": QPProblem(H, f, C=np.vstack([e0, -e0]), lc=np.array([1.0, 1.0]),
                                              uc=np.array([np.inf, np.inf])),
        "lc > uc": QPProblem(H, f, *box, C=C1, lc=np.array([0.0, 1.0, 0.0]), uc=np.array([0.0, 0.5, 0.0])),
    }


@pytest.mark.parametrize("name", INSTALLED)
def test_infeasible_rows_are_failures_never_success(name: str) -> None:
    settings = dict(SOLVERS[name])
    if name.endswith("proxqp"):
        settings["max_iter"] = 1000  # ProxQP runs some infeasible problems to its limit (10^4: ~1 min)
    for warm in ([False, True] if name in DIRECT else [False]):
        b = make_backend(name, N, settings=settings, warm_start=warm)
        good = sequence(7, steps=1)[0]
        for what, p in _infeasible().items():
            s = b.solve(p)
            assert not s.success and s.x is None, (name, what, s.status)
            s = b.solve(good)  # and the next feasible problem is solved correctly
            assert s.success and rel_err(s.x, exact_qp(good).x) <= 1e-9, (name, what, s.status)
