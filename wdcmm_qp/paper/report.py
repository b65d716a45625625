"""The reproduction's written outputs: ``claims.json`` and ``report.md``."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..infra.files import atomic_write_text, write_json
from ..infra.numbers import fmt_number
from .claims import V_S1, V_S2, Claim, criteria_constants
from .compare import dependencies, discussion_md, matrix_md, readings_table_md
from .readings import Reading

Outcomes = Mapping[str, tuple[Reading, list[Claim]]]
"""Each evaluated reading with its claims, by name, the report's reading first."""


def write_claims_json(path: str | Path, claims: list[Claim], *, params: dict[str, Any],
                      wall_time_s: float | None = None, readings: Outcomes | None = None) -> Path:
    """Write ``claims.json``: the claims, a summary, the run parameters and the criteria constants.

    With ``readings``, also every claim under every reading (``readings``: summary and claims per
    reading; ``claim_by_reading``: claim id -> ``by_reading`` (reading -> holds), the readings where
    it ``holds`` and ``misses``, the choices it ``depends_on`` and, per reading where it misses, the
    ``nearest_holding`` reading and the choices they differ in).

    Raises:
        OutputError: the file cannot be written.
    """
    from ..version import __version__

    n_hold = sum(c.holds for c in claims)
    doc = {"version": __version__, "params": params, "wall_time_s": wall_time_s,
           "criteria": criteria_constants(),
           "summary": {"total": len(claims), "holds": n_hold, "does_not_hold": len(claims) - n_hold},
           "claims": [c.to_dict() for c in claims]}
    if readings:
        doc["readings"] = {
            n: {"reading": rd.to_dict(), "summary": {"total": len(cs), "holds": sum(c.holds for c in cs)},
                "claims": [{k: c.to_dict()[k] for k in ("id", "holds", "measured_value", "reason", "measured")}
                           for c in cs]}
            for n, (rd, cs) in readings.items()}
        doc["claim_by_reading"] = {
            c.id: {"by_reading": {n: next(x.holds for x in cs if x.id == c.id) for n, (_, cs) in readings.items()},
                   **dependencies(c.id, readings)} for c in claims}
    return write_json(path, doc, indent=2)


def _md(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def claims_table_md(claims: list[Claim]) -> str:
    """The claims as a Markdown table (id, paper, measured, holds)."""
    rows = ["| claim | paper | measured | holds |", "| --- | --- | --- | --- |"]
    for c in claims:
        rows.append(f"| `{c.id}` ({c.section}): {_md(c.text)} | {_md(c.paper_value)} | {_md(c.measured_value)} "
                    f"| {'yes' if c.holds else '**no**'} |")
    return "\n".join(rows)


def write_report(path: str | Path, claims: list[Claim], *, params: dict[str, Any],
                 run_rows: list[dict[str, Any]], figures: Mapping[str, Path], wall_time_s: float,
                 timings: Mapping[str, float], readings: Outcomes | None = None) -> Path:
    """Write ``report.md``: run parameters, the runs, the claims table, why some do not hold, figures.

    With ``readings``: the readings' choices, the claim x reading table, and for every claim that
    misses under some reading, the unprinted choice it depends on.

    Raises:
        OutputError: the file cannot be written.
    """
    n_hold = sum(c.holds for c in claims)
    L: list[str] = ["# Reproduction of the WDCMM paper's section IV", ""]
    L += [f"{n_hold} of {len(claims)} claims hold. Wall time of `reproduce`: **{wall_time_s:.1f} s** "
          f"(all runs done after {timings.get('simulations_s', float('nan')):.1f} s on {params.get('workers')} "
          f"worker process(es); figure jobs {timings.get('figures_s', 0.0):.1f} s of work, overlapping the "
          f"runs; claims {timings.get('claims_s', float('nan')):.2f} s). Generated {params.get('date', '?')} "
          f"on {params.get('cores', '?')} core(s), Python {params.get('python', '?')}.", ""]
    rd = readings[params["reading"]][0] if readings and params.get("reading") in readings else None
    L += ["## Run parameters", ""]
    L += [f"- robot: `{params.get('robot')}` (docs/model.md); integrator `{params.get('integrator')}`, "
          f"dt = {params.get('dt_s')} s; package version {params.get('version')}",
          "- Scheme 1: formulation `scheme1` (eq. (4) with nu = 6, eta = 0, lambda_p = 20, "
          "Lambda = diag(0, 0, 1, ..., 1)); Scheme 2: formulation `wdcmm` (same, eta = 0.01) - Table I",
          "- circle (printed): R = 1.2 m, plane tilted pi/24 from the XY plane, D = 30 s, theta(0) = [pi/12, "
          "5pi/12, pi/3, pi/2, pi/2, 0], phi(0) = 7pi/8, C(0) = (0, 0); starts at the initial end-effector "
          "position",
          "- V (printed): two 3.5 m legs in a horizontal plane, D = 20 s, turning point at t = 10 s, theta(0) = "
          "[pi/6, pi/2, pi/3, -pi/2, -pi/2, 0], phi(0) = pi/3; opening 60 deg symmetric about phi(0) (not printed)",
          "- time scaling s(t) = sin^2(pi t / (2 T)); the circle's plane tilted about the line through its start "
          "and its centre"]
    if rd is not None:
        L += [f"- reading `{rd.name}` (the choices the paper does not print; docs/readings.md): "
              + "; ".join(f"{k}: {v}" for k, v in rd.choices.items())]
    L.append("")
    L += ["## Runs", "",
          "| run | scheme | steps | sim time [s] | max error [m] | max abs theta-dot [rad/s] | "
          "max abs phi-dot [rad/s] | min w_arm | w: start -> end | complete |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in run_rows:
        m = r["metrics"]
        L.append(f"| `{r['name']}` | {r['scheme']} | {m.get('steps')} | {r['seconds']:.2f} | "
                 f"{fmt_number(m.get('max_position_error_m'))} | "
                 f"{fmt_number(m.get('max_abs_theta_dot_rad_s'))} | "
                 f"{fmt_number(m.get('max_abs_phi_dot_rad_s'))} | {fmt_number(m.get('min_w_arm'))} | "
                 f"{fmt_number(m.get('initial_w'))} -> {fmt_number(m.get('final_w'))} | "
                 f"{'yes' if m.get('complete') else '**no**'} |")
    L += ["", "## Claims (paper section IV) against the measurements", "", claims_table_md(claims), ""]
    if readings:
        names = list(readings)
        L += ["## Every claim under every reading", "",
              "The paper does not print where the circle lies relative to the robot, which way it is traversed, "
              "how the V is timed at its corner, nor the integrator. Each reading fixes all of them "
              "(docs/readings.md); the criteria are the same under every reading.", "",
              readings_table_md([readings[n][0] for n in names], params.get("reading", names[0])), "",
              matrix_md(readings), ""]
    L += ["### Criteria", ""]
    L += [f"- `{c.id}`: {_md(c.criterion)}" for c in claims]
    L += ["", "## Discussion", ""]
    fails = [c for c in claims if not c.holds]
    if fails:
        L += ["Claims that do not hold here, and why they may differ from the paper:", ""]
        L += [f"- `{c.id}`: measured {_md(c.measured_value)} (paper: {_md(c.paper_value)}). "
              f"{_md(c.reason[:1].upper() + c.reason[1:])}." for c in fails]
        L.append("")
    else:
        L += ["Every claim holds.", ""]
    if readings and len(readings) > 1:
        bullets = discussion_md(readings)
        L += ["Which unprinted choice each claim that misses under some reading depends on (a choice whose "
              "values where the claim holds never occur where it misses):", ""]
        L += [*(bullets or ["- every claim holds under every reading."]), ""]
    rows = {r["name"]: r["metrics"] for r in run_rows}
    if V_S1 in rows and V_S2 in rows and rows[V_S1].get("steps", 0) > 1:
        a, b = rows[V_S1], rows[V_S2]
        f = fmt_number
        L += [f"The V path under Scheme 1 (`{V_S1}`, not shown in the paper) shows the problem Scheme 2 "
              f"remedies there too: max |theta-dot| {f(a['max_abs_theta_dot_rad_s'], 'rad/s')} (Scheme 2: "
              f"{f(b['max_abs_theta_dot_rad_s'], 'rad/s')}), min w_arm {f(a['min_w_arm'])} (Scheme 2: "
              f"{f(b['min_w_arm'])}), peak rate of change of qdot {f(a['saltus_rad_s2'], 'rad/s^2')} "
              f"(Scheme 2: {f(b['saltus_rad_s2'], 'rad/s^2')}).", ""]
    L += ["The thresholds of the criteria are fixed in `wdcmm_qp/paper/claims/` before looking at the runs and "
          "are never adjusted to make a claim hold, under any reading. The paper's numbers are read from its "
          "text; the placement of the circle, its sense and the V's timing are not printed, so each reading "
          "fixes them - claims about *when* something happens are the most sensitive to that.", ""]
    if figures:
        L += ["## Figures", ""]
        for key, p in figures.items():
            L += [f"### {key}", "", f"![{key}]({Path(p).name})", ""]
    return atomic_write_text(path, "\n".join(L) + "\n")
