"""The report's section on the QP law's acceptance (:mod:`.acceptance`): per solver / setting /
start, the certified rate of the textbook and the deviation form side by side, why the other
answers fail, and the promise that no accepted (certified, projected) answer leaves its box by
more than 1e-9 rad/s.
"""

from __future__ import annotations

from typing import Any

from ..qp.step_certificate import PRIMAL_TOL
from .pools import Pool, fmt, pct
from .settings import BASELINE_FORM, FORMS, TOL_EXACT

_FORMS = tuple(FORMS)


def _reasons(pool: Pool) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in pool.recs:
        for k, v in (r.get("cert_fail_reasons") or {}).items():
            out[k] = out.get(k, 0) + int(v)
        if r.get("status") != "ok":
            out[f"record {r.get('status')}"] = out.get(f"record {r.get('status')}", 0) + int(r.get("n_problems") or 0)
    return out


def _why(pool: Pool | None) -> str:
    if pool is None:
        return "-"
    rs = _reasons(pool)
    return ", ".join(f"{k} x{v}" for k, v in sorted(rs.items(), key=lambda kv: -kv[1])) or "-"


def _side_by_side(pools: dict, title: str) -> list[str]:
    rows = sorted({k[:3] for k in pools if k[3] != BASELINE_FORM})
    if not rows:
        return []
    L = [f"{title}:", "",
         "| solver / setting / start | certified: textbook / deviation | eq.(4)-exact: textbook / deviation | "
         "max err: textbook / deviation | max err of a certified answer (projected): textbook / deviation | "
         "solve median [us]: textbook / deviation | not certified because (textbook; deviation) |", "|" + "---|" * 7]
    for s, st, w in rows:
        p = [pools.get((s, st, w, f)) for f in _FORMS]

        def both(fn: Any, p: list[Pool | None] = p) -> str:
            return " / ".join("-" if q is None else fn(q) for q in p)

        L.append(f"| {s} / {st} / {'warm' if w else 'cold'} | {both(lambda q: pct(q.certified_rate()))} | "
                 f"{both(lambda q: pct(q.rate(TOL_EXACT)))} | {both(lambda q: fmt(q.max('err')))} | "
                 f"{both(lambda q: fmt(q.certified_error()))} | "
                 f"{both(lambda q: fmt(q.q('call_s', 50)))} | {_why(p[0])}; {_why(p[1])} |")
    return L + [""]


def certificate_section(pools_u: dict, pools_c: dict) -> list[str]:
    """Markdown lines of the section (pools keyed by solver, setting, warm start, form)."""
    every = list(pools_u.values()) + list(pools_c.values())
    n_prob = sum(p.n for p in every)
    n_cert = sum(int(p.arrays["certified"].sum()) for p in every if p.arrays)
    worst = max((v for p in every if (v := p.accepted_violation()) is not None), default=None)
    met = worst is None or worst <= PRIMAL_TOL
    L = ["## The law's acceptance: certified steps, bounds as a promise", "",
         f"Every answer is either certified (the law would integrate it, projected into the box) or counted as "
         f"failed. Over all records: {n_cert} of {n_prob} answers certified; the largest bound violation of an "
         f"accepted answer is {fmt(worst)} rad/s: **{'met' if met else 'NOT met'}** (no integrated step outside "
         f"its box by more than {PRIMAL_TOL:g} rad/s).", "",
         "Textbook form: stresses the solvers (eq. (4) met only to ~cond(M) eps); deviation form: what the law "
         "solves (the unconstrained answer is d = 0).", "",
         "Certified is not the same as eq.(4)-exact. The stationarity test is relative to ||M|| and bounds the "
         "error in x only by about cond(M_FF) times its tolerance (M_FF: the metric on the coordinates off their "
         "bounds; cond ~ 1e5 for Scheme 2), so a tolerance-based solver's answer can be certified and still be "
         "off by more than 1e-9 (the column of the certified answers' max err). Conversely an answer within 1e-9 of "
         "the reference can fail: a coordinate a few 1e-9 off the bound it belongs on is not taken as active, "
         "and the bound's multiplier then shows up as a stationarity residual.", ""]
    L += _side_by_side(pools_u, "Unconstrained sets")
    L += _side_by_side(pools_c, "Box-constrained sets")
    return L
