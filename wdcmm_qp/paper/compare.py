"""Every claim under every reading: the claim x reading table and which unprinted choice a claim depends on.

Only the choices the claim's runs use are considered (:func:`~.readings.choices_of`): the
circle's claims cannot depend on the V's timing. Two statements are made per claim:

* it *depends on* a choice when, among the readings evaluated, the values of that choice in the
  readings where the claim holds never occur in the readings where it does not;
* for each reading where it misses, the choices in which that reading differs from the nearest
  reading where it holds (fewest differing choices): changing those turns the claim around.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .claims import Claim
from .readings import Reading, choices_of


def dependencies(claim_id: str, outcomes: Mapping[str, tuple[Reading, list[Claim]]]) -> dict[str, Any]:
    """Where ``claim_id`` holds and misses, and the choices that separate the two.

    Returns:
        ``{"holds": [readings], "misses": [readings], "depends_on": {choice: {"holds": [values],
        "misses": [values]}}}``; ``depends_on`` is empty when the claim holds or misses everywhere.
    """
    held: list[str] = []
    missed: list[str] = []
    runs: list[str] = []
    for name, (_, claims) in outcomes.items():
        c = next(c for c in claims if c.id == claim_id)
        (held if c.holds else missed).append(name)
        runs = c.runs
    dep: dict[str, dict[str, list[str]]] = {}
    nearest: dict[str, dict[str, Any]] = {}
    if held and missed:
        choices = choices_of(runs)
        val = lambda n, k: outcomes[n][0].choices.get(k, "?")  # noqa: E731
        for k in choices:
            vh, vm = sorted({val(n, k) for n in held}), sorted({val(n, k) for n in missed})
            if not set(vh) & set(vm):
                dep[k] = {"holds": vh, "misses": vm}
        for m in missed:
            diffs = {h: [k for k in choices if val(h, k) != val(m, k)] for h in held}
            h = min(held, key=lambda x: len(diffs[x]))
            nearest[m] = {"holds_under": h, "differs_in": {k: {"here": val(m, k), "there": val(h, k)}
                                                           for k in diffs[h]}}
    return {"holds": held, "misses": missed, "depends_on": dep, "nearest_holding": nearest}


def _md(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def readings_table_md(readings: list[Reading], primary: str) -> str:
    """The readings' choices as a Markdown table (one row per reading)."""
    keys: list[str] = []
    for r in readings:
        keys += [k for k in r.choices if k not in keys]
    rows = ["| reading | " + " | ".join(keys) + " |", "| --- |" + " --- |" * len(keys)]
    for r in readings:
        mark = " (default)" if r.name == primary else ""
        rows.append(f"| `{r.name}`{mark} | " + " | ".join(_md(r.choices.get(k, "")) for k in keys) + " |")
    return "\n".join(rows)


def matrix_md(outcomes: Mapping[str, tuple[Reading, list[Claim]]]) -> str:
    """The claim x reading table: holds or not, and the measured value, per reading."""
    names = list(outcomes)
    rows = ["| claim | " + " | ".join(f"`{n}`" for n in names) + " |", "| --- |" + " --- |" * len(names)]
    first = outcomes[names[0]][1]
    for i, c in enumerate(first):
        cells = []
        for n in names:
            ci = outcomes[n][1][i]
            cells.append(f"{'yes' if ci.holds else '**no**'}: {_md(_short(ci.measured_value, 70))}")
        rows.append(f"| `{c.id}` | " + " | ".join(cells) + " |")
    totals = [f"**{sum(c.holds for c in outcomes[n][1])} of {len(first)}**" for n in names]
    rows.append("| claims that hold | " + " | ".join(totals) + " |")
    return "\n".join(rows)


def _short(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 3] + "..."


def discussion_md(outcomes: Mapping[str, tuple[Reading, list[Claim]]]) -> list[str]:
    """One bullet per claim that misses under some reading: where, and which unprinted choice it depends on."""
    names = list(outcomes)
    out: list[str] = []
    for c in outcomes[names[0]][1]:
        d = dependencies(c.id, outcomes)
        if not d["misses"]:
            continue
        where = ", ".join(f"`{n}`" for n in d["misses"])
        if not d["holds"]:
            reason = next(x for x in outcomes[names[0]][1] if x.id == c.id).reason
            out.append(f"- `{c.id}` misses under every reading ({where}), so it does not depend on the choices "
                       f"varied here. {_md(reason[:1].upper() + reason[1:])}.")
            continue
        if d["depends_on"]:
            parts = [f"the {k} is {' or '.join(v['holds'])}" for k, v in d["depends_on"].items()]
            dep = "among these readings it holds exactly where " + ", and where ".join(parts)
        else:
            dep = "among these readings no single choice decides it"
        near = []
        for m, nh in d["nearest_holding"].items():
            diff = " and ".join(f"the {k} ({v['here']} instead of {v['there']})" for k, v in nh["differs_in"].items())
            near.append(f"`{m}` differs from `{nh['holds_under']}` only in {diff}")
        out.append(f"- `{c.id}` misses under {where} and holds under "
                   f"{', '.join(f'`{n}`' for n in d['holds'])}: {dep}. " + "; ".join(near) + ".")
    return out
