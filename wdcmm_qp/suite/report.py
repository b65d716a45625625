"""The suite's leaderboard, results JSON, CSV and report.md, computed from the cell records only.

Leaderboard: one row per robot and formulation, ranked by successes (more first), then by the
worst max error over the trajectories (smaller first). Columns: successes / runs, and over the
trajectories the largest max error, the RMS of the runs' RMS errors, the largest max |theta-dot|,
the largest saltus, the smallest w_arm(t) / w_arm(0) and w_arm, the largest bound violation, and
the median time per step.
"""

from __future__ import annotations

import csv
import io
import math
from typing import Any

import numpy as np

from ..infra.numbers import fmt_number as fmt
from .spec import SuiteSpec

TIMING_KEYS = ("time_per_step_ms", "wall_time_s", "cpu_time_s", "kernel_load_s")
"""Entries that differ between two runs of the same suite (the machine's speed and load)."""

#: (column, key, how the trajectories' values combine)
BOARD = (("max error [m]", "max_position_error_m", "max"),
         ("RMS error [m]", "rms_position_error_m", "rms"),
         ("max abs(theta-dot) [rad/s]", "max_abs_theta_dot_rad_s", "max"),
         ("saltus [rad/s^2]", "saltus_rad_s2", "max"),
         ("min w_arm / w_arm(0)", "min_w_arm_ratio", "min"),
         ("min w_arm", "min_w_arm", "min"),
         ("bound violation [rad/s]", "bound_violation_rad_s", "max"),
         ("time per step [ms]", "time_per_step_ms", "median"))


def _combine(vals: list[float], how: str) -> float | None:
    v = [x for x in vals if isinstance(x, (int, float)) and math.isfinite(x)]
    if not v:
        return None
    if how == "rms":
        return float(np.sqrt(np.mean(np.square(v))))
    if how == "median":
        return float(np.median(v))
    return float(max(v) if how == "max" else min(v))


def leaderboard(spec: SuiteSpec, records: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """The leaderboard rows (module docstring), ranked within each robot."""
    rows = []
    for robot in spec.robots:
        block = []
        for form in spec.formulations:
            recs = [records[k] for k in (c.key for c in spec.cells if c.robot == robot and c.formulation == form)
                    if k in records]
            row: dict[str, Any] = {"robot": robot, "formulation": form, "runs": len(recs),
                                   "successes": sum(bool(r.get("success")) for r in recs),
                                   "incomplete": sum(r.get("status") != "ok" for r in recs)}
            for _, key, how in BOARD:
                row[key] = _combine([r.get("metrics", {}).get(key) for r in recs], how)
            block.append(row)
        block.sort(key=lambda r: (-r["successes"], math.inf if r["max_position_error_m"] is None
                                  else r["max_position_error_m"]))
        rows += [dict(r, rank=i + 1) for i, r in enumerate(block)]
    return rows


def results_doc(spec: SuiteSpec, records: dict[str, dict[str, Any]], *, elapsed_s: float, where: str) -> dict[str, Any]:
    """results.json: the suite, the criterion, every cell's record (without its time series), the leaderboard."""
    cells = [{"key": c.key, **{k: v for k, v in records[c.key].items() if k not in ("series", "checksum", "digest",
                                                                                  "key")}}
             for c in spec.cells if c.key in records]
    return {"suite": spec.suite.name, "suite_version": spec.suite.version, "quick": spec.quick,
            "criterion": spec.success.model_dump(), "dt_s": spec.suite.dt,
            "trajectories": [{"id": e.id, "kind": e.kind, "duration_s": spec.configs[
                next(c.key for c in spec.cells if c.trajectory == e.id)].task.duration,
                "description": e.description, "stress": e.stress} for e in spec.entries],
            "formulations": list(spec.formulations), "robots": list(spec.robots),
            "leaderboard": leaderboard(spec, records), "cells": cells,
            "elapsed_s": elapsed_s, "where": where}


def leaderboard_csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    keys = ["robot", "rank", "formulation", "successes", "runs", "incomplete", *(k for _, k, _ in BOARD)]
    w = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
    return buf.getvalue()


def _board_md(rows: list[dict[str, Any]], robot: str) -> list[str]:
    head = ["rank", "formulation", "successes", *(c for c, _, _ in BOARD)]
    out = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in (r for r in rows if r["robot"] == robot):
        out.append(f"| {r['rank']} | {r['formulation']} | {r['successes']}/{r['runs']} | "
                   + " | ".join(fmt(r[k]) for _, k, _ in BOARD) + " |")
    return out


def _cells_md(spec: SuiteSpec, records: dict[str, dict[str, Any]], robot: str) -> list[str]:
    out = ["| trajectory | formulation | success | max error [m] | RMS error [m] | max abs(theta-dot) | saltus | "
           "min w_arm ratio | bound viol. | ms/step |", "|" + " --- |" * 10]
    for c in (c for c in spec.cells if c.robot == robot):
        r = records.get(c.key)
        if r is None:
            continue
        m = r.get("metrics", {})
        ok = "yes" if r.get("success") else "no (" + ", ".join(r.get("missed", [])) + ")"
        if r.get("status") != "ok" and r.get("failed_at_s") is not None:
            ok += f", stopped at {fmt(r['failed_at_s'])} s"
        out.append(f"| {c.trajectory} | {c.formulation} | {ok} | " + " | ".join(fmt(m.get(k)) for k in (
            "max_position_error_m", "rms_position_error_m", "max_abs_theta_dot_rad_s", "saltus_rad_s2",
            "min_w_arm_ratio", "bound_violation_rad_s", "time_per_step_ms")) + " |")
    return out


def smoke_note(spec: SuiteSpec) -> str:
    """What a ``--quick`` run is: a smoke run (everything runs end to end), not a measurement of success."""
    return (f"**A smoke run** (`--quick`): each trajectory is squeezed into {fmt(spec.suite.quick.duration)} s, so "
            "the speed limits bind and the success criterion is not a fair test; the success counts below only "
            "show that every run completes and is judged. The full suite (without `--quick`) is the measurement.")


def report_md(spec: SuiteSpec, records: dict[str, dict[str, Any]], *, elapsed_s: float, computed: int,
              where: str, figures: bool) -> str:
    s, crit = spec.suite, spec.success
    rows = leaderboard(spec, records)
    cpu = [r["cpu_time_s"] for r in records.values() if isinstance(r.get("cpu_time_s"), (int, float))]
    lines = [f"# Trajectory suite: {s.name} v{s.version}" + (" (quick subset: a smoke run)" if spec.quick else ""), "",
             *([smoke_note(spec), ""] if spec.quick else []),
             f"{len(spec.entries)} trajectories x {len(spec.formulations)} formulations x {len(spec.robots)} robots "
             f"= {len(spec.cells)} runs (dt = {fmt(s.dt)} s, RK4); {computed} computed now on {where} in "
             f"{elapsed_s:.1f} s ("
             + (f"CPU time of the {len(cpu)} recorded runs, a kernel's C compile included: {fmt(sum(cpu))} s; "
                if cpu else "")
             + "timings depend on the machine and its load).", "",
             f"**Success**: the run completes, max |r_d - r| <= {fmt(crit.max_position_error_m)} m, "
             f"w_arm(t) / w_arm(0) >= {fmt(crit.min_w_arm_ratio)} throughout, and |phi-dot| <= "
             f"{fmt(crit.wheel_velocity_rad_s)} rad/s, |theta-dot| <= {fmt(crit.joint_velocity_rad_s)} rad/s "
             f"(to {fmt(crit.velocity_tolerance_rad_s)} rad/s), for every formulation; a robot whose file says "
             "limits = \"urdf\" is judged against its URDF's velocity limits instead (a prismatic joint's in m/s). "
             "Bound violation is max(|qdot| - bound, 0) against these bounds.", ""]
    for robot in spec.robots:
        lines += [f"## Leaderboard: {robot}", "", *_board_md(rows, robot), ""]
    lines += ["## Trajectories", "", "| id | kind | duration [s] | what | why it stresses the scheme |",
              "| --- | --- | --- | --- | --- |"]
    for e in spec.entries:
        dur = spec.configs[next(c.key for c in spec.cells if c.trajectory == e.id)].task.duration
        lines.append(f"| {e.id} | {e.kind} | {fmt(dur)} | {e.description} | {e.stress} |")
    lines.append("")
    for robot in spec.robots:
        lines += [f"## Every run: {robot}", "", *_cells_md(spec, records, robot), ""]
    if figures:
        lines += ["## Figures", "", "`errors.png`: |r_d - r| over time, `w_arm.png`: w_arm(t) / w_arm(0); one panel "
                  "per trajectory (rows) and robot (columns), one line per formulation.", ""]
    return "\n".join(lines)
