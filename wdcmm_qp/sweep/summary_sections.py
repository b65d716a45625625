"""The sections of a sweep's ``summary.md`` that read the metric grids: the eta = 0 discontinuity, how
much eta matters beyond it, how much nu matters."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..infra.numbers import fmt_number as fmt
from .limit_check import limit_check
from .spec import SweepSpec
from .stats import median, median_span, pick, rank_corr, ratio, trend_word


@dataclass
class Grids:
    """The metric grids of a sweep and what the sections index them by.

    Attributes:
        spec: the sweep. E: metric -> array [len(nus), len(etas)] (NaN where failed).
        nus, etas: the grid values. keys: (metric, label) of the metrics the sections report.
        pos_idx: indices of the positive etas. has_zero: the grid has eta = 0.
        ref_nu: the nu closest to the paper's 6, where single values are read.
    """

    spec: SweepSpec
    E: dict[str, np.ndarray]
    nus: list[float]
    etas: list[float]
    keys: list[tuple[str, str]]
    pos_idx: list[int]
    has_zero: bool
    ref_nu: float

    @property
    def iref(self) -> int:
        return self.nus.index(self.ref_nu)

    @property
    def nu_arr(self) -> np.ndarray:
        return np.array(self.nus)

    @property
    def eta_arr(self) -> np.ndarray:
        return np.array(self.etas)


def discontinuity(G: Grids) -> list[str] | None:
    """The eta = 0 column against the smallest positive eta, per nu; None without both."""
    E, nus, etas, keys, pos_idx, has_zero, spec = G.E, G.nus, G.etas, G.keys, G.pos_idx, G.has_zero, G.spec
    if not (has_zero and pos_idx):
        return None
    L: list[str] = []
    j0, j1 = 0, pos_idx[0]
    e1 = etas[j1]
    L += ["Eq. (4) is discontinuous at eta = 0: for eta -> 0+ its first term [J; eta Lambda]^+ [r'; 0] tends "
          "to a Lambda-weighted pseudoinverse (among the exact solutions of J qdot = r', the one with the "
          "least arm speed ||Lambda qdot||: the platform takes the task motion first), while at eta = 0 it "
          "is J^+ r' (least total speed). So the smallest positive eta is not close to eta = 0.", ""]
    L += [f"Per nu, eta = 0 against the smallest positive eta = {fmt(e1)}"
          + (f" and the next, eta = {fmt(etas[pos_idx[1]])}" if len(pos_idx) > 1 else "") + ":", ""]
    cols = [("max_abs_theta_dot_rad_s", "max \\|theta-dot\\|"), ("saltus_theta_rad_s2", "saltus theta"),
            ("min_w_arm", "min w_arm"), ("final_w", "final w"), ("max_position_error_m", "max pos. error")]
    cols = [c for c in cols if c[0] in E]
    hdr = "| nu | " + " | ".join(f"{lab} at 0 | at {fmt(e1)}" for _, lab in cols) + " |"
    L += [hdr, "| " + " | ".join(["---"] * (1 + 2 * len(cols))) + " |"]
    for i, nv in enumerate(nus):
        L.append(f"| {fmt(nv)} | " + " | ".join(f"{fmt(E[k][i, j0])} | {fmt(E[k][i, j1])}" for k, _ in cols) + " |")
    L.append("")
    jump: dict[str, float | None] = {}
    step: dict[str, float | None] = {}
    for k, _ in keys:
        a = E[k]
        jump[k] = median(ratio(a[i, j0], a[i, j1]) for i in range(len(nus)))
        if len(pos_idx) > 1:
            step[k] = median(ratio(a[i, pos_idx[1]], a[i, j1]) for i in range(len(nus)))
    L.append("Median over nu of the ratio (value at eta = 0) / (value at the smallest positive eta)"
             + (", next to the same ratio between the two smallest positive etas "
                f"({fmt(etas[pos_idx[1]])} / {fmt(e1)})" if len(pos_idx) > 1 else "") + ":")
    L.append("")
    for k, lab in keys:
        s = f"- {lab}: {fmt(jump[k])}"
        if k in step:
            s += f" (between the two smallest positive etas: {fmt(step[k])})"
        L.append(s)
    L.append("")
    nu0 = [i for i, nv in enumerate(nus) if nv == 0.0]
    if nu0:
        i = nu0[0]
        L.append(f"(At nu = 0 there is no null-space term: eta = 0 is the MVN scheme J^+ r'. Its min w_arm "
                 f"is {fmt(E['min_w_arm'][i, 0]) if 'min_w_arm' in E else 'n/a'} against "
                 f"{fmt(E['min_w_arm'][i, j1]) if 'min_w_arm' in E else 'n/a'} at eta = {fmt(e1)}.)")
        L.append("")
    L += limit_check(spec, etas)
    L.append("")
    return L


def eta_beyond(G: Grids) -> list[str] | None:
    """How much each metric moves over eta > 0; None with fewer than two positive etas."""
    E, keys, pos_idx, ref_nu, iref, eta_arr = G.E, G.keys, G.pos_idx, G.ref_nu, G.iref, G.eta_arr
    if not (len(pos_idx) >= 2):
        return None
    L: list[str] = []
    ep = eta_arr[pos_idx]
    L.append(f"Over eta = {fmt(ep[0])} .. {fmt(ep[-1])} ({len(ep)} values), per metric: the median over nu "
             "of max/min across eta, the median rank correlation with eta, and the values at "
             f"nu = {fmt(ref_nu)}:")
    L.append("")
    L += ["| metric | max/min over eta > 0 | trend with eta (rank corr.) | at nu = "
          f"{fmt(ref_nu)}: eta = {fmt(ep[0])} | eta = {fmt(ep[-1])} |", "| --- | --- | --- | --- | --- |"]
    flat_upto: dict[str, float | None] = {}
    for k, lab in keys:
        sub = E[k][:, pos_idx]
        span = median_span(sub)
        rho = median(rank_corr(np.log10(ep), row) for row in sub)
        L.append(f"| {lab} | {fmt(span)} | {trend_word(rho, span)} ({fmt(rho)}) | "
                 f"{fmt(sub[iref, 0])} | "
                 f"{fmt(sub[iref, -1])} |")
        base = sub[iref, 0]
        upto = None
        if np.isfinite(base) and base != 0:
            for jj, e in enumerate(ep):
                v = sub[iref, jj]
                if np.isfinite(v) and abs(v / base - 1) <= 0.1:
                    upto = float(e)
                else:
                    break
        flat_upto[k] = upto
    L.append("")
    L.append(f"At nu = {fmt(ref_nu)}, starting from eta = {fmt(ep[0])}, each metric stays within 10 % of its "
             "value there up to eta =")
    L.append("")
    for k, lab in keys:
        L.append(f"- {lab}: {fmt(flat_upto[k])}")
    L.append("")
    L.append("(The paper: a large eta moves the platform more but increases the positioning error; eta is "
             "chosen experimentally for a balance.)")
    L.append("")
    return L


def nu_matters(G: Grids) -> list[str] | None:
    """How much each metric moves over nu; None with fewer than three nu values."""
    E, nus, etas, keys, pos_idx, has_zero, nu_arr = G.E, G.nus, G.etas, G.keys, G.pos_idx, G.has_zero, G.nu_arr
    if not (len(nus) >= 3):
        return None
    L: list[str] = []
    cols_e = [etas.index(e) for e in ([0.0] if has_zero else []) + ([pick(etas[1:] if has_zero else etas, 0.01)]
              if pos_idx else [])]
    cols_e = sorted(set(cols_e))
    L += ["| metric | " + " | ".join(f"trend with nu at eta = {fmt(etas[j])} | range" for j in cols_e) + " |",
          "| " + " | ".join(["---"] * (1 + 2 * len(cols_e))) + " |"]
    for k, lab in keys:
        parts = []
        for j in cols_e:
            col = E[k][:, j]
            rho = rank_corr(nu_arr, col)
            fin = col[np.isfinite(col)]
            rng = f"{fmt(fin.min())} .. {fmt(fin.max())}" if fin.size else "n/a"
            span = float(fin.max() / fin.min()) if fin.size and np.all(fin > 0) else None
            parts.append(f"{trend_word(rho, span)} ({fmt(rho)}) | {rng}")
        L.append(f"| {lab} | " + " | ".join(parts) + " |")
    L.append("")
    L.append("(The paper's dilemma: too small a nu is near the MVN scheme, which does not avoid "
             "singularities; too large a nu magnifies the gradient and the joint velocities.)")
    L.append("")
    return L
