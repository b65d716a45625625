"""QPProblem (wdcmm_qp/qp/problem.py): validation, the deprecated P/q aliases, the qpsolvers form,
the solver-independent certificate (wdcmm_qp/qp/certificate.py) and ``require``.

The certificate is checked against the exact rational solutions of tests/test_constraints.py's
problem sets (:func:`wdcmm_qp.bench.exact_qp.exact_qp`), against hand-made points whose residuals
are known in closed form, and, for box-only problems, against the closed-form box residual.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl
from test_constraints import N, cached_set, rows_problem

from wdcmm_qp.errors import ConfigError
from wdcmm_qp.qp.backends import available_solvers, capabilities, make_backend, require
from wdcmm_qp.qp.backends.base import Backend, QPSolution
from wdcmm_qp.qp.problem import QPProblem

KINDS = ["eq", "ineq", "psd"]


def _simple() -> QPProblem:
    return rows_problem(np.random.default_rng(0), "ineq")


# ---------------------------------------------------------------------------------------------
# the problem type


def test_positional_order_and_keyword_rows() -> None:
    H, f = np.eye(2), np.array([1.0, -1.0])
    p = QPProblem(H, f, -np.ones(2), np.ones(2), None, {"k": 1})
    assert p.n == 2 and p.m == 0 and p.meta == {"k": 1} and p.C is None
    with pytest.raises(TypeError):
        QPProblem(H, f, None, None, None, {}, np.ones((1, 2)))  # type: ignore[misc]
    p = QPProblem(H, f, C=[[1.0, 1.0]], lc=[0.0], uc=[0.0])
    assert p.m == 1 and p.C.dtype == np.float64 and p.equality_rows().tolist() == [True]


def test_p_and_q_are_deprecated_read_only_aliases() -> None:
    p = _simple()
    with pytest.warns(DeprecationWarning, match="QPProblem.P is deprecated"):
        assert p.P is p.H
    with pytest.warns(DeprecationWarning, match="QPProblem.q is deprecated"):
        assert p.q is p.f
    with pytest.raises(AttributeError):
        p.P = np.eye(N)  # type: ignore[misc]
    with pytest.raises(AttributeError):
        p.q = np.zeros(N)  # type: ignore[misc]


def _with(p: QPProblem, **kw: object) -> QPProblem:
    d = {"H": p.H, "f": p.f, "lb": p.lb, "ub": p.ub, "C": p.C, "lc": p.lc, "uc": p.uc}
    d.update(kw)  # type: ignore[arg-type]
    return QPProblem(d.pop("H"), d.pop("f"), d.pop("lb"), d.pop("ub"), **d)  # type: ignore[arg-type]


def _bad_cases() -> list[tuple[str, QPProblem, str]]:
    p = _simple()
    nanH, infC, asym = p.H.copy(), p.C.copy(), p.H.copy()  # type: ignore[union-attr]
    nanH[1, 2] = np.nan
    infC[0, 3] = np.inf
    asym[0, 1] += 1e-6
    lb_nan, lb_hi, lb_inf = p.lb.copy(), p.lb.copy(), p.lb.copy()  # type: ignore[union-attr]
    lb_nan[4] = np.nan
    lb_hi[2] = p.ub[2] + 0.1  # type: ignore[index]
    lb_inf[5] = np.inf
    lc_hi, uc_ninf = p.lc.copy(), p.uc.copy()  # type: ignore[union-attr]
    lc_hi[2] = p.uc[2] + 1.0  # type: ignore[index]
    uc_ninf[4] = -np.inf
    return [
        ("H", _with(p, H=nanH), "H[1, 2] = nan"),
        ("C", _with(p, C=infC), "C[0, 3] = inf"),
        ("H", _with(p, H=asym), "not symmetric"),
        ("H", _with(p, H=np.eye(N - 1)), "shape"),
        ("f", _with(p, f=np.zeros((N, 1))), "1-D"),
        ("ub", _with(p, ub=np.ones(N + 1)), "shape"),
        ("C", _with(p, C=np.ones((6, N + 1))), "shape"),
        ("lc", _with(p, lc=np.zeros(5)), "shape"),
        ("lc", _with(p, C=None), "without a constraint matrix"),
        ("lb", _with(p, lb=lb_nan), "lb[4] is NaN"),
        ("lb", _with(p, lb=lb_hi), "lb[2]"),
        ("lb", _with(p, lb=lb_inf), "lb[5] = inf"),
        ("lc", _with(p, lc=lc_hi), "lc[2]"),
        ("uc", _with(p, uc=uc_ninf), "uc[4] = -inf"),
    ]


@pytest.mark.parametrize("field, prob, text", _bad_cases())
def test_check_names_the_bad_value(field: str, prob: QPProblem, text: str) -> None:
    with pytest.raises(ConfigError, match="QP|infeasible") as err:
        prob.check()
    assert err.value.name == field and text in str(err.value), str(err.value)
    prob.check_bounds  # the old name is the same check  # noqa: B018
    with pytest.raises(ConfigError):
        prob.check_bounds()
    for name in ("daqp", "proxqp", "osqp", "quadprog"):  # and no backend answers it
        if name in available_solvers():
            s = make_backend(name, prob.n if prob.f.ndim == 1 else N).solve(prob)
            assert not s.success and s.x is None, (name, s.status)


def test_good_problems_pass_the_check() -> None:
    for kind in KINDS:
        for p, _ in cached_set(kind)[:3]:
            p.check()
    QPProblem(np.eye(3), np.zeros(3)).check()


def test_qpsolvers_rows() -> None:
    C = np.arange(15.0).reshape(5, 3)
    lc = np.array([1.0, -np.inf, 2.0, -1e25, -np.inf])
    uc = np.array([1.0, 4.0, np.inf, 5.0, np.inf])
    p = QPProblem(np.eye(3), np.zeros(3), C=C, lc=lc, uc=uc)
    G, h, A, b = p.qpsolvers_rows()
    np.testing.assert_array_equal(A, C[[0]])
    np.testing.assert_array_equal(b, [1.0])
    np.testing.assert_array_equal(G, np.vstack([C[1], C[3], -C[2], -C[3]]))
    np.testing.assert_array_equal(h, [4.0, 5.0, -2.0, 1e25])
    G, h, _, _ = p.qpsolvers_rows(big=1e20)  # -1e25 is an absent side
    np.testing.assert_array_equal(h, [4.0, 5.0, -2.0])
    qp = p.to_qpsolvers()
    assert qp.G.shape == (4, 3) and qp.A.shape == (1, 3)
    assert QPProblem(np.eye(3), np.zeros(3)).qpsolvers_rows() == (None, None, None, None)


def test_solving_the_qpsolvers_form_gives_the_exact_solution() -> None:
    import qpsolvers

    for p, ex in cached_set("ineq")[:5]:
        x = qpsolvers.solve_problem(p.to_qpsolvers(), solver="quadprog").x
        assert np.max(np.abs(x - ex.x)) <= 1e-9


# ---------------------------------------------------------------------------------------------
# the certificate


@pytest.mark.parametrize("kind", KINDS)
def test_certificate_passes_the_exact_solution(kind: str) -> None:
    for p, ex in cached_set(kind):
        c = p.certificate(ex.x)
        assert c.primal <= 1e-12 and c.rel_stationarity <= 1e-12 and c.rel_complementarity <= 1e-12, c
        assert c.optimal(rtol=1e-12, primal_tol=1e-12)
        # its own multipliers are the exact ones (unique on these problems)
        assert np.max(np.abs(c.dual_box - ex.dual_box)) <= 1e-9 * max(1.0, np.max(np.abs(ex.dual_box)))
        assert np.max(np.abs(c.dual_rows - ex.dual_rows)) <= 1e-9 * max(1.0, np.max(np.abs(ex.dual_rows)))
        assert p.kkt_residual(ex.x) == c.stationarity
        assert p.bound_violation(ex.x) <= 1e-12


@pytest.mark.parametrize("delta", [1e-7, 1e-4])
@pytest.mark.parametrize("kind", KINDS)
def test_certificate_detects_a_perturbed_point(kind: str, delta: float) -> None:
    """x* + delta d, d random: off an equality row (primal ~delta), or off an active side."""
    rng = np.random.default_rng(21)
    for p, ex in cached_set(kind):
        d = rng.standard_normal(N)
        c = p.certificate(ex.x + delta * d / np.max(np.abs(d)))
        assert not c.optimal(), c
        assert max(c.primal, c.rel_stationarity) >= 1e-3 * delta, c


@pytest.mark.parametrize("kind", KINDS)
def test_certificate_detects_a_feasible_but_not_optimal_point(kind: str) -> None:
    """Along the null space of the active constraints x stays feasible (primal ~ rounding); only
    stationarity can tell, and it grows like delta ||Z^T H Z z||."""
    rng = np.random.default_rng(22)
    for p, ex in cached_set(kind):
        rows = [np.eye(N)[k] if k < N else p.C[k - N] for k in ex.active]  # type: ignore[index]
        Z = sl.null_space(np.array(rows))
        if Z.shape[1] == 0:
            continue
        z = rng.standard_normal(Z.shape[1])
        delta = 1e-6
        x = ex.x + delta * Z @ z
        c = p.certificate(x)
        assert c.primal <= 1e-12
        expect = delta * np.max(np.abs(Z.T @ p.H @ Z @ z))
        assert c.stationarity >= 0.1 * expect and not c.optimal(), (c, expect)


def test_certificate_by_hand() -> None:
    # min 1/2 (x - 0.5)^2 on [0, 1]: at a bound the multiplier would need the wrong sign
    p = QPProblem(np.eye(1), np.array([-0.5]), np.zeros(1), np.ones(1))
    for x, stat in ((0.5, 0.0), (0.0, 0.5), (1.0, 0.5), (0.25, 0.25)):
        c = p.certificate(np.array([x]))
        assert c.primal == 0.0 and c.stationarity == pytest.approx(stat, abs=1e-15), (x, c)
    # min 1/2 (x - 2)^2 on [0, 1] at 1.5, outside the box: primal is the distance, the violated
    # bound's multiplier is used where its sign is right (g = -0.5: mu_up = 0.5)
    p2 = QPProblem(np.eye(1), np.array([-2.0]), np.zeros(1), np.ones(1))
    c = p2.certificate(np.array([1.5]))
    assert c.primal == 0.5 and c.stationarity == 0.0 and c.dual_box[0] == 0.5
    c = p.certificate(np.array([1.5]))  # for the first problem the sign is wrong (g = +1)
    assert c.primal == 0.5 and c.stationarity == 1.0
    # min 1/2 ||x||^2 - x_0 - x_1  s.t.  x_0 + x_1 <= 1 (active at (0.5, 0.5), multiplier 0.5)
    p = QPProblem(np.eye(2), -np.ones(2), C=np.ones((1, 2)), uc=np.array([1.0]))
    c = p.certificate(np.array([0.5, 0.5]))
    assert c.stationarity <= 1e-15 and c.dual_rows[0] == pytest.approx(0.5) and c.optimal()
    # 1e-7 inside: with a loose activity tolerance the row is used, complementarity = 0.5 * slack
    x = np.array([0.5, 0.5]) - 0.5e-7
    c = p.certificate(x, active_tol=1e-6)
    assert c.complementarity == pytest.approx(0.5 * 1e-7, rel=1e-6) and c.stationarity <= 1e-7
    c = p.certificate(x)  # default tolerance: the row is inactive, the gradient is unexplained
    assert c.stationarity == pytest.approx(0.5, rel=1e-6) and c.complementarity == 0.0
    # the same row as an equality (lc = uc): free sign, the multiplier -0.5 is allowed at (0, 0)
    # for lc = uc = 0 and the minimizer (0, 0)
    p = QPProblem(np.eye(2), np.array([-1.0, -1.0]), C=np.ones((1, 2)), lc=np.zeros(1), uc=np.zeros(1))
    c = p.certificate(np.zeros(2))
    assert c.stationarity <= 1e-15 and c.dual_rows[0] == pytest.approx(1.0) and c.optimal()


def _old_box_residual(p: QPProblem, x: np.ndarray) -> float:
    """The closed-form stationarity residual of a box QP (multipliers per bound)."""
    g = p.H @ x + p.f
    r = g.copy()
    tol = 1e-9 * (1 + np.abs(x))
    at_lb = x <= p.lb + tol
    at_ub = x >= p.ub - tol
    r[at_lb] = np.minimum(g[at_lb], 0.0)
    r[at_ub] = np.maximum(g[at_ub], 0.0)
    r[at_lb & at_ub] = 0.0
    return float(np.max(np.abs(r)))


def test_box_only_certificate_matches_the_closed_form() -> None:
    rng = np.random.default_rng(23)
    for _ in range(200):
        M = rng.standard_normal((N, N))
        H = M.T @ M + 0.1 * np.eye(N)
        lb, ub = -rng.uniform(0.5, 1.5, N), rng.uniform(0.5, 1.5, N)
        p = QPProblem(H, rng.standard_normal(N) * 3, lb, ub)
        x = np.clip(rng.standard_normal(N), lb, ub)  # many coordinates at a bound
        c = p.certificate(x)
        assert c.stationarity == pytest.approx(_old_box_residual(p, x), abs=1e-14)
        assert c.primal == 0.0 and c.complementarity == 0.0


# ---------------------------------------------------------------------------------------------
# capabilities


def test_require_names_the_solver_and_the_ones_that_can() -> None:
    if "quadprog" in available_solvers():
        with pytest.raises(ConfigError, match="'quadprog' does not support a positive semidefinite") as err:
            require("quadprog", constraints=True, semidefinite=True)
        assert err.value.name == "solver" and err.value.value == "quadprog"
        for name in available_solvers():
            caps = capabilities(name)
            assert (name in str(err.value).split("do:")[1]) == (caps["constraints"] and caps["semidefinite"])
        require("quadprog", constraints=True)
    require("daqp", constraints=True, semidefinite=True)
    with pytest.raises(ConfigError, match="unknown or uninstalled solver 'nope'"):
        require("nope", constraints=True)


def test_capabilities_match_the_backends() -> None:
    for name in available_solvers():
        b = make_backend(name, N)
        assert capabilities(name) == {"constraints": b.supports_constraints, "semidefinite": b.supports_semidefinite}


class _Unconstrained(Backend):
    """A backend that only minimises without constraints (the base class's defaults: no rows, no
    singular H)."""

    name = "unconstrained"

    def _solve(self, problem: QPProblem) -> QPSolution:
        return QPSolution(np.linalg.solve(problem.H, -problem.f), True, "solved")


def test_a_backend_refuses_what_it_does_not_support() -> None:
    b = _Unconstrained(N)
    p = cached_set("eq")[0][0]
    s = b.solve(p)
    assert not s.success and s.x is None and "does not support general constraint rows" in s.status
    assert b.solve(QPProblem(p.H, p.f)).success
    s = b.solve(QPProblem(cached_set("psd")[0][0].H, p.f))
    assert not s.success and "needs a positive definite H; H is singular" in s.status, s.status
    s = b.solve(QPProblem(-p.H, p.f))
    assert not s.success and "H is indefinite" in s.status, s.status
