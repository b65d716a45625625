"""Benchmark records pooled for the report: per-problem arrays of the records of one solver /
setting / start / QP form concatenated over sets (each problem counts once), and the number
formatting the report's tables share.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ..infra.numbers import fmt_number, fmt_percent
from .settings import BASELINE_FORM, BASELINES, FORMS

Key = tuple[str, str, bool, str]  # solver, setting, warm start, QP form


def load_arrays(out: Path, rec: dict[str, Any]) -> dict[str, np.ndarray] | None:
    p = rec.get("arrays")
    if not p or not (out / p).exists():
        return None
    with np.load(out / p) as z:
        return {k: z[k] for k in z.files}


fmt = partial(fmt_number, missing="-")
pct = partial(fmt_percent, digits=1, missing="-")


def label(key: Key) -> str:
    """``solver / setting / cold|warm / form`` (a closed-form baseline has no QP form)."""
    s, st, w, form = key
    tail = "" if form == BASELINE_FORM else f" / {form}"
    return f"{s} / {st} / {'warm' if w else 'cold'}{tail}"


def record_label(rec: dict[str, Any]) -> str:
    return label((rec["solver"], rec["setting"], bool(rec["warm_start"]), form_of(rec)))


def form_of(rec: dict[str, Any]) -> str:
    return str(rec.get("form") or (BASELINE_FORM if rec.get("solver") in BASELINES else next(iter(FORMS))))


class Pool:
    """Per-problem arrays of several records (same solver x setting x start) concatenated."""

    def __init__(self, out: Path, recs: list[dict[str, Any]]) -> None:
        self.recs = recs
        self.arrays: dict[str, np.ndarray] = {}
        parts: dict[str, list[np.ndarray]] = {}
        self.n_fail_records = 0
        self.n_problems_failed_records = 0
        for r in recs:
            a = load_arrays(out, r) if r.get("status") == "ok" else None
            if a is None:
                self.n_fail_records += 1
                self.n_problems_failed_records += int(r.get("n_problems") or 0)
                continue
            n = len(a["err"])
            for k in ("call_s", "step_s", "err", "viol", "ok", "iters_s", "setup_s", "build_s", "kin_s",
                      "certified", "acc_viol", "acc_err"):
                # a record without the acceptance arrays counts as not certified
                v = a.get(k, np.zeros(n, bool) if k == "certified" else np.full(n, np.nan))
                parts.setdefault(k, []).append(v)
        self.arrays = {k: np.concatenate(v) for k, v in parts.items()}

    @property
    def n(self) -> int:
        return int(len(self.arrays.get("err", []))) + self.n_problems_failed_records

    def rate(self, tol: float) -> float | None:
        if self.n == 0:
            return None
        if not self.arrays:
            return 0.0
        a = self.arrays
        good = a["ok"].astype(bool) & (a["err"] <= tol) & (a["viol"] <= tol)
        return float(np.count_nonzero(good)) / self.n

    def certified_rate(self) -> float | None:
        """Fraction of the problems the law would integrate (failed records count as not certified)."""
        if self.n == 0:
            return None
        return float(np.count_nonzero(self.arrays["certified"])) / self.n if self.arrays else 0.0

    def accepted_violation(self) -> float | None:
        """Largest bound violation of a certified (accepted, projected) answer [rad/s]."""
        if not self.arrays:
            return None
        v = self.arrays["acc_viol"][self.arrays["certified"].astype(bool)]
        v = v[np.isfinite(v)]
        return float(np.max(v)) if len(v) else None

    def certified_error(self) -> float | None:
        """Largest error against the reference of a certified answer, after its projection into the box (what
        the certificate lets through)."""
        if not self.arrays:
            return None
        v = self.arrays["acc_err"][self.arrays["certified"].astype(bool)]
        v = v[np.isfinite(v)]
        return float(np.max(v)) if len(v) else None

    def q(self, key: str, p: float, scale: float = 1e6) -> float | None:
        v = self.arrays.get(key)
        if v is None:
            return None
        v = v[np.isfinite(v)]
        if not len(v):
            return None
        return float(np.percentile(v, p) * scale) if p < 100 else float(np.max(v) * scale)

    def max(self, key: str) -> float | None:
        v = self.arrays.get(key)
        return None if v is None or not len(v) else float(np.max(v))

    def median(self, key: str) -> float | None:
        v = self.arrays.get(key)
        return None if v is None or not len(v) else float(np.median(v))


def group(records: list[dict[str, Any]], variant: str) -> dict[Key, list[dict[str, Any]]]:
    g: dict[Key, list[dict[str, Any]]] = {}
    for r in records:
        if r.get("variant") != variant or r.get("status") == "not_applicable":
            continue
        g.setdefault((r["solver"], r["setting"], bool(r["warm_start"]), form_of(r)), []).append(r)
    return g
