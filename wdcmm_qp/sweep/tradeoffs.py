"""The "Trade-offs seen" section of the sweep summary, every number computed from the metric grids."""

from __future__ import annotations

import numpy as np

from ..infra.numbers import fmt_number as fmt
from .spec import SweepSpec
from .stats import factor, fold, median, median_span, pick, ratio


def tradeoffs(spec: SweepSpec, E: dict[str, np.ndarray], nus: list[float], etas: list[float], ref_nu: float,
               pos_idx: list[int], has_zero: bool) -> list[str]:
    """The "Trade-offs seen" bullets, every number computed from the metric grids ``E``."""
    L = ["## Trade-offs seen", ""]
    iref = nus.index(ref_nu)
    n = len(nus)
    motion = [("max_abs_theta_dot_rad_s", "max |theta-dot|"), ("saltus_theta_rad_s2", "the theta-dot saltus"),
              ("min_w_arm", "min w_arm"), ("final_w", "final w")]
    motion = [(k, lab) for k, lab in motion if k in E]
    err = E.get("max_position_error_m")
    if has_zero and pos_idx:
        j1 = pos_idx[0]
        parts = [f"{lab} {fold(median(ratio(E[k][i, j1], E[k][i, 0]) for i in range(n)))}" for k, lab in motion]
        if err is not None:
            parts.append(f"the max position error {fold(median(ratio(err[i, j1], err[i, 0]) for i in range(n)))}")
        L.append(f"- **eta = 0 against eta > 0 (the discontinuity).** Switching the damping on at all is the big "
                 f"step: from eta = 0 to eta = {fmt(etas[j1])}, " + ", ".join(parts)
                 + f" (medians over the {n} nu values).")
    if len(pos_idx) >= 2:
        ep = np.array([etas[j] for j in pos_idx])
        spans = {k: median_span(E[k][:, pos_idx]) for k, _ in motion}
        worst = max((v for v in spans.values() if v is not None), default=None)
        head = ("eta matters little for the motion" if worst is not None and worst < 1.5 else
                "eta still shapes the motion")
        s = (f"- **Beyond the jump (eta = {fmt(ep[0])} .. {fmt(ep[-1])}), {head}:** "
             + ", ".join(f"{lab} varies by a factor {factor(spans[k])}" for k, lab in motion)
             + " across eta (median over nu)")
        if err is not None:
            e_row = err[iref, pos_idx]
            fin = np.isfinite(e_row) & (e_row > 0)
            s += (f"; but it costs accuracy: at nu = {fmt(ref_nu)} the max position error grows from "
                  f"{fmt(e_row[0])} m to {fmt(e_row[-1])} m")
            floor = np.nanmin(np.where(fin, e_row, np.nan)) if fin.any() else None
            if floor is not None:
                above = fin & (e_row >= 10 * floor)
                if above.sum() >= 2:
                    slope = np.polyfit(np.log10(ep[above]), np.log10(e_row[above]), 1)[0]
                    s += f", about as eta^{slope:.2g} for eta >= {fmt(ep[above][0])}"
            bound = {"circle": 2.5e-6, "v": 2.5e-5}.get(spec.config.task.name)
            if bound is not None:
                ok_all = [float(e) for jj, e in zip(pos_idx, ep, strict=True)
                          if np.all(np.isfinite(err[:, jj])) and np.all(err[:, jj] < bound)]
                s += (f"; eta <= {fmt(max(ok_all))} keeps it under the paper's {fmt(bound)} m for every nu"
                      if ok_all else f"; no positive eta keeps it under the paper's {fmt(bound)} m for every nu")
        L.append(s + ".")
    if n >= 3:
        cols = ([0] if has_zero else []) + ([etas.index(pick([etas[j] for j in pos_idx], 0.01))] if pos_idx else [])
        for j in cols:
            parts = []
            for k, lab in [*motion, ("max_position_error_m", "max position error")]:
                if k not in E:
                    continue
                a, b = E[k][0, j], E[k][-1, j]
                parts.append(f"{lab} {fmt(a)} -> {fmt(b)} ({fold(ratio(b, a))})")
            L.append(f"- **nu at eta = {fmt(etas[j])}:** from nu = {fmt(nus[0])} to nu = {fmt(nus[-1])}: "
                     + "; ".join(parts) + ".")
    if len(L) == 2:
        L.append("- The grid is too small to show a trade-off (need eta = 0 and two positive etas, or three nu).")
    L.append("")
    return L
