"""The sweep's result: :class:`SweepTable`, one row per cell, and its CSV / JSON files."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..infra.files import atomic_write_text, write_json

if TYPE_CHECKING:
    from .spec import SweepSpec

TIMING_COLUMNS = ("wall_time_s", "law_time_median_us", "law_time_p95_us")
"""Columns that measure time spent (they differ between runs); everything else is deterministic."""

PARAM_COLUMNS = ("i_nu", "i_eta", "nu", "eta", "task", "formulation", "law", "lambda_p", "dt_s",
                 "integrator", "solver", "status", "error_type", "error", "failed_at_s")


def is_timing_column(name: str) -> bool:
    """True for a column that measures wall time (not reproducible between runs)."""
    if name in TIMING_COLUMNS:
        return True
    return "time" in name and not name.startswith("time_of_") and name.endswith(("_s", "_ms", "_us"))


def _csv_text(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    return str(v)


class SweepTable:
    """One row per cell (parameters, status, metrics), in grid order (nu outer, eta inner).

    Attributes:
        rows: list of dicts, one per cell, all with the keys :attr:`columns` (``None`` where a
            failed cell has no value).
        columns: column names, parameters first, then metrics, then timing.
        spec: the sweep's identity (:meth:`SweepSpec.identity`), JSON-ready.
    """

    def __init__(self, rows: list[dict[str, Any]], columns: list[str], spec: dict[str, Any] | None = None) -> None:
        self.columns = list(columns)
        self.rows: list[dict[str, Any]] = [{c: r.get(c) for c in self.columns} for r in rows]
        self.spec = spec or {}

    # -- construction -----------------------------------------------------------------------
    @classmethod
    def from_records(cls, spec: SweepSpec, records: dict[str, dict[str, Any]]) -> SweepTable:
        """Build from cell records keyed by :attr:`Cell.key` (missing cells are left out)."""
        f = spec.config.formulation
        rows = []
        metric_cols: list[str] = []
        seen: set[str] = set()
        for c in spec.cells:
            rec = records.get(c.key)
            if rec is None:
                continue
            row: dict[str, Any] = {
                "i_nu": c.i_nu, "i_eta": c.i_eta, "nu": c.nu, "eta": c.eta, "task": spec.config.task.name,
                "formulation": f.name, "law": f.law, "lambda_p": f.lambda_p, "dt_s": spec.config.dt,
                "integrator": spec.config.integrator, "solver": spec.solver, "status": rec.get("status"),
                "error_type": rec.get("error_type"), "error": rec.get("error"),
                "failed_at_s": rec.get("failed_at_s"),
            }
            for k, v in (rec.get("metrics") or {}).items():
                row[k] = v
                if k not in seen and k not in PARAM_COLUMNS:
                    seen.add(k)
                    metric_cols.append(k)
            row["wall_time_s"] = rec.get("wall_time_s")
            rows.append(row)
        det = [m for m in metric_cols if not is_timing_column(m)]
        timing = [m for m in metric_cols if is_timing_column(m) and m != "wall_time_s"]
        return cls(rows, [*PARAM_COLUMNS, *det, *timing, "wall_time_s"], spec.identity())

    @classmethod
    def from_json(cls, path: str | Path) -> SweepTable:
        """Read a ``table.json`` written by :meth:`to_json`."""
        doc = json.loads(Path(path).read_text())
        return cls(doc["rows"], doc["columns"], doc.get("spec"))

    # -- access -----------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.rows)

    def __repr__(self) -> str:
        return f"SweepTable({len(self.rows)} cells, {len(self.failed)} failed, {len(self.columns)} columns)"

    @property
    def ok(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["status"] == "ok"]

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["status"] != "ok"]

    @property
    def nu_values(self) -> list[float]:
        return sorted({r["nu"] for r in self.rows})

    @property
    def eta_values(self) -> list[float]:
        return sorted({r["eta"] for r in self.rows})

    def column(self, name: str) -> list[Any]:
        return [r.get(name) for r in self.rows]

    def value(self, nu: float, eta: float, metric: str) -> Any:
        """The metric of cell (nu, eta), ``None`` if absent or failed."""
        for r in self.rows:
            if r["nu"] == nu and r["eta"] == eta:
                return r.get(metric)
        return None

    def grid(self, metric: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(nu values, eta values, array [len(nu), len(eta)] of the metric; NaN where failed or missing)."""
        nus, etas = self.nu_values, self.eta_values
        a = np.full((len(nus), len(etas)), np.nan)
        iu = {v: i for i, v in enumerate(nus)}
        ie = {v: j for j, v in enumerate(etas)}
        for r in self.rows:
            v = r.get(metric)
            if isinstance(v, bool):
                v = float(v)
            if isinstance(v, (int, float)):
                a[iu[r["nu"]], ie[r["eta"]]] = v
        return np.array(nus), np.array(etas), a

    def without(self, columns: Iterable[str]) -> SweepTable:
        drop = set(columns)
        return SweepTable(self.rows, [c for c in self.columns if c not in drop], self.spec)

    def without_timing(self) -> SweepTable:
        """The table without the wall-time columns (what must match between runs)."""
        return self.without(c for c in self.columns if is_timing_column(c))

    def equals(self, other: SweepTable, *, ignore_timing: bool = True) -> bool:
        a, b = (self.without_timing(), other.without_timing()) if ignore_timing else (self, other)
        return a.columns == b.columns and a.rows == b.rows

    def to_pandas(self):  # type: ignore[no-untyped-def]
        """A pandas DataFrame (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.rows, columns=self.columns)

    # -- files ------------------------------------------------------------------------------
    def to_csv_text(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow([_csv_text(r[c]) for c in self.columns])
        return buf.getvalue()

    def to_csv(self, path: str | Path) -> Path:
        return atomic_write_text(path, self.to_csv_text())

    def to_json(self, path: str | Path) -> Path:
        doc = {"spec": self.spec, "columns": self.columns, "rows": [{c: r[c] for c in self.columns} for r in self.rows]}
        return write_json(path, doc, nonfinite="null")
