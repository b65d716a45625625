"""Parameter sweeps over the null-space gain nu and the damping coefficient eta (paper eq. (4)).

Every cell of the nu x eta grid is one full simulation of the sweep's run configuration
(:class:`~wdcmm_qp.config.RunConfig`, built once by :func:`~wdcmm_qp.config.make_run_config`) at
that cell's parameters, ``config.with_params(nu=nu, eta=eta)``, and its
:attr:`~wdcmm_qp.result.SimulationResult.metrics` become one row of a :class:`SweepTable`.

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

Modules, in the order a sweep uses them: :mod:`.grid` (grid syntax), :mod:`.spec` (what defines
a sweep, validation), :mod:`.store` (manifest and cell files), :mod:`.executors` (in-process,
process pool, dask; progress bar), :mod:`.worker` (one cell), :mod:`.table` (:class:`SweepTable`),
:mod:`.heatmaps`, :mod:`.summary` (with :mod:`.stats`, :mod:`.tradeoffs`, :mod:`.limit_check`),
and :mod:`.run` (:func:`run_sweep`, tying them together).

May import the library core and :mod:`wdcmm_qp.infra`; nothing in the core imports this package.
"""

from __future__ import annotations

from .executors import connect_dask
from .grid import DEFAULT_ETA, DEFAULT_NU, format_grid, parse_values
from .heatmaps import HEATMAPS, plot_heatmaps
from .run import run_sweep
from .spec import Cell, SweepSpec, make_spec
from .store import SweepStore
from .summary import summarize
from .table import PARAM_COLUMNS, TIMING_COLUMNS, SweepTable, is_timing_column
from .worker import run_cell

__all__ = [
    "DEFAULT_ETA", "DEFAULT_NU", "HEATMAPS", "PARAM_COLUMNS", "TIMING_COLUMNS", "Cell", "SweepSpec", "SweepStore",
    "SweepTable", "connect_dask", "format_grid", "is_timing_column", "make_spec", "parse_values", "plot_heatmaps",
    "run_cell", "run_sweep", "summarize",
]
