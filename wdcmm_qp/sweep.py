"""Parameter sweeps over the null-space gain nu and the damping coefficient eta (paper eq. (4)).

Every cell of the nu x eta grid is one full simulation,
``simulate(robot, formulation.with_params(nu=nu, eta=eta), task, dt=dt, law_options=...)``, and
its :attr:`~wdcmm_qp.result.SimulationResult.metrics` become one row of a :class:`SweepTable`.

Grid syntax (:func:`parse_values`), comma-separated items, each a number or a range:

* ``0,3,6`` -- a list;
* ``lin:A:B:N`` -- N evenly spaced values from A to B (``lin:0:12:13`` = 0, 1, ..., 12);
* ``log:A:B:N`` -- N log-spaced values from A > 0 to B (``log:1e-4:1e-1:7``);
* items combine: ``0,log:1e-5:1:11`` (eta = 0 plus 11 log-spaced values).

Values are sorted; duplicates, negatives, NaN/inf and empty items are refused.

Execution: a local process pool (default, ``workers = os.cpu_count()``), in-process when
``workers == 1``, or a ``dask.distributed`` cluster (``scheduler="tcp://host:8786"``,
``dask="local"`` for a LocalCluster on this machine, or an existing ``client=``). Dask is imported
only then. Workers return metrics only; the calling process writes every finished cell at once
(atomically) as ``<out>/cells/nuIII_etaJJJ.json``, after ``<out>/sweep.json`` (the manifest: what
defines the sweep). Restarted with the same arguments, only the missing cells are computed, and
the final table is identical to an uninterrupted run's (apart from the timing columns,
:data:`TIMING_COLUMNS`). An output directory holding another sweep is refused unless
``overwrite=True``.

Outputs in ``out``: ``table.csv`` / ``table.json`` (one row per cell, parameters and metrics),
``heatmap_<metric>.png`` and ``summary.md`` (trade-offs, computed from the table).

A cell that fails (:class:`~wdcmm_qp.errors.WdcmmError`, e.g. a non-finite state, or a run
whose metrics are not finite) is recorded with ``status = "failed"`` and its error text; the
sweep goes on. Unexpected exceptions (bugs, a broken worker environment) are recorded the same
way but recomputed when the sweep is resumed.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
import socket
import sys
import tempfile
import time
import traceback
import uuid
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError, OutputError, SimulationError, WdcmmError
from .formulation import Formulation, load_formulation
from .robot import Robot, load_robot
from .tasks import Task, make_task

DEFAULT_NU = "lin:0:11:12"
"""Default nu grid: 0, 1, ..., 11 (12 values, the paper's nu = 6 included)."""
DEFAULT_ETA = "0,log:1e-5:1:11"
"""Default eta grid: 0 and 11 values from 1e-5 to 1 (half-decade steps; the paper's 0.01 included)."""

TIMING_COLUMNS = ("wall_time_s", "law_time_median_us", "law_time_p95_us")
"""Columns that measure time spent (they differ between runs); everything else is deterministic."""

PARAM_COLUMNS = ("i_nu", "i_eta", "nu", "eta", "task", "formulation", "law", "lambda_p", "dt_s",
                 "integrator", "solver", "status", "error_type", "error", "failed_at_s")

HEATMAPS: tuple[tuple[str, str, bool], ...] = (
    # (metric column, label, higher is better)
    ("max_position_error_m", "max position error [m]", False),
    ("max_abs_theta_dot_rad_s", "max |theta-dot| [rad/s]", False),
    ("saltus_theta_rad_s2", "saltus of theta-dot, max |d theta-dot / dt| [rad/s^2]", False),
    ("saltus_rad_s2", "saltus of q-dot (wheels included) [rad/s^2]", False),
    ("min_w_arm", "min w_arm = det(J_arm J_arm^T)", True),
    ("final_w", "final w = det(J J^T)", True),
)

MANIFEST = "sweep.json"
CELLS = "cells"
OUTPUT_FILES = ("table.csv", "table.json", "summary.md")


def is_timing_column(name: str) -> bool:
    """True for a column that measures wall time (not reproducible between runs)."""
    if name in TIMING_COLUMNS:
        return True
    return "time" in name and not name.startswith("time_of_") and name.endswith(("_s", "_ms", "_us"))


# ----------------------------------------------------------------------------------------------
# grid parsing
# ----------------------------------------------------------------------------------------------

_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")
_INT = re.compile(r"^\d+$")


def _number(tok: str, name: str, text: str) -> float:
    tok = tok.strip()
    if not _NUMBER.match(tok):
        raise ConfigError(f"{name}: {tok!r} in {text!r} is not a number", name=name, value=text)
    v = float(tok)
    if not math.isfinite(v):
        raise ConfigError(f"{name}: {tok!r} in {text!r} is not a finite number", name=name, value=text)
    return v


def _range(item: str, name: str, text: str) -> list[float]:
    parts = item.split(":")
    kind = parts[0].strip().lower()
    if len(parts) != 4:
        raise ConfigError(f"{name}: range {item!r} in {text!r} must be {kind}:START:STOP:COUNT",
                          name=name, value=text)
    a = _number(parts[1], name, text)
    b = _number(parts[2], name, text)
    n_txt = parts[3].strip()
    if not _INT.match(n_txt) or int(n_txt) < 1:
        raise ConfigError(f"{name}: range {item!r} in {text!r}: COUNT must be an integer >= 1, got {n_txt!r}",
                          name=name, value=text)
    n = int(n_txt)
    if a > b or (a == b) != (n == 1):
        raise ConfigError(f"{name}: range {item!r} in {text!r}: need START < STOP with COUNT >= 2 "
                          "(or START = STOP with COUNT = 1)", name=name, value=text)
    if kind == "lin":
        vals = np.linspace(a, b, n)
    else:
        if a <= 0:
            raise ConfigError(f"{name}: log range {item!r} in {text!r} needs START > 0", name=name, value=text)
        vals = 10.0 ** np.linspace(math.log10(a), math.log10(b), n)
        vals[0], vals[-1] = a, b
    return [float(v) for v in vals]


def parse_values(text: str | float | Sequence[float], name: str = "value") -> tuple[float, ...]:
    """Parse a grid (``"0,3,6"``, ``"lin:0:12:13"``, ``"0,log:1e-4:1e-1:6"``, or a sequence of numbers).

    Returns the values sorted ascending.

    Raises:
        ConfigError: empty text or item, malformed number or range, NaN/inf, a negative value,
            or a duplicate; the message quotes the bad text.
    """
    vals: list[float] = []
    if isinstance(text, str):
        if not text.strip():
            raise ConfigError(f"{name}: empty grid {text!r}", name=name, value=text)
        for item in text.split(","):
            it = item.strip()
            if not it:
                raise ConfigError(f"{name}: empty item in {text!r}", name=name, value=text)
            head = it.split(":", 1)[0].strip().lower()
            if ":" in it:
                if head not in ("lin", "log"):
                    raise ConfigError(f"{name}: unknown range kind {head!r} in {text!r}; use lin:A:B:N or "
                                      "log:A:B:N", name=name, value=text)
                vals.extend(_range(it, name, text))
            else:
                vals.append(_number(it, name, text))
    else:
        seq = [text] if isinstance(text, (int, float, np.number)) else list(text)
        if not seq:
            raise ConfigError(f"{name}: empty grid", name=name, value=text)
        for v in seq:
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number)) \
                    or not math.isfinite(float(v)):
                raise ConfigError(f"{name}: {v!r} in {seq!r} is not a finite number", name=name, value=text)
            vals.append(float(v))
    neg = [v for v in vals if v < 0]
    if neg:
        raise ConfigError(f"{name} must be >= 0; got {neg[0]!r} in {text!r}", name=name, value=text)
    out = sorted(vals)
    dup = sorted({a for a, b in zip(out, out[1:], strict=False) if a == b})
    if dup:
        raise ConfigError(f"{name}: duplicate value {dup[0]!r} in {text!r}", name=name, value=text)
    return tuple(out)


def format_grid(values: Sequence[float]) -> str:
    """A short, exact text for a grid (``0,1e-05,...``), as accepted by :func:`parse_values`."""
    return ",".join(repr(float(v)) for v in values)


# ----------------------------------------------------------------------------------------------
# the sweep definition
# ----------------------------------------------------------------------------------------------

def _roundtrip(x: Any) -> Any:
    return json.loads(json.dumps(x, default=str))


def _file_sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


@dataclass(frozen=True)
class Cell:
    """One grid point: indices into the nu and eta grids and the values."""

    i_nu: int
    i_eta: int
    nu: float
    eta: float

    @property
    def key(self) -> str:
        return f"nu{self.i_nu:03d}_eta{self.i_eta:03d}"


@dataclass(frozen=True)
class SweepSpec:
    """Everything that defines a sweep (and so its results); the manifest records :meth:`identity`."""

    robot: Robot
    formulation: Formulation
    task: Task
    nu: tuple[float, ...]
    eta: tuple[float, ...]
    dt: float = 0.01
    integrator: str = "rk4"
    solver: str | None = None
    notes: tuple[str, ...] = field(default=(), compare=False)

    @property
    def law_options(self) -> dict[str, Any] | None:
        return {"solver": self.solver} if self.solver else None

    @property
    def cells(self) -> list[Cell]:
        return [Cell(i, j, nu, eta) for i, nu in enumerate(self.nu) for j, eta in enumerate(self.eta)]

    def identity(self) -> dict[str, Any]:
        """JSON-ready description that must match for a resume (paths and versions are left out)."""
        r = self.robot
        f = self.formulation
        return _roundtrip({
            "robot": {"name": r.name, "urdf_sha256": _file_sha256(r.urdf_path), "base_frame": r.base_frame,
                      "ee_frame": r.ee_frame, "n_arm": r.n_arm,
                      "platform": {"wheel_radius_m": r.platform.wheel_radius,
                                   "half_axle_m": r.platform.half_axle, "offset_m": r.platform.offset}},
            "formulation": {"name": f.name, "law": f.law, "lambda_p": f.lambda_p,
                            "Lambda": f.Lambda if isinstance(f.Lambda, str) else list(f.Lambda),
                            "tables": f.tables},
            "task": self.task.to_dict(),
            "nu": list(self.nu), "eta": list(self.eta),
            "dt_s": self.dt, "integrator": self.integrator, "solver": self.solver,
        })

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.identity(), sort_keys=True).encode()).hexdigest()[:16]


def make_spec(
    task: str | Task = "circle",
    formulation: str | Path | Formulation = "wdcmm",
    nu: str | Sequence[float] = DEFAULT_NU,
    eta: str | Sequence[float] = DEFAULT_ETA,
    *,
    solver: str | None = None,
    dt: float = 0.01,
    task_params: dict[str, Any] | None = None,
    robot: str | Path | Robot = "wmsdm",
    integrator: str = "rk4",
    params: dict[str, Any] | None = None,
) -> SweepSpec:
    """Validate the inputs of a sweep and check the first cell can be built (no simulation is run).

    Raises:
        ConfigError: a bad grid, task, formulation, option, or ``solver`` given for a closed-form
            formulation / unknown to the QP layer.
    """
    from .laws import make_law
    from .simulator import INTEGRATORS

    nus = parse_values(nu, "nu")
    etas = parse_values(eta, "eta")
    rob = robot if isinstance(robot, Robot) else load_robot(robot)
    form = load_formulation(formulation)
    if params:
        bad = set(params) & {"nu", "eta"}
        if bad:
            raise ConfigError(f"{sorted(bad)} are swept; give them as the nu/eta grids, not as fixed "
                              "parameters", name="params", value=sorted(bad))
        over = dict(params)
        if isinstance(over.get("Lambda"), list):
            over["Lambda"] = tuple(over["Lambda"])
        unknown = set(over) - {"lambda_p", "Lambda"}
        if unknown:
            raise ConfigError(f"unknown formulation parameters {sorted(unknown)}", name="params",
                              value=sorted(unknown))
        form = form.with_params(**over)
    if isinstance(task, Task):
        if task_params:
            raise ConfigError("task_params apply to a task given by name, not to a Task object",
                              name="task_params", value=task_params)
        tk = task
    else:
        tp = dict(task_params or {})
        for key in ("theta0", "xy0"):
            if isinstance(tp.get(key), list):
                tp[key] = tuple(tp[key])
        tk = make_task(str(task), **tp)
    tk.initial_p(rob.n_arm)
    form.Lambda_diag(rob.n_q)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise ConfigError(f"dt must be a finite positive time step [s], got {dt!r}", name="dt", value=dt)
    if integrator not in INTEGRATORS:
        raise ConfigError(f"unknown integrator {integrator!r}; known: {list(INTEGRATORS)}",
                          name="integrator", value=integrator)
    if solver is not None and (not isinstance(solver, str) or not solver.strip()):
        raise ConfigError(f"solver must be a solver name, got {solver!r}", name="solver", value=solver)
    notes: list[str] = []
    if form.law == "mvn":
        notes.append(f"formulation {form.name!r} has law 'mvn' (J^+ r'), which uses neither nu nor eta: "
                     "every cell is the same run")
    elif form.law == "gradient_projection":
        notes.append(f"formulation {form.name!r} has law 'gradient_projection' (eq. (2)), which does not "
                     "use eta: the eta columns repeat")
    for msg in notes:
        warnings.warn(msg, stacklevel=2)
    spec = SweepSpec(rob, form, tk, nus, etas, float(dt), integrator, solver, tuple(notes))
    # Pre-flight: build the law of every cell (cheap) so bad options fail before any work.
    for c in spec.cells:
        try:
            law = make_law(form.with_params(nu=c.nu, eta=c.eta), rob.n_q, robot=rob, **(spec.law_options or {}))
        except ConfigError:
            raise
        except ImportError as exc:
            raise ConfigError(f"formulation {form.name!r} (law {form.law!r}) cannot be built here: {exc}",
                              name="formulation", value=form.name) from exc
        if integrator != "rk4" and getattr(law, "stateful", False):
            raise ConfigError(f"formulation {form.name!r} depends on the previous step; use the rk4 integrator",
                              name="integrator", value=integrator)
        if form.law in ("mvn", "gradient_projection", "wdcmm"):
            break  # closed-form laws do not depend on nu/eta beyond validation
    return spec


# ----------------------------------------------------------------------------------------------
# one cell (runs on a worker)
# ----------------------------------------------------------------------------------------------

def _scalar(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, str):
        return v
    return None


def _clean_metrics(m: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in m.items():
        s = _scalar(v)
        if s is not None:
            out[str(k)] = s
    return out


def _nonfinite(m: dict[str, Any]) -> list[str]:
    return [k for k, v in m.items() if isinstance(v, float) and not math.isfinite(v)]


def run_cell(common: dict[str, Any], nu: float, eta: float) -> dict[str, Any]:
    """Simulate one cell and return its record (runs in a worker; never raises for a failed run).

    ``common`` holds ``robot``, ``formulation``, ``task``, ``dt``, ``integrator``, ``law_options``.
    """
    from . import __version__
    from .simulator import simulate

    t0 = time.perf_counter()
    rec: dict[str, Any] = {"nu": float(nu), "eta": float(eta), "status": "ok", "error_type": None,
                           "error": None, "failed_at_s": None, "expected": True, "metrics": {},
                           "version": __version__}
    try:
        with np.errstate(all="ignore"):
            form = common["formulation"].with_params(nu=float(nu), eta=float(eta))
            res = simulate(common["robot"], form, common["task"], dt=common["dt"],
                           integrator=common["integrator"], law_options=common["law_options"])
            metrics = _clean_metrics(res.metrics)
        bad = _nonfinite(metrics)
        if bad:
            rec.update(status="failed", error_type="NonFiniteMetrics",
                       error=f"run completed but metrics are not finite: {bad}", partial_metrics=metrics)
        else:
            rec["metrics"] = metrics
    except WdcmmError as exc:
        rec.update(status="failed", error_type=type(exc).__name__, error=str(exc))
        if isinstance(exc, SimulationError):
            rec["failed_at_s"] = None if exc.time is None else float(exc.time)
            if exc.result is not None:
                try:
                    with np.errstate(all="ignore"):
                        rec["partial_metrics"] = _clean_metrics(exc.result.metrics)
                except Exception:  # noqa: BLE001 - partial metrics are a courtesy
                    pass
    except Exception as exc:  # noqa: BLE001 - a bug or a broken worker must not stop the sweep
        tb = traceback.format_exception(type(exc), exc, exc.__traceback__)
        rec.update(status="failed", error_type=type(exc).__name__, error=f"{type(exc).__name__}: {exc}",
                   expected=False, traceback="".join(tb[-6:]))
    rec["wall_time_s"] = time.perf_counter() - t0
    return rec


# ----------------------------------------------------------------------------------------------
# the table
# ----------------------------------------------------------------------------------------------

def _csv_text(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    return str(v)


def _json_value(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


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
        f = spec.formulation
        rows = []
        metric_cols: list[str] = []
        seen: set[str] = set()
        for c in spec.cells:
            rec = records.get(c.key)
            if rec is None:
                continue
            row: dict[str, Any] = {
                "i_nu": c.i_nu, "i_eta": c.i_eta, "nu": c.nu, "eta": c.eta, "task": spec.task.name,
                "formulation": f.name, "law": f.law, "lambda_p": f.lambda_p, "dt_s": spec.dt,
                "integrator": spec.integrator, "solver": spec.solver, "status": rec.get("status"),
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
        return _atomic_write(Path(path), self.to_csv_text())

    def to_json(self, path: str | Path) -> Path:
        doc = {"spec": self.spec, "columns": self.columns,
               "rows": [{c: _json_value(r[c]) for c in self.columns} for r in self.rows]}
        return _atomic_write(Path(path), json.dumps(doc, indent=1) + "\n")


# ----------------------------------------------------------------------------------------------
# the output directory: manifest and cell files
# ----------------------------------------------------------------------------------------------

def _atomic_write(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` so that a reader (or a crash) sees the old file or the whole new one."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise
    except OSError as exc:
        raise OutputError(f"cannot write {str(path)!r}: {exc}") from exc
    return path


class SweepStore:
    """The files of one sweep in ``out``: ``sweep.json`` (manifest) and ``cells/<key>.json``."""

    def __init__(self, out: str | Path, spec: SweepSpec, *, overwrite: bool = False) -> None:
        from . import __version__

        self.out = Path(out)
        self.cells_dir = self.out / CELLS
        self.spec = spec
        self.digest = spec.digest()
        ident = spec.identity()
        manifest = self.out / MANIFEST
        if manifest.exists():
            try:
                old = json.loads(manifest.read_text())
                old_ident = old["spec"]
            except (OSError, ValueError, KeyError, TypeError) as exc:
                if not overwrite:
                    raise ConfigError(f"{str(manifest)!r} is not a sweep manifest ({exc}); use --overwrite "
                                      "or another --out", name="out", value=str(self.out)) from exc
                old_ident = None
            if old_ident != ident and not overwrite:
                diff = sorted(k for k in set(ident) | set(old_ident or {})
                              if (old_ident or {}).get(k) != ident.get(k))
                raise ConfigError(f"output directory {str(self.out)!r} holds a sweep with different arguments "
                                  f"(differs in: {', '.join(diff)}); use --overwrite (overwrite=True) to replace "
                                  "it, or another --out", name="out", value=str(self.out))
            if old_ident != ident:
                self.clear()
        elif self.cells_dir.exists() and any(self.cells_dir.glob("*.json")) and not overwrite:
            raise ConfigError(f"output directory {str(self.out)!r} holds cell files but no {MANIFEST}; "
                              "use --overwrite or another --out", name="out", value=str(self.out))
        elif overwrite:
            self.clear()
        try:
            self.cells_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"output directory {str(self.out)!r} cannot be created: {exc}") from exc
        if not manifest.exists():
            doc = {"kind": "wdcmm-qp sweep", "version": __version__, "digest": self.digest,
                   "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "cells": len(spec.cells),
                   "grids": {"nu": format_grid(spec.nu), "eta": format_grid(spec.eta)}, "spec": ident}
            _atomic_write(manifest, json.dumps(doc, indent=1) + "\n")
        for tmp in self.cells_dir.glob(".*.tmp"):  # left by a killed run
            try:
                tmp.unlink()
            except OSError:
                pass

    def clear(self) -> None:
        """Remove this module's files from ``out`` (cells, manifest, table, plots, summary), nothing else."""
        try:
            if self.cells_dir.is_dir():
                for p in self.cells_dir.iterdir():
                    if p.is_file() and (p.suffix == ".json" or p.name.endswith(".tmp")):
                        p.unlink()
            for name in (MANIFEST, *OUTPUT_FILES):
                (self.out / name).unlink(missing_ok=True)
            for p in self.out.glob("heatmap_*.png"):
                p.unlink()
        except OSError as exc:
            raise OutputError(f"cannot clear the sweep in {str(self.out)!r}: {exc}") from exc

    def path(self, cell: Cell) -> Path:
        return self.cells_dir / f"{cell.key}.json"

    def load(self, *, retry_failed: bool = False) -> dict[str, dict[str, Any]]:
        """Finished cells on disk: key -> record (unreadable or foreign files are ignored, so recomputed)."""
        done: dict[str, dict[str, Any]] = {}
        for c in self.spec.cells:
            p = self.path(c)
            if not p.is_file():
                continue
            try:
                rec = json.loads(p.read_text())
            except (OSError, ValueError):
                continue
            if rec.get("digest") != self.digest or rec.get("nu") != c.nu or rec.get("eta") != c.eta:
                continue
            if rec.get("status") != "ok" and (retry_failed or not rec.get("expected", True)):
                continue
            done[c.key] = rec
        return done

    def write(self, cell: Cell, rec: dict[str, Any]) -> None:
        doc = dict(rec, key=cell.key, i_nu=cell.i_nu, i_eta=cell.i_eta, digest=self.digest)
        _atomic_write(self.path(cell), json.dumps(_roundtrip_floats(doc), indent=1) + "\n")


def _roundtrip_floats(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _roundtrip_floats(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_roundtrip_floats(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return x


# ----------------------------------------------------------------------------------------------
# execution
# ----------------------------------------------------------------------------------------------

def _common(spec: SweepSpec) -> dict[str, Any]:
    return {"robot": spec.robot, "formulation": spec.formulation, "task": spec.task, "dt": spec.dt,
            "integrator": spec.integrator, "law_options": spec.law_options}


def _run_serial(spec: SweepSpec, todo: list[Cell], on_result: Callable[[Cell, dict[str, Any]], None]) -> None:
    common = _common(spec)
    for c in todo:
        on_result(c, run_cell(common, c.nu, c.eta))


def _run_pool(spec: SweepSpec, todo: list[Cell], workers: int,
              on_result: Callable[[Cell, dict[str, Any]], None]) -> None:
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    common = _common(spec)
    pool = ProcessPoolExecutor(max_workers=workers)
    try:
        futs = {pool.submit(run_cell, common, c.nu, c.eta): c for c in todo}
        for fut in as_completed(futs):
            try:
                rec = fut.result()
            except BrokenProcessPool as exc:
                raise SimulationError(f"a worker process of the pool died ({exc}); the finished cells are "
                                      "saved, run the same command again to resume") from exc
            on_result(futs[fut], rec)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _check_reachable(address: str, timeout: float) -> None:
    """Fail fast (within ``timeout``) if a tcp:// scheduler address does not accept connections."""
    m = re.match(r"^(?:tcp://)?(\[[^\]]+\]|[^:/\[\]]+):(\d+)/?$", address.strip())
    if not m:
        return  # another protocol (tls://, inproc://, ucx://): let dask handle it
    host = m.group(1).strip("[]")
    port = int(m.group(2))
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        raise ConfigError(f"dask scheduler {address!r} does not answer ({exc}); is it running, and is the "
                          "address host:port right?", name="scheduler", value=address) from None


def connect_dask(scheduler: str | None = None, *, local_workers: int | None = None,
                 connect_timeout: float = 5.0) -> tuple[Any, Callable[[], None]]:
    """A ``dask.distributed.Client`` (to ``scheduler``, or a new LocalCluster) and a function closing what was opened.

    Raises:
        ConfigError: dask is not installed, the address is malformed, or the scheduler does not
            answer within ``connect_timeout`` seconds.
    """
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:
        raise ConfigError("running a sweep on dask needs dask.distributed: pip install 'wdcmm-qp[dask]'",
                          name="scheduler", value=scheduler) from exc
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise ConfigError(f"scheduler must be an address like tcp://host:8786, got {scheduler!r}",
                              name="scheduler", value=scheduler)
        _check_reachable(scheduler, connect_timeout)
        try:
            client = Client(scheduler, timeout=connect_timeout)
        except ValueError as exc:
            raise ConfigError(f"bad dask scheduler address {scheduler!r}: {exc}", name="scheduler",
                              value=scheduler) from None
        except Exception as exc:  # noqa: BLE001 - OSError/TimeoutError, or garbage from a non-dask peer
            raise ConfigError(f"could not connect to the dask scheduler {scheduler!r} within {connect_timeout:g} s "
                              f"({type(exc).__name__}: {exc})", name="scheduler", value=scheduler) from None
        return client, client.close
    n = local_workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    client = Client(cluster)

    def close() -> None:
        client.close()
        cluster.close()

    return client, close


def _run_dask(spec: SweepSpec, todo: list[Cell], client: Any,
              on_result: Callable[[Cell, dict[str, Any]], None]) -> None:
    from dask.distributed import as_completed

    common = _common(spec)
    tag = uuid.uuid4().hex[:8]
    futs = {client.submit(run_cell, common, c.nu, c.eta, key=f"wdcmm-sweep-{tag}-{c.key}", pure=False): c
            for c in todo}
    pending = set(futs)
    try:
        for fut in as_completed(list(futs)):
            pending.discard(fut)
            try:
                rec = fut.result()
            except Exception as exc:  # noqa: BLE001 - a worker died / the cluster went away
                raise SimulationError(f"dask task for cell {futs[fut].key} did not return ({type(exc).__name__}: "
                                      f"{exc}); the finished cells are saved, run the same command again to "
                                      "resume") from exc
            on_result(futs[fut], rec)
    finally:
        if pending:
            try:
                client.cancel(list(pending))
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass


class _Progress:
    """tqdm bar on stderr: cells done / total, failed, time left."""

    def __init__(self, total: int, done: int, failed: int, enabled: bool) -> None:
        from tqdm import tqdm

        self.failed = failed
        self.bar = tqdm(total=total, initial=done, desc="sweep", unit="cell", file=sys.stderr,
                        disable=not enabled, dynamic_ncols=True, smoothing=0.1)
        self.bar.set_postfix(failed=failed, refresh=False)

    def update(self, ok: bool) -> None:
        if not ok:
            self.failed += 1
            self.bar.set_postfix(failed=self.failed, refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def run_sweep(
    task: str | Task = "circle",
    formulation: str | Path | Formulation = "wdcmm",
    nu: str | Sequence[float] = DEFAULT_NU,
    eta: str | Sequence[float] = DEFAULT_ETA,
    *,
    solver: str | None = None,
    out: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    dask: str | None = None,
    client: Any = None,
    overwrite: bool = False,
    retry_failed: bool = False,
    dt: float = 0.01,
    task_params: dict[str, Any] | None = None,
    robot: str | Path | Robot = "wmsdm",
    integrator: str = "rk4",
    params: dict[str, Any] | None = None,
    progress: bool = True,
    plots: bool = True,
    connect_timeout: float = 5.0,
    log: Callable[[str], None] | None = None,
) -> SweepTable:
    """Run (or resume) a nu x eta sweep; see the module docstring.

    Args:
        task: ``"circle"``, ``"v"`` or a :class:`~wdcmm_qp.tasks.Task`.
        formulation: shipped name, TOML path or :class:`~wdcmm_qp.formulation.Formulation`.
        nu, eta: grids (:func:`parse_values` text or a sequence of numbers).
        solver: QP solver, passed as ``law_options={"solver": solver}`` (QP formulations only).
        out: output directory (cells, manifest, table, heatmaps, summary); ``None``: nothing is
            written and nothing can be resumed.
        workers: local pool size (default ``os.cpu_count()``; 1 runs in this process), or the
            LocalCluster's worker count with ``dask="local"``.
        scheduler: address of a running dask scheduler (``tcp://host:8786``).
        dask: ``"local"`` to start a dask LocalCluster on this machine.
        client: an existing ``dask.distributed.Client`` to use (not closed afterwards).
        overwrite: replace a different sweep found in ``out``.
        retry_failed: recompute failed cells found in ``out`` (by default they are kept).
        dt: time step [s]. task_params: overrides of the task's parameters (``{"duration": 3}``).
        robot: shipped robot name, TOML/URDF path or :class:`~wdcmm_qp.robot.Robot`.
        integrator: ``rk4`` or a scipy method. params: fixed formulation overrides (``lambda_p``, ``Lambda``).
        progress: show the progress bar (stderr). plots: write the heatmaps.
        connect_timeout: seconds to wait for a dask scheduler before giving up.
        log: where one-line status messages go (default: stderr if ``progress``, else nowhere).

    Returns:
        The :class:`SweepTable` (also written to ``out``).

    Raises:
        ConfigError: bad input (before any cell runs), a foreign sweep in ``out``, or a
            scheduler that does not answer.
        OutputError: ``out`` cannot be written.
        SimulationError: the executor broke down (a worker process died); finished cells are kept.
    """
    if log is None:
        def log(msg: str) -> None:
            if progress:
                print(msg, file=sys.stderr)
    n_set = sum(x is not None for x in (scheduler, dask, client))
    if n_set > 1:
        raise ConfigError("give at most one of scheduler, dask and client", name="scheduler", value=scheduler)
    if dask is not None and dask != "local":
        raise ConfigError(f"dask must be 'local' (or give a scheduler address), got {dask!r}", name="dask",
                          value=dask)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}", name="workers", value=workers)
    if isinstance(connect_timeout, bool) or not isinstance(connect_timeout, (int, float)) \
            or not math.isfinite(connect_timeout) or connect_timeout <= 0:
        raise ConfigError(f"connect_timeout must be a positive number of seconds, got {connect_timeout!r}",
                          name="connect_timeout", value=connect_timeout)
    spec = make_spec(task, formulation, nu, eta, solver=solver, dt=dt, task_params=task_params, robot=robot,
                     integrator=integrator, params=params)
    if scheduler is not None:  # fail fast, before anything is written
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise ConfigError(f"scheduler must be an address like tcp://host:8786, got {scheduler!r}",
                              name="scheduler", value=scheduler)
        _check_reachable(scheduler, connect_timeout)
    store = SweepStore(out, spec, overwrite=overwrite) if out is not None else None
    records: dict[str, dict[str, Any]] = store.load(retry_failed=retry_failed) if store else {}
    cells = spec.cells
    todo = [c for c in cells if c.key not in records]
    n_failed0 = sum(1 for r in records.values() if r.get("status") != "ok")

    close: Callable[[], None] | None = None
    use_dask = client is not None or scheduler is not None or dask is not None
    if todo and use_dask and client is None:
        client, close = connect_dask(scheduler, local_workers=workers, connect_timeout=connect_timeout)
    n_workers = workers or os.cpu_count() or 1
    where = (f"dask scheduler {scheduler}" if scheduler else "a dask LocalCluster" if dask else
             "a dask client" if use_dask else "this process" if n_workers == 1 or len(todo) == 1 else
             f"a local pool of {min(n_workers, len(todo))} processes")
    resumed = f", {len(records)} already done in {out}" if records else ""
    log(f"sweep: {len(cells)} cells ({len(spec.nu)} nu x {len(spec.eta)} eta) on the {spec.task.name} task"
        f"{resumed}; " + (f"computing {len(todo)} on {where}" if todo else "nothing left to compute"))

    bar = _Progress(len(cells), len(records), n_failed0, progress)
    t0 = time.perf_counter()

    def on_result(c: Cell, rec: dict[str, Any]) -> None:
        if store is not None:
            store.write(c, rec)
        records[c.key] = rec
        bar.update(rec.get("status") == "ok")

    try:
        if not todo:
            pass
        elif use_dask:
            _run_dask(spec, todo, client, on_result)
        elif n_workers == 1 or len(todo) == 1:
            _run_serial(spec, todo, on_result)
        else:
            _run_pool(spec, todo, min(n_workers, len(todo)), on_result)
    finally:
        bar.close()
        if close is not None:
            close()
    elapsed = time.perf_counter() - t0
    table = SweepTable.from_records(spec, records)
    if store is not None:
        out_p = Path(out)  # type: ignore[arg-type]
        table.to_csv(out_p / "table.csv")
        table.to_json(out_p / "table.json")
        if plots:
            plot_heatmaps(table, out_p)
        _atomic_write(out_p / "summary.md", summarize(table, spec, elapsed_s=elapsed, computed=len(todo),
                                                      workers=where))
    n_bad = len(table.failed)
    log(f"sweep: done, {len(table)} cells, {n_bad} failed" + (f"; wrote {out}" if out is not None else ""))
    return table


# ----------------------------------------------------------------------------------------------
# heatmaps
# ----------------------------------------------------------------------------------------------

def _edges(v: np.ndarray, log: bool) -> np.ndarray:
    x = np.log10(v) if log else np.asarray(v, dtype=float)
    if len(x) == 1:
        half = 0.5 if log else (0.5 * abs(x[0]) if x[0] != 0 else 0.5)
        e = np.array([x[0] - half, x[0] + half])
    else:
        mid = (x[1:] + x[:-1]) / 2
        e = np.r_[x[0] - (mid[0] - x[0]), mid, x[-1] + (x[-1] - mid[-1])]
    return 10.0 ** e if log else e


def _norm(a: np.ndarray):  # type: ignore[no-untyped-def]
    from matplotlib.colors import LogNorm, Normalize

    fin = a[np.isfinite(a)]
    if fin.size and np.all(fin > 0) and fin.max() / fin.min() > 10:
        return LogNorm(vmin=fin.min(), vmax=fin.max()), True
    if fin.size == 0:
        return Normalize(0, 1), False
    lo, hi = float(fin.min()), float(fin.max())
    if lo == hi:
        lo, hi = lo - 0.5 * (abs(lo) or 1), hi + 0.5 * (abs(hi) or 1)
    return Normalize(lo, hi), False


def plot_heatmaps(table: SweepTable, out: str | Path,
                  metrics: Sequence[tuple[str, str, bool]] = HEATMAPS) -> list[Path]:
    """One PNG per metric: nu (rows) x eta (log axis; eta = 0 as its own column at the left).

    Failed cells are grey with an x. Colour scale is logarithmic when the values are positive and
    span more than a decade.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out = Path(out)
    paths = []
    spec = table.spec or {}
    title_ctx = f"{spec.get('task', {}).get('name', '')} task, {spec.get('formulation', {}).get('name', '')}"
    for metric, label, higher_better in metrics:
        if metric not in table.columns:
            continue
        nus, etas, a = table.grid(metric)
        if not np.isfinite(a).any() and not table.failed:
            continue
        failed = np.zeros_like(a, dtype=bool)
        iu = {v: i for i, v in enumerate(nus)}
        ie = {v: j for j, v in enumerate(etas)}
        for r in table.failed:
            failed[iu[r["nu"]], ie[r["eta"]]] = True
        norm, logc = _norm(a)
        cmap = plt.get_cmap("viridis" if higher_better else "viridis_r").with_extremes(bad="0.8")
        zero = bool(len(etas) and etas[0] == 0.0)
        pos = etas[1:] if zero else etas
        ylog = bool(len(nus) > 2 and nus[0] > 0 and nus[-1] / nus[0] > 100)
        y_edges = _edges(nus, ylog)
        widths = ([1] if zero else []) + ([max(3, len(pos))] if len(pos) else [])
        fig = plt.figure(figsize=(2.2 + 0.55 * len(etas) + 1.2, 1.6 + 0.38 * len(nus)))
        gs = fig.add_gridspec(1, len(widths) + 1, width_ratios=[*widths, 0.25], wspace=0.08)
        axes = [fig.add_subplot(gs[0, k]) for k in range(len(widths))]
        cax = fig.add_subplot(gs[0, -1])
        mesh = None
        annotate = a.size <= 225
        fs = 6 if a.size > 64 else 7

        def cell_text(ax, x, y, v, f, cmap=cmap, norm=norm, annotate=annotate, fs=fs):  # type: ignore[no-untyped-def]
            if f:
                ax.text(x, y, "x", ha="center", va="center", fontsize=fs + 1, color="k")
            elif annotate and np.isfinite(v):
                rgba = cmap(norm(v))
                lum = 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2]
                ax.text(x, y, f"{v:.2g}", ha="center", va="center", fontsize=fs,
                        color="w" if lum < 0.5 else "k")

        ym = (np.sqrt(y_edges[1:] * y_edges[:-1]) if ylog else (y_edges[1:] + y_edges[:-1]) / 2)
        k = 0
        if zero:
            ax = axes[k]
            k += 1
            mesh = ax.pcolormesh([-0.5, 0.5], y_edges, np.ma.masked_invalid(a[:, :1]), cmap=cmap, norm=norm)
            ax.set_xticks([0.0], ["0"])
            ax.set_xlim(-0.5, 0.5)
            for i in range(len(nus)):
                cell_text(ax, 0.0, ym[i], a[i, 0], failed[i, 0])
            ax.set_ylabel("nu")
            if ylog:
                ax.set_yscale("log")
        if len(pos):
            ax = axes[k]
            sub = a[:, 1:] if zero else a
            fsub = failed[:, 1:] if zero else failed
            x_edges = _edges(pos, True)
            mesh = ax.pcolormesh(x_edges, y_edges, np.ma.masked_invalid(sub), cmap=cmap, norm=norm)
            ax.set_xscale("log")
            xm = np.sqrt(x_edges[1:] * x_edges[:-1])
            for i in range(len(nus)):
                for j in range(len(pos)):
                    cell_text(ax, xm[j], ym[i], sub[i, j], fsub[i, j])
            if ylog:
                ax.set_yscale("log")
            if zero:
                ax.tick_params(labelleft=False)
            else:
                ax.set_ylabel("nu")
        for ax in axes:
            ax.set_ylim(y_edges[0], y_edges[-1])
            if len(nus) <= 16:
                ax.set_yticks(nus, [f"{v:g}" for v in nus])
                ax.minorticks_off()
        if len(pos):
            ax = axes[-1]
            ax.set_xticks(pos, [f"{v:.2g}" for v in pos], rotation=60 if len(pos) > 4 else 0, fontsize=8)
            ax.minorticks_off()
            ax.set_xlim(x_edges[0], x_edges[-1])
            ax.set_xlabel("eta (log axis)")
        if zero:
            axes[0].set_xlabel("eta = 0" if len(pos) else "eta")
        direction = "higher is better" if higher_better else "lower is better"
        fig.suptitle(f"{label}\n{title_ctx}; {direction}" + ("; x = failed cell" if failed.any() else ""),
                     fontsize=9, y=1.02)
        if mesh is not None:
            cb = fig.colorbar(mesh, cax=cax)
            cb.set_label(("log scale" if logc else "linear scale"), fontsize=8)
        p = out / f"heatmap_{metric}.png"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(p)
    return paths


# ----------------------------------------------------------------------------------------------
# summary
# ----------------------------------------------------------------------------------------------

def _g(x: Any) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return f"{float(x):.3g}"


def _ratio(a: Any, b: Any) -> float | None:
    if not isinstance(a, (int, float)) or not isinstance(b, (int, float)) or isinstance(a, bool):
        return None
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return None
    return float(a) / float(b)


def _rank_corr(x: np.ndarray, y: np.ndarray) -> float | None:
    """Spearman rank correlation of finite pairs (None with fewer than 3 pairs or a constant side)."""
    m = np.isfinite(x) & np.isfinite(y)
    if m.sum() < 3:
        return None
    rx = np.argsort(np.argsort(x[m])).astype(float)
    ry = np.argsort(np.argsort(y[m])).astype(float)
    if rx.std() == 0 or ry.std() == 0:
        return None
    return float(np.corrcoef(rx, ry)[0, 1])


def _median(vals: Iterable[float | None]) -> float | None:
    v = [x for x in vals if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else None


def _trend_word(rho: float | None, span: float | None = None) -> str:
    if span is not None and span < 1.05:
        return "flat (within 5 %)"
    if rho is None:
        return "no clear trend"
    if rho > 0.8:
        return "rises"
    if rho < -0.8:
        return "falls"
    if abs(rho) < 0.3:
        return "shows no monotone trend"
    return "rises, not monotonically" if rho > 0 else "falls, not monotonically"


def _pick(values: Sequence[float], target: float) -> float:
    return min(values, key=lambda v: abs(v - target))


def _limit_check(spec: SweepSpec, etas: Sequence[float]) -> list[str]:
    """Evaluate eq. (4)'s first term at the task's initial state: eta -> 0+ vs eta = 0 vs the Lambda-weighted limit."""
    from .kinematics import Kinematics
    from .laws import wdcmm_velocity

    try:
        kin = Kinematics(spec.robot)
        ks = kin.evaluate(spec.task.initial_p(spec.robot.n_arm))
        J = ks.J
        Lam = spec.formulation.Lambda_diag(spec.robot.n_q)
        rp = np.ones(3) / math.sqrt(3.0)  # a unit commanded velocity [m/s], with a vertical part
        Jp = np.linalg.pinv(J)
        q_mn = Jp @ rp
        # Lambda-weighted limit: minimise ||Lambda qdot|| over J qdot = r', ties broken by min ||qdot||.
        _, s, Vt = np.linalg.svd(J)
        rank = int((s > s.max() * 1e-12).sum())
        N = Vt[rank:].T
        z = -np.linalg.pinv(np.diag(Lam) @ N) @ (Lam * q_mn)
        q_lam = q_mn + N @ z
        zero = np.zeros_like(ks.xi)
        lines = [f"At the task's initial configuration, for a unit commanded velocity r' = [1, 1, 1]/sqrt(3) m/s "
                 f"(the first term of eq. (4) only, nu = 0): ||J^+ r' - qdot_Lambda|| = "
                 f"{_g(np.linalg.norm(q_mn - q_lam))} rad/s, where qdot_Lambda minimises ||Lambda qdot|| "
                 "(the arm's speed) subject to J qdot = r'. The eta > 0 solution approaches qdot_Lambda, "
                 "not J^+ r':", ""]
        lines.append("| eta | \\|\\|qdot(eta) - qdot_Lambda\\|\\| | \\|\\|qdot(eta) - J^+ r'\\|\\| | arm speed "
                     "\\|\\|theta-dot\\|\\| |")
        lines.append("| --- | --- | --- | --- |")
        for e in [0.0, *sorted(set(etas) - {0.0})[:4], 1e-8]:
            q = wdcmm_velocity(J, zero, rp, nu=0.0, eta=e, Lambda=Lam)
            lines.append(f"| {_g(e)} | {_g(np.linalg.norm(q - q_lam))} | {_g(np.linalg.norm(q - q_mn))} | "
                         f"{_g(np.linalg.norm(q[2:]))} |")
        lines.append(f"| limit qdot_Lambda | 0 | {_g(np.linalg.norm(q_mn - q_lam))} | "
                     f"{_g(np.linalg.norm(q_lam[2:]))} |")
        return lines
    except Exception as exc:  # noqa: BLE001 - an illustration; never fail the summary for it
        return [f"(the limit check at the initial configuration could not be computed: {exc})"]


def summarize(table: SweepTable, spec: SweepSpec, *, elapsed_s: float | None = None, computed: int | None = None,
              workers: str | None = None) -> str:
    """``summary.md``: the grid, the eta = 0 discontinuity, how much eta and nu matter, best cells, failures.

    Every number is computed from ``table`` (plus one kinematic evaluation at the initial state).
    """
    L: list[str] = []
    nus, etas = table.nu_values, table.eta_values
    n_ok, n_fail = len(table.ok), len(table.failed)
    f = spec.formulation
    L += [f"# Sweep summary: {spec.task.name} task, formulation {f.name!r} (law {f.law!r})", ""]
    L += [f"- grid: {len(nus)} nu x {len(etas)} eta = {len(table)} cells; {n_ok} ok, {n_fail} failed",
          f"- nu: {format_grid(nus)}", f"- eta: {format_grid(etas)}",
          f"- task: duration {_g(spec.task.duration)} s; dt = {_g(spec.dt)} s ({spec.integrator}); lambda_p = "
          f"{_g(f.lambda_p)} 1/s; Lambda = {f.Lambda!r}; solver: {spec.solver or 'closed form'}"]
    wt = [float(r["wall_time_s"]) for r in table.rows if isinstance(r.get("wall_time_s"), (int, float))]
    if wt:
        L.append(f"- cost: {_g(float(np.mean(wt)))} s per cell on average (one core), "
                 f"{_g(float(np.sum(wt)))} core-s in all"
                 + (f"; this invocation computed {computed} cells in {_g(elapsed_s)} s on {workers}"
                    if elapsed_s is not None and computed else ""))
    for n in spec.notes:
        L.append(f"- note: {n}")
    L.append("")
    if not n_ok:
        L += ["No cell finished; nothing to compare.", ""]
        L += _failed_section(table)
        return "\n".join(L) + "\n"

    E = {m: table.grid(m)[2] for m, _, _ in HEATMAPS if m in table.columns}
    E["max_position_error_m"] = table.grid("max_position_error_m")[2]
    nu_arr = np.array(nus)
    eta_arr = np.array(etas)
    has_zero = bool(etas and etas[0] == 0.0)
    pos_idx = [j for j, e in enumerate(etas) if e > 0]
    ref_nu = _pick(nus, 6.0)
    iref = nus.index(ref_nu)
    keys = [("max_position_error_m", "max position error [m]"),
            ("max_abs_theta_dot_rad_s", "max \\|theta-dot\\| [rad/s]"),
            ("saltus_theta_rad_s2", "saltus of theta-dot [rad/s^2]"),
            ("min_w_arm", "min w_arm"), ("final_w", "final w")]
    keys = [(k, lab) for k, lab in keys if k in E]

    L += _tradeoffs(spec, E, nus, etas, ref_nu, pos_idx, has_zero)

    # -- the eta = 0 discontinuity ------------------------------------------------------------
    L += ["## The discontinuity at eta = 0", ""]
    if has_zero and pos_idx:
        j0, j1 = 0, pos_idx[0]
        e1 = etas[j1]
        L += ["Eq. (4) is discontinuous at eta = 0: for eta -> 0+ its first term [J; eta Lambda]^+ [r'; 0] tends "
              "to a Lambda-weighted pseudoinverse (among the exact solutions of J qdot = r', the one with the "
              "least arm speed ||Lambda qdot||: the platform takes the task motion first), while at eta = 0 it "
              "is J^+ r' (least total speed). So the smallest positive eta is not close to eta = 0.", ""]
        L += [f"Per nu, eta = 0 against the smallest positive eta = {_g(e1)}"
              + (f" and the next, eta = {_g(etas[pos_idx[1]])}" if len(pos_idx) > 1 else "") + ":", ""]
        cols = [("max_abs_theta_dot_rad_s", "max \\|theta-dot\\|"), ("saltus_theta_rad_s2", "saltus theta"),
                ("min_w_arm", "min w_arm"), ("final_w", "final w"), ("max_position_error_m", "max pos. error")]
        cols = [c for c in cols if c[0] in E]
        hdr = "| nu | " + " | ".join(f"{lab} at 0 | at {_g(e1)}" for _, lab in cols) + " |"
        L += [hdr, "| " + " | ".join(["---"] * (1 + 2 * len(cols))) + " |"]
        for i, nv in enumerate(nus):
            L.append(f"| {_g(nv)} | " + " | ".join(f"{_g(E[k][i, j0])} | {_g(E[k][i, j1])}" for k, _ in cols) + " |")
        L.append("")
        jump: dict[str, float | None] = {}
        step: dict[str, float | None] = {}
        for k, _ in keys:
            a = E[k]
            jump[k] = _median(_ratio(a[i, j0], a[i, j1]) for i in range(len(nus)))
            if len(pos_idx) > 1:
                step[k] = _median(_ratio(a[i, pos_idx[1]], a[i, j1]) for i in range(len(nus)))
        L.append("Median over nu of the ratio (value at eta = 0) / (value at the smallest positive eta)"
                 + (", next to the same ratio between the two smallest positive etas "
                    f"({_g(etas[pos_idx[1]])} / {_g(e1)})" if len(pos_idx) > 1 else "") + ":")
        L.append("")
        for k, lab in keys:
            s = f"- {lab}: {_g(jump[k])}"
            if k in step:
                s += f" (between the two smallest positive etas: {_g(step[k])})"
            L.append(s)
        L.append("")
        nu0 = [i for i, nv in enumerate(nus) if nv == 0.0]
        if nu0:
            i = nu0[0]
            L.append(f"(At nu = 0 there is no null-space term: eta = 0 is the MVN scheme J^+ r'. Its min w_arm "
                     f"is {_g(E['min_w_arm'][i, 0]) if 'min_w_arm' in E else 'n/a'} against "
                     f"{_g(E['min_w_arm'][i, j1]) if 'min_w_arm' in E else 'n/a'} at eta = {_g(e1)}.)")
            L.append("")
        L += _limit_check(spec, etas)
        L.append("")
    else:
        L += ["The grid has no eta = 0 column (or no positive eta), so the discontinuity at eta = 0 is not "
              "covered; add 0 to the eta grid.", ""]

    # -- how much eta matters beyond that -----------------------------------------------------
    L += ["## How much eta matters beyond the jump (eta > 0)", ""]
    if len(pos_idx) >= 2:
        ep = eta_arr[pos_idx]
        L.append(f"Over eta = {_g(ep[0])} .. {_g(ep[-1])} ({len(ep)} values), per metric: the median over nu "
                 "of max/min across eta, the median rank correlation with eta, and the values at "
                 f"nu = {_g(ref_nu)}:")
        L.append("")
        L += ["| metric | max/min over eta > 0 | trend with eta (rank corr.) | at nu = "
              f"{_g(ref_nu)}: eta = {_g(ep[0])} | eta = {_g(ep[-1])} |", "| --- | --- | --- | --- | --- |"]
        flat_upto: dict[str, float | None] = {}
        for k, lab in keys:
            sub = E[k][:, pos_idx]
            spans = []
            rhos = []
            for i in range(len(nus)):
                row = sub[i]
                fin = row[np.isfinite(row)]
                if fin.size >= 2 and np.all(fin > 0):
                    spans.append(float(fin.max() / fin.min()))
                rhos.append(_rank_corr(np.log10(ep), row))
            rho = _median(rhos)
            L.append(f"| {lab} | {_g(_median(spans))} | {_trend_word(rho, _median(spans))} ({_g(rho)}) | "
                     f"{_g(sub[iref, 0])} | "
                     f"{_g(sub[iref, -1])} |")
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
        L.append(f"At nu = {_g(ref_nu)}, starting from eta = {_g(ep[0])}, each metric stays within 10 % of its "
                 "value there up to eta =")
        L.append("")
        for k, lab in keys:
            L.append(f"- {lab}: {_g(flat_upto[k])}")
        L.append("")
        L.append("(The paper: a large eta moves the platform more but increases the positioning error; eta is "
                 "chosen experimentally for a balance.)")
        L.append("")
    else:
        L += ["Fewer than two positive eta values: no trend over eta > 0 can be shown.", ""]

    # -- nu ------------------------------------------------------------------------------------
    L += ["## How much nu matters", ""]
    if len(nus) >= 3:
        cols_e = [etas.index(e) for e in ([0.0] if has_zero else []) + ([_pick(etas[1:] if has_zero else etas, 0.01)]
                  if pos_idx else [])]
        cols_e = sorted(set(cols_e))
        L += ["| metric | " + " | ".join(f"trend with nu at eta = {_g(etas[j])} | range" for j in cols_e) + " |",
              "| " + " | ".join(["---"] * (1 + 2 * len(cols_e))) + " |"]
        for k, lab in keys:
            parts = []
            for j in cols_e:
                col = E[k][:, j]
                rho = _rank_corr(nu_arr, col)
                fin = col[np.isfinite(col)]
                rng = f"{_g(fin.min())} .. {_g(fin.max())}" if fin.size else "n/a"
                span = float(fin.max() / fin.min()) if fin.size and np.all(fin > 0) else None
                parts.append(f"{_trend_word(rho, span)} ({_g(rho)}) | {rng}")
            L.append(f"| {lab} | " + " | ".join(parts) + " |")
        L.append("")
        L.append("(The paper's dilemma: too small a nu is near the MVN scheme, which does not avoid "
                 "singularities; too large a nu magnifies the gradient and the joint velocities.)")
        L.append("")
    else:
        L += ["Fewer than three nu values: no trend over nu.", ""]

    # -- notable cells --------------------------------------------------------------------------
    L += ["## Notable cells", ""]

    def best(metric: str, higher: bool) -> str:
        rows = [r for r in table.ok if isinstance(r.get(metric), (int, float))]
        if not rows:
            return "n/a"
        r = max(rows, key=lambda r: r[metric]) if higher else min(rows, key=lambda r: r[metric])
        return f"nu = {_g(r['nu'])}, eta = {_g(r['eta'])}: {_g(r[metric])}"

    for k, lab in keys:
        higher = k in ("min_w_arm", "final_w")
        L.append(f"- {'largest' if higher else 'smallest'} {lab}: {best(k, higher)}")
    for nv, ev, name in ((6.0, 0.0, "Scheme 1 (nu = 6, eta = 0)"), (6.0, 0.01, "Scheme 2 (nu = 6, eta = 0.01)")):
        r = next((r for r in table.rows if r["nu"] == nv and r["eta"] == ev), None)
        if r is not None:
            if r["status"] == "ok":
                L.append(f"- paper's {name}: " + ", ".join(f"{lab} {_g(r.get(k))}" for k, lab in keys))
            else:
                L.append(f"- paper's {name}: failed ({r['error']})")
    crit = None
    if spec.task.name == "circle":
        crit = ("the paper's circle claims for Scheme 2 (max \\|theta-dot\\| < 0.2 rad/s and max position error "
                "< 2.5e-6 m)", lambda r: r["max_abs_theta_dot_rad_s"] < 0.2 and r["max_position_error_m"] < 2.5e-6)
    elif spec.task.name == "v":
        crit = ("the paper's V-path claims (max position error < 2.5e-5 m, w and w_arm rise)",
                lambda r: r["max_position_error_m"] < 2.5e-5 and bool(r.get("w_rises")) and bool(r.get("w_arm_rises")))
    if crit is not None:
        try:
            meet = [r for r in table.ok if crit[1](r)]
        except (KeyError, TypeError):
            meet = []
        L.append(f"- cells meeting {crit[0]}: {len(meet)} of {n_ok}"
                 + (f"; eta range {_g(min(r['eta'] for r in meet))} .. {_g(max(r['eta'] for r in meet))}, "
                    f"nu range {_g(min(r['nu'] for r in meet))} .. {_g(max(r['nu'] for r in meet))}" if meet else ""))
    L.append("")
    L += _failed_section(table)
    L += ["Heatmaps: `heatmap_<metric>.png` (eta = 0 is its own column at the left; eta > 0 on a log axis). "
          "Table: `table.csv`, `table.json`.", ""]
    return "\n".join(L)


def _factor(f: float | None) -> str:
    return "n/a" if f is None else f"{f:.3f}" if f < 10 else _g(f)


def _fold(f: float | None) -> str:
    """'rises 12-fold' / 'falls 3.4-fold' / 'is unchanged' for a ratio new/old."""
    if f is None or not math.isfinite(f) or f <= 0:
        return "changes by an undefined factor"
    if abs(f - 1) < 0.05:
        return "is unchanged, within 5 %"
    return f"rises {_g(f)}-fold" if f > 1 else f"falls {_g(1 / f)}-fold"


def _tradeoffs(spec: SweepSpec, E: dict[str, np.ndarray], nus: list[float], etas: list[float], ref_nu: float,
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
        parts = [f"{lab} {_fold(_median(_ratio(E[k][i, j1], E[k][i, 0]) for i in range(n)))}" for k, lab in motion]
        if err is not None:
            parts.append(f"the max position error {_fold(_median(_ratio(err[i, j1], err[i, 0]) for i in range(n)))}")
        L.append(f"- **eta = 0 against eta > 0 (the discontinuity).** Switching the damping on at all is the big "
                 f"step: from eta = 0 to eta = {_g(etas[j1])}, " + ", ".join(parts)
                 + f" (medians over the {n} nu values).")
    if len(pos_idx) >= 2:
        ep = np.array([etas[j] for j in pos_idx])
        spans = {}
        for k, _ in motion:
            sub = E[k][:, pos_idx]
            vals = []
            for i in range(n):
                fin = sub[i][np.isfinite(sub[i])]
                if fin.size >= 2 and np.all(fin > 0):
                    vals.append(float(fin.max() / fin.min()))
            spans[k] = _median(vals)
        worst = max((v for v in spans.values() if v is not None), default=None)
        head = ("eta matters little for the motion" if worst is not None and worst < 1.5 else
                "eta still shapes the motion")
        s = (f"- **Beyond the jump (eta = {_g(ep[0])} .. {_g(ep[-1])}), {head}:** "
             + ", ".join(f"{lab} varies by a factor {_factor(spans[k])}" for k, lab in motion)
             + " across eta (median over nu)")
        if err is not None:
            e_row = err[iref, pos_idx]
            fin = np.isfinite(e_row) & (e_row > 0)
            s += (f"; but it costs accuracy: at nu = {_g(ref_nu)} the max position error grows from "
                  f"{_g(e_row[0])} m to {_g(e_row[-1])} m")
            floor = np.nanmin(np.where(fin, e_row, np.nan)) if fin.any() else None
            if floor is not None:
                above = fin & (e_row >= 10 * floor)
                if above.sum() >= 2:
                    slope = np.polyfit(np.log10(ep[above]), np.log10(e_row[above]), 1)[0]
                    s += f", about as eta^{slope:.2g} for eta >= {_g(ep[above][0])}"
            bound = {"circle": 2.5e-6, "v": 2.5e-5}.get(spec.task.name)
            if bound is not None:
                ok_all = [float(e) for jj, e in zip(pos_idx, ep, strict=True)
                          if np.all(np.isfinite(err[:, jj])) and np.all(err[:, jj] < bound)]
                s += (f"; eta <= {_g(max(ok_all))} keeps it under the paper's {_g(bound)} m for every nu"
                      if ok_all else f"; no positive eta keeps it under the paper's {_g(bound)} m for every nu")
        L.append(s + ".")
    if n >= 3:
        cols = ([0] if has_zero else []) + ([etas.index(_pick([etas[j] for j in pos_idx], 0.01))] if pos_idx else [])
        for j in cols:
            parts = []
            for k, lab in [*motion, ("max_position_error_m", "max position error")]:
                if k not in E:
                    continue
                a, b = E[k][0, j], E[k][-1, j]
                parts.append(f"{lab} {_g(a)} -> {_g(b)} ({_fold(_ratio(b, a))})")
            L.append(f"- **nu at eta = {_g(etas[j])}:** from nu = {_g(nus[0])} to nu = {_g(nus[-1])}: "
                     + "; ".join(parts) + ".")
    if len(L) == 2:
        L.append("- The grid is too small to show a trade-off (need eta = 0 and two positive etas, or three nu).")
    L.append("")
    return L


def _failed_section(table: SweepTable) -> list[str]:
    if not table.failed:
        return ["## Failed cells", "", "None.", ""]
    L = ["## Failed cells", ""]
    for r in table.failed:
        err = (r.get("error") or "").replace("\n", " ")
        if len(err) > 200:
            err = err[:200] + "..."
        L.append(f"- nu = {_g(r['nu'])}, eta = {_g(r['eta'])}: {r.get('error_type')}: {err}")
    L.append("")
    return L
