"""The direct, workspace-keeping QP backends: daqp, proxqp, osqp (wdcmm_qp/qp/backends/*_backend.py).

Reference: every solution is compared with the EXACT solution of the box QP, computed here in
rational arithmetic (:func:`exact_box_qp`): the active set is guessed from quadprog, the reduced
linear system is solved with ``fractions.Fraction``, and the KKT conditions are checked exactly,
so the reference is certified optimal and only rounded once, to float64.

Accuracy statements tested (rel. error = max|x - x*| / max(1, max|x*|)):

* exact backend (daqp), default settings: <= 1e-9 on well- and ill-conditioned problems;
* tolerance-based backends (proxqp, osqp) at high-accuracy settings (:data:`HIGH`, eps 1e-12):
  <= 1e-9 on well-conditioned problems (cond(P) <= ~1e3; measured max 5e-13 / 5e-12) and
  <= eps_abs * cond(P) on ill-conditioned ones (cond(P) ~ 1e6; measured max 0.04 / 0.87 times
  that, i.e. 7.5e-8 / 1.5e-6); KKT residual and bound violation <= 1e-9 on both;
* OSQP at its own DEFAULT settings reports "solved" on every ill-conditioned problem with an error
  above 1e-6 on every one of them (median ~0.9: the known trap);
* ProxQP at its DEFAULT settings (no duality-gap check) reports "solved" up to 0.23 away from
  the solution even on well-conditioned problems.
"""

from __future__ import annotations

import importlib.util
import json
import math
from fractions import Fraction

import numpy as np
import pytest

from wdcmm_qp.errors import ConfigError
from wdcmm_qp.qp.backends import available_solvers, is_exact, make_backend
from wdcmm_qp.qp.backends.base import sanitize_bounds
from wdcmm_qp.qp.problem import QPProblem

N = 8
#: backend name -> python package it needs
PACKAGE = {"daqp": "daqp", "proxqp": "proxsuite", "osqp": "osqp"}
#: high-accuracy settings of the tolerance-based backends (the tightest that converge reliably;
#: ProxQP also needs the duality-gap check, without it eps_abs=1e-10 can stop 1e-7 off, see
#: test_proxqp_needs_the_duality_gap_check_for_accuracy)
HIGH = {
    "daqp": {},
    "proxqp": {"eps_abs": 1e-12, "check_duality_gap": True, "eps_duality_gap_abs": 1e-12},
    "osqp": {"eps_abs": 1e-12, "eps_rel": 1e-12, "max_iter": 1_000_000},
}
#: settings that make each backend stop after one iteration
ONE_ITER = {"daqp": {"iter_limit": 1}, "proxqp": {"max_iter": 1}, "osqp": {"max_iter": 1}}


def need(name: str) -> None:
    pytest.importorskip(PACKAGE[name], reason=f"backend {name!r} needs the {PACKAGE[name]!r} package")


BACKENDS = [
    pytest.param(name, marks=pytest.mark.skipif(importlib.util.find_spec(pkg) is None,
                                                reason=f"backend {name!r} needs the {pkg!r} package"))
    for name, pkg in PACKAGE.items()
]
TOLERANCE_BASED = [p for p in BACKENDS if p.values[0] != "daqp"]


# ---------------------------------------------------------------------------------------------
# reference and problems


def _solve_fraction(A: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    m = len(b)
    M = [list(A[i]) + [b[i]] for i in range(m)]
    for c in range(m):
        piv = max(range(c, m), key=lambda r: abs(M[r][c]))
        M[c], M[piv] = M[piv], M[c]
        assert M[c][c] != 0, "singular reduced Hessian"
        for r in range(c + 1, m):
            f = M[r][c] / M[c][c]
            if f:
                M[r] = [a - f * p for a, p in zip(M[r], M[c], strict=True)]
    x = [Fraction(0)] * m
    for r in range(m - 1, -1, -1):
        x[r] = (M[r][m] - sum(M[r][j] * x[j] for j in range(r + 1, m))) / M[r][r]
    return x


def exact_box_qp(p: QPProblem) -> np.ndarray:
    """The exact minimizer of the box QP (finite bounds), rounded once to float64; raises
    AssertionError if the active set guessed from quadprog does not satisfy the KKT conditions."""
    quadprog = pytest.importorskip("quadprog", reason="the exact reference takes its active-set guess from quadprog")
    n = p.n
    C = np.vstack([np.eye(n), -np.eye(n)]).T
    guess = quadprog.solve_qp(p.H, -p.f, C, np.concatenate([p.lb, -p.ub]))[0]
    at_lb = np.abs(guess - p.lb) <= 1e-7 * (1 + np.abs(p.lb))
    at_ub = ~at_lb & (np.abs(guess - p.ub) <= 1e-7 * (1 + np.abs(p.ub)))
    P = [[Fraction(float(v)) for v in row] for row in p.H]
    q = [Fraction(float(v)) for v in p.f]
    lb = [Fraction(float(v)) for v in p.lb]
    ub = [Fraction(float(v)) for v in p.ub]
    x: list[Fraction | None] = [lb[i] if at_lb[i] else ub[i] if at_ub[i] else None for i in range(n)]
    free = [i for i in range(n) if x[i] is None]
    fixed = [j for j in range(n) if x[j] is not None]
    rhs = [-(q[i] + sum(P[i][j] * x[j] for j in fixed)) for i in free]
    for i, v in zip(free, _solve_fraction([[P[i][j] for j in free] for i in free], rhs), strict=True):
        x[i] = v
    g = [q[i] + sum(P[i][j] * x[j] for j in range(n)) for i in range(n)]  # exact gradient
    for i in range(n):
        if at_lb[i]:
            assert g[i] >= 0, f"reference: wrong sign of the lower-bound multiplier of x[{i}]"
        elif at_ub[i]:
            assert g[i] <= 0, f"reference: wrong sign of the upper-bound multiplier of x[{i}]"
        else:
            assert lb[i] <= x[i] <= ub[i], f"reference: free x[{i}] outside its bounds"
    return np.array([float(v) for v in x])


def rel_err(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(x - ref)) / max(1.0, float(np.max(np.abs(ref)))))


def spd_problem(rng: np.random.Generator) -> QPProblem:
    """Random SPD box QP, cond(P) ~ 1e2..1e3, unconstrained minimizer in [-2, 2]^8, box ~[-1, 1]."""
    M = rng.standard_normal((N, N))
    P = M.T @ M + 0.1 * np.eye(N)
    return QPProblem(P, -P @ rng.uniform(-2, 2, N), -rng.uniform(0.5, 1.5, N), rng.uniform(0.5, 1.5, N))


def ill_problem(rng: np.random.Generator) -> QPProblem:
    """P = J^T J + 1e-4 diag(0, 0, 1, ..., 1), J random 3x8, with 3e5 <= cond(P) <= 3e6."""
    while True:
        J = rng.standard_normal((3, N))
        P = J.T @ J + 1e-4 * np.diag([0.0, 0.0] + [1.0] * (N - 2))
        if 3e5 <= np.linalg.cond(P) <= 3e6:
            return QPProblem(P, -P @ rng.uniform(-1.5, 1.5, N), -np.ones(N), np.ones(N))


def problem_set(kind: str, count: int = 30, seed: int = 42) -> list[tuple[QPProblem, np.ndarray]]:
    rng = np.random.default_rng(seed)
    gen = spd_problem if kind == "spd" else ill_problem
    probs = [gen(rng) for _ in range(count)]
    return [(p, exact_box_qp(p)) for p in probs]


_SETS: dict[str, list[tuple[QPProblem, np.ndarray]]] = {}


def cached_set(kind: str) -> list[tuple[QPProblem, np.ndarray]]:
    if kind not in _SETS:
        _SETS[kind] = problem_set(kind)
    return _SETS[kind]


def sequence(seed: int, steps: int = 50, ill: bool = False) -> list[QPProblem]:
    """Slowly varying problems: P, q and the box move smoothly with t = 0.02 k."""
    rng = np.random.default_rng(seed)
    J0, dJ = rng.standard_normal((3, N)), rng.standard_normal((3, N))
    M0, dM = rng.standard_normal((N, N)), rng.standard_normal((N, N))
    x0, dx = rng.uniform(-2, 2, N), rng.standard_normal(N)
    out = []
    for k in range(steps):
        t = 0.02 * k
        if ill:
            J = J0 + t * dJ
            P = J.T @ J + 1e-4 * np.diag([0.0, 0.0] + [1.0] * (N - 2))
        else:
            M = M0 + t * dM
            P = M.T @ M + 0.1 * np.eye(N)
        w = 1.0 + 0.2 * np.sin(3 * t)
        out.append(QPProblem(P, -P @ (x0 + t * dx), -w * np.ones(N), w * np.ones(N)))
    return out


def allowed_error(name: str, p: QPProblem) -> float:
    """The stated accuracy of a backend at HIGH settings on problem p (see the module docstring)."""
    if name == "daqp":
        return 1e-9
    return max(1e-9, HIGH[name]["eps_abs"] * float(np.linalg.cond(p.H)))


# ---------------------------------------------------------------------------------------------
# the reference itself


def test_reference_is_exact_against_kkt() -> None:
    for p, x in cached_set("spd")[:5] + cached_set("ill")[:5]:
        assert p.kkt_residual(x) <= 1e-9 * max(1.0, float(np.max(np.abs(p.f))))
        assert p.bound_violation(x) == 0.0


def test_problem_sets_are_what_they_claim() -> None:
    spd = [np.linalg.cond(p.H) for p, _ in cached_set("spd")]
    ill = [np.linalg.cond(p.H) for p, _ in cached_set("ill")]
    assert max(spd) < 1e4 and min(ill) >= 3e5
    # some bounds active, some not, in both sets
    for s in (cached_set("spd"), cached_set("ill")):
        act = [int(np.sum((x == p.lb) | (x == p.ub))) for p, x in s]
        assert min(act) < N and max(act) > 0 and sum(a > 0 for a in act) >= len(act) // 2


# ---------------------------------------------------------------------------------------------
# accuracy


@pytest.mark.parametrize("kind", ["spd", "ill"])
@pytest.mark.parametrize("name", BACKENDS)
def test_accuracy_against_exact_reference(name: str, kind: str) -> None:
    b = make_backend(name, N, settings=HIGH[name])
    worst = 0.0
    for p, ref in cached_set(kind):
        b.reset()
        s = b.solve(p)
        assert s.success, s.status
        err = rel_err(s.x, ref)
        tol = 1e-9 if kind == "spd" else allowed_error(name, p)
        assert err <= tol, f"{name} {kind}: rel. error {err:.3g} > {tol:.3g} (cond {np.linalg.cond(p.H):.2g})"
        assert p.kkt_residual(s.x) <= 1e-9, p.kkt_residual(s.x)
        assert p.bound_violation(s.x) <= 1e-9, p.bound_violation(s.x)
        worst = max(worst, err)
    if name == "daqp":
        assert worst <= 1e-9


def test_daqp_is_exact_at_its_defaults() -> None:
    need("daqp")
    b = make_backend("daqp", N)
    assert b.exact and is_exact("daqp")
    for p, ref in cached_set("spd") + cached_set("ill"):
        s = b.solve(p)
        assert s.success and rel_err(s.x, ref) <= 1e-9, (s.status, rel_err(s.x, ref))


def test_osqp_defaults_are_inaccurate_on_ill_conditioned_problems() -> None:
    """The trap: OSQP's own defaults (eps_abs = eps_rel = 1e-3) report "solved" with x far off."""
    need("osqp")
    b = make_backend("osqp", N)
    errs = []
    for p, ref in cached_set("ill"):
        b.reset()
        s = b.solve(p)
        assert s.success and s.status == "solved", s.status
        errs.append(rel_err(s.x, ref))
    assert min(errs) > 1e-6, min(errs)
    assert float(np.median(errs)) > 0.1, np.median(errs)


def test_tolerance_based_defaults_are_not_exact() -> None:
    """Also at their defaults on WELL-conditioned problems neither reaches 1e-9 everywhere."""
    for name in ("proxqp", "osqp"):
        if importlib.util.find_spec(PACKAGE[name]) is None:
            continue
        b = make_backend(name, N)
        assert not b.exact and not is_exact(name)
        errs = [rel_err(b.solve(p).x, ref) for p, ref in cached_set("spd")]
        assert max(errs) > 1e-6, (name, max(errs))


def test_proxqp_defaults_stop_early_without_the_duality_gap_check() -> None:
    """ProxQP's defaults (eps_abs=1e-5, check_duality_gap=False) test the primal and dual
    residuals only, which multipliers on INACTIVE bounds can satisfy: "solved" after a few
    iterations with x up to 0.23 off on a well-conditioned problem (median 2.7e-6). The gap check
    alone (its default eps_duality_gap_abs=1e-4) brings the worst case to ~6e-6."""
    need("proxqp")
    errs = {}
    for gap in (False, True):
        b = make_backend("proxqp", N, settings={"check_duality_gap": gap})
        errs[gap] = []
        for p, ref in cached_set("spd"):
            b.reset()
            s = b.solve(p)
            assert s.success and s.status == "PROXQP_SOLVED"
            errs[gap].append(rel_err(s.x, ref))
    assert max(errs[False]) > 1e-2, max(errs[False])
    assert max(errs[True]) < 1e-4, max(errs[True])


def test_proxqp_needs_the_duality_gap_check_for_accuracy() -> None:
    """ProxQP stops on primal/dual residuals only unless check_duality_gap: at eps_abs=1e-10 it can
    report solved 1.7e-7 away from the solution, with a duality gap of 2e-6."""
    need("proxqp")
    rng = np.random.default_rng(0)
    M = rng.standard_normal((N, N))
    P = M.T @ M + np.eye(N)
    p = QPProblem(P, rng.standard_normal(N) * 5, -np.full(N, 10.0), np.ones(N))
    ref = exact_box_qp(p)
    loose = make_backend("proxqp", N, settings={"eps_abs": 1e-10}).solve(p)
    tight = make_backend("proxqp", N, settings={"eps_abs": 1e-10, "check_duality_gap": True,
                                                "eps_duality_gap_abs": 1e-10}).solve(p)
    assert loose.success and tight.success
    assert rel_err(loose.x, ref) > 1e-8
    assert rel_err(tight.x, ref) <= 1e-10


# ---------------------------------------------------------------------------------------------
# workspace reuse and warm start


@pytest.mark.parametrize("ill", [False, True], ids=["spd", "ill"])
@pytest.mark.parametrize("warm", [False, True], ids=["cold", "warm"])
@pytest.mark.parametrize("name", BACKENDS)
def test_sequence_reuse_equals_fresh_solves(name: str, warm: bool, ill: bool) -> None:
    seq = sequence(3, ill=ill)
    b = make_backend(name, N, settings=HIGH[name], warm_start=warm)
    for p in seq:
        s = b.solve(p)
        fresh = make_backend(name, N, settings=HIGH[name]).solve(p)
        assert s.success and fresh.success, (s.status, fresh.status)
        ref = exact_box_qp(p)
        tol = allowed_error(name, p) if ill else 1e-9
        assert rel_err(s.x, ref) <= tol, (rel_err(s.x, ref), tol)
        assert rel_err(fresh.x, ref) <= tol
        assert rel_err(s.x, fresh.x) <= 2 * tol
        assert s.setup_time > 0 and s.solve_time > 0
    assert b.setups == 1, "the workspace must be reused along a sequence of same-shape problems"


def test_daqp_cold_reuse_is_a_fresh_solve() -> None:
    """Cold reuse of DAQP resets the working set (sense = 0): equal to fresh solves to rounding."""
    need("daqp")
    b = make_backend("daqp", N)
    for p in sequence(5):
        assert np.max(np.abs(b.solve(p).x - make_backend("daqp", N).solve(p).x)) <= 1e-13


@pytest.mark.parametrize("name, settings", [("daqp", {}), ("proxqp", HIGH["proxqp"]),
                                            ("osqp", {"check_termination": 1})])
def test_warm_start_saves_iterations(name: str, settings: dict) -> None:
    """Measured on the 50-step sequence: daqp 59 vs 247 iterations, proxqp (HIGH) 528 vs 629,
    osqp (defaults, checking termination at every iteration) 347 vs 686."""
    need(name)
    seq = sequence(3)
    total = {}
    for warm in (False, True):
        b = make_backend(name, N, settings=settings, warm_start=warm)
        sols = [b.solve(p) for p in seq]
        assert all(s.success for s in sols)
        total[warm] = sum(s.iterations for s in sols)
    assert total[True] < 0.9 * total[False], total


@pytest.mark.parametrize("name", BACKENDS)
def test_bounds_on_off_and_infinite_bounds(name: str) -> None:
    rng = np.random.default_rng(7)
    p0 = spd_problem(rng)
    P, q = p0.H, p0.f
    unc = np.linalg.solve(P, -q)
    lb_inf = p0.lb.copy()
    lb_inf[[1, 4]] = -np.inf
    ub_inf = p0.ub.copy()
    ub_inf[[0, 4, 6]] = np.inf
    big = np.full(N, np.inf)
    cases = [
        (QPProblem(P, q, p0.lb, p0.ub), None),
        (QPProblem(P, q), unc),                        # no bounds at all
        (QPProblem(P, q, lb_inf, ub_inf), None),       # some infinite entries
        (QPProblem(P, q, -big, big), unc),             # all infinite: no bound
        (QPProblem(P, q, None, p0.ub), None),          # one side only
        (QPProblem(P, q, p0.lb, None), None),
        (QPProblem(P, q, np.full(N, -1e25), ub_inf), None),  # beyond every solver's infinity
        (QPProblem(P, q, p0.lb, p0.ub), None),
        (QPProblem(P, q), unc),
    ]
    for warm in (False, True):
        b = make_backend(name, N, settings=HIGH[name], warm_start=warm)
        for p, expect in cases:
            s = b.solve(p)
            assert s.success, s.status
            if expect is None:
                lo = np.full(N, -1e3) if p.lb is None else np.maximum(p.lb, -1e3)
                up = np.full(N, 1e3) if p.ub is None else np.minimum(p.ub, 1e3)
                expect = exact_box_qp(QPProblem(P, q, lo, up))  # |unc| << 1e3: same solution
            assert rel_err(s.x, expect) <= 1e-9, (name, warm, rel_err(s.x, expect))
        assert b.setups >= 4  # bounded <-> unbounded switches set up again


@pytest.mark.parametrize("name", BACKENDS)
def test_structural_zeros_then_dense_P(name: str) -> None:
    """A diagonal P first (OSQP: the CSC pattern must keep the zero off-diagonals), then dense."""
    rng = np.random.default_rng(11)
    b = make_backend(name, N, settings=HIGH[name], warm_start=True)
    p_diag = QPProblem(np.diag(rng.uniform(1, 2, N)), rng.standard_normal(N), -np.ones(N), np.ones(N))
    p_dense = spd_problem(rng)
    for p in (p_diag, p_dense, p_diag, p_dense):
        s = b.solve(p)
        assert s.success and rel_err(s.x, exact_box_qp(p)) <= 1e-9
    assert b.setups == 1


@pytest.mark.parametrize("name", BACKENDS)
def test_size_change_and_reset_set_up_again(name: str) -> None:
    rng = np.random.default_rng(12)
    b = make_backend(name, N, settings=HIGH[name], warm_start=True)
    p = spd_problem(rng)
    assert b.solve(p).success and b.setups == 1
    M = rng.standard_normal((3, 3))
    small = QPProblem(M.T @ M + np.eye(3), np.array([5.0, -5.0, 0.1]), -np.ones(3), np.ones(3))
    s = b.solve(small)
    assert s.success and b.setups == 2 and rel_err(s.x, exact_box_qp(small)) <= 1e-9
    assert b.solve(p).success and b.setups == 3
    b.reset()
    s = b.solve(p)
    assert s.success and b.setups == 4 and rel_err(s.x, exact_box_qp(p)) <= 1e-9


# ---------------------------------------------------------------------------------------------
# failures


@pytest.mark.parametrize("name", BACKENDS)
def test_failures_are_reported_and_recovered(name: str) -> None:
    rng = np.random.default_rng(13)
    p = spd_problem(rng)
    hard = QPProblem(p.H, p.f * 10, p.lb, p.ub)  # many active bounds: more than one iteration
    b = make_backend(name, N, settings=ONE_ITER[name], warm_start=True)
    s = b.solve(hard)
    assert not s.success and s.x is None and s.status
    good = make_backend(name, N, settings=HIGH[name], warm_start=True)
    assert good.solve(p).success
    # lb > ub is refused before the solver (ProxQP would say solved, OSQP would keep old bounds)
    lb = p.lb.copy()
    lb[3] = p.ub[3] + 0.5
    s = good.solve(QPProblem(p.H, p.f, lb, p.ub))
    assert not s.success and s.x is None and "lb > ub" in s.status
    nan = p.lb.copy()
    nan[0] = np.nan
    assert not good.solve(QPProblem(p.H, p.f, nan, p.ub)).success
    s = good.solve(p)  # and the next good problem is solved correctly
    assert s.success and rel_err(s.x, exact_box_qp(p)) <= 1e-9


def test_osqp_rejected_update_is_a_failure_not_the_old_solution() -> None:
    """osqp.OSQP.update drops the error code (a rejected P update then leaves the old P in place
    and the next solve returns the OLD problem's solution as "solved"); the backend checks it."""
    need("osqp")
    rng = np.random.default_rng(14)
    p = spd_problem(rng)
    b = make_backend("osqp", N, warm_start=True)
    assert b.solve(p).success
    bad_P = p.H.copy()
    bad_P[2, 2] = -1e3  # OSQP refuses it: the new KKT matrix is not quasi-definite
    s = b.solve(QPProblem(bad_P, p.f, p.lb, p.ub))
    assert not s.success and s.x is None and "update failed" in s.status, s.status
    s = b.solve(p)
    assert s.success and rel_err(s.x, exact_box_qp(p)) <= 1e-2
    bad_P[2, 2] = np.nan  # refused before OSQP sees it
    s = b.solve(QPProblem(bad_P, p.f, p.lb, p.ub))
    assert not s.success and s.x is None and "invalid problem" in s.status and "H[2, 2]" in s.status, s.status
    s = b.solve(p)
    assert s.success and rel_err(s.x, exact_box_qp(p)) <= 1e-2  # default (loose) settings
    assert not b.solve(QPProblem(-np.eye(N), p.f, p.lb, p.ub)).success  # indefinite


def test_nonconvex_is_a_failure_for_daqp_and_osqp() -> None:
    for name in ("daqp", "osqp"):
        if importlib.util.find_spec(PACKAGE[name]) is None:
            continue
        s = make_backend(name, N).solve(QPProblem(-np.eye(N), np.ones(N)))
        assert not s.success and s.x is None, (name, s.status)


# ---------------------------------------------------------------------------------------------
# settings


def _installed_defaults(name: str) -> dict:
    if name == "daqp":
        import daqp

        return dict(daqp.Model().settings)
    if name == "proxqp":
        from proxsuite import proxqp

        s = proxqp.dense.QP(1, 0, 0, True).settings
        return {k: getattr(s, k) for k in dir(s) if not k.startswith("_")}
    from osqp import ext_builtin

    s = ext_builtin.OSQPSettings()
    ext_builtin.osqp_set_default_settings(s)
    return {k: getattr(s, k) for k in dir(s) if not k.startswith("_")}


@pytest.mark.parametrize("name", BACKENDS)
def test_default_settings_are_the_solvers_own(name: str) -> None:
    cls = type(make_backend(name, N))
    solver = _installed_defaults(name)
    caps = getattr(cls, "project_caps", {})
    for key, value in cls.default_settings.items():
        if name == "osqp" and key == "verbose":
            assert value is False and solver[key] == 1  # the one deliberate change (printing only)
            continue
        if key in caps:  # the project's caps on one call (wdcmm_qp.budget): tighter than the solver's own
            assert 0 < value == caps[key] < float(solver[key]), (key, value, solver[key])
            continue
        assert key in solver, key
        assert math.isclose(float(solver[key]), float(value), rel_tol=1e-12), (key, solver[key], value)
    assert set(cls.default_settings) <= cls.allowed_settings


@pytest.mark.parametrize("name", BACKENDS)
def test_bad_settings_raise_config_error(name: str) -> None:
    with pytest.raises(ConfigError, match="does not accept settings"):
        make_backend(name, N, settings={"no_such_setting": 1})
    first_float = {"daqp": "primal_tol", "proxqp": "eps_abs", "osqp": "eps_abs"}[name]
    first_int = {"daqp": "iter_limit", "proxqp": "max_iter", "osqp": "max_iter"}[name]
    for bad in ({first_float: "tight"}, {first_float: -1.0}, {first_int: 2.5}, {first_int: True}):
        with pytest.raises(ConfigError):
            make_backend(name, N, settings=bad)
    # the warm-start switch is the backend's argument, not a setting
    key = {"daqp": "sense", "proxqp": "initial_guess", "osqp": "warm_starting"}[name]
    with pytest.raises(ConfigError):
        make_backend(name, N, settings={key: 1})


def test_osqp_range_errors_raise_config_error() -> None:
    need("osqp")
    with pytest.raises(ConfigError, match="OSQP_SETTINGS_VALIDATION_ERROR"):
        make_backend("osqp", N, settings={"alpha": 5.0})
    with pytest.raises(ConfigError):
        make_backend("osqp", N, settings={"max_iter": 0})


@pytest.mark.parametrize("name", BACKENDS)
def test_describe_and_tolerance(name: str) -> None:
    b = make_backend(name, N, settings=HIGH[name], warm_start=True)
    d = b.describe()
    json.dumps(d)
    assert d["name"] == name and d["warm_start"] is True and d["exact"] == (name == "daqp")
    assert b.supports_warm_start
    default = make_backend(name, N)
    assert default.tolerance == {"daqp": 1e-6, "proxqp": 1e-5, "osqp": 1e-3}[name]


def test_unknown_solver_lists_installed_ones() -> None:
    with pytest.raises(ConfigError) as err:
        make_backend("nope", N)
    msg = str(err.value)
    assert "nope" in msg
    for name in available_solvers():
        assert name in msg
    for name, pkg in PACKAGE.items():
        if importlib.util.find_spec(pkg) is not None:
            assert name in available_solvers()


def test_box_bounds_matches_sanitize_bounds() -> None:
    from wdcmm_qp.qp.backends._common import box_bounds

    rng = np.random.default_rng(15)
    for _ in range(200):
        lb = rng.choice([-np.inf, -1e40, -1.0, -0.5, 0.2], N) if rng.random() < 0.8 else None
        ub = rng.choice([np.inf, 1e40, 1.0, 0.5], N) if rng.random() < 0.8 else None
        big = float(rng.choice([1e20, 1e30]))
        got = box_bounds(lb, ub, N, big)
        lo, up = sanitize_bounds(lb, ub, big)
        if lo is None and up is None:
            assert got is None
        else:
            assert got is not None
            np.testing.assert_array_equal(got[0], np.full(N, -big) if lo is None else lo)
            np.testing.assert_array_equal(got[1], np.full(N, big) if up is None else up)
