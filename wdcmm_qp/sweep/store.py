"""The files of one sweep in its output directory: the manifest and one file per finished cell.

Every file is written atomically (:func:`wdcmm_qp.infra.files.write_json`), so a sweep killed at
any moment leaves only whole files behind, and a restart recomputes just the missing cells.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from ..errors import ConfigError, OutputError
from ..infra.files import write_json
from .grid import format_grid
from .spec import Cell, SweepSpec

MANIFEST = "sweep.json"
CELLS = "cells"
OUTPUT_FILES = ("table.csv", "table.json", "summary.md")


class SweepStore:
    """The files of one sweep in ``out``: ``sweep.json`` (manifest) and ``cells/<key>.json``."""

    def __init__(self, out: str | Path, spec: SweepSpec, *, overwrite: bool = False) -> None:
        from .. import __version__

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
            write_json(manifest, doc)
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
        write_json(self.path(cell), doc)
