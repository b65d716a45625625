"""The files of one sweep in its output directory: the manifest and one file per finished cell.

Every file is written atomically (:func:`wdcmm_qp.infra.files.write_json`), so a sweep killed at
any moment leaves only whole files behind, and a restart recomputes just the missing cells. Each
cell file carries a checksum of its content: a cell file that is not a record of this sweep (of
any shape, edited, emptied) is recomputed, with a warning.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from ..errors import ConfigError, OutputError
from ..infra.files import json_text, out_subdir, remove_temporaries, to_jsonable, write_json
from ..infra.manifest import check_target, remove_listed
from .grid import format_grid
from .heatmaps import HEATMAPS

MANIFEST = "sweep.json"
CELLS = "cells"
OUTPUT_FILES = ("table.csv", "table.json", "summary.md")


class StoreSpec(Protocol):
    """What a store needs of its spec: the cells (each with a ``key``), the identity and its digest."""

    @property
    def cells(self) -> list[Any]: ...

    def identity(self) -> dict[str, Any]: ...

    def digest(self) -> str: ...


class SweepStore:
    """The files of one sweep in ``out``: ``sweep.json`` (manifest) and ``cells/<key>.json``.

    Other resumable grids of runs (the trajectory suite) subclass it and set the class attributes
    and the hooks :meth:`header`, :meth:`cell_fields` and :meth:`output_names`.
    """

    KIND = "wdcmm-qp sweep"
    MANIFEST = MANIFEST
    OUTPUT_FILES: tuple[str, ...] = OUTPUT_FILES
    LABEL = "sweep"

    def header(self) -> dict[str, Any]:
        """Manifest entries besides the identity (the grids)."""
        return {"grids": {"nu": format_grid(self.spec.nu), "eta": format_grid(self.spec.eta)}}

    def cell_fields(self, cell: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        """(fields a cell's record must hold to be that cell's, index fields added on writing)."""
        return {"nu": cell.nu, "eta": cell.eta}, {"i_nu": cell.i_nu, "i_eta": cell.i_eta}

    def output_names(self) -> list[str]:
        """The output files in ``out`` besides the manifest and the cells (checked and cleared)."""
        return [*self.OUTPUT_FILES, *(f"heatmap_{m}.png" for m, _, _ in HEATMAPS)]

    def owns(self, name: str) -> bool:
        """Whether ``--overwrite`` may delete the listed file ``name`` of ``out``."""
        return name in (self.MANIFEST, *self.OUTPUT_FILES) or (name.startswith("heatmap_") and name.endswith(".png"))

    def __init__(self, out: str | Path, spec: StoreSpec, *, overwrite: bool = False,
                 log: Callable[[str], None] | None = None) -> None:
        from ..version import __version__

        self.log = log or (lambda _msg: None)
        self.out = Path(out)
        self.cells_dir = self.out / CELLS
        self.spec: Any = spec
        self.digest = spec.digest()
        ident = spec.identity()
        manifest = self.out / self.MANIFEST
        if self.cells_dir.is_symlink() or (self.cells_dir.exists() and not self.cells_dir.is_dir()):
            raise OutputError(f"{str(self.cells_dir)!r} is a symbolic link or not a folder; outputs are never "
                              "written through a link: remove it, or choose another --out")
        if manifest.exists():
            try:
                old = json.loads(manifest.read_text())
                old_ident = old["spec"]
            except (OSError, ValueError, KeyError, TypeError) as exc:
                if not overwrite:
                    raise ConfigError(f"{str(manifest)!r} is not a {self.LABEL} manifest ({exc}); use --overwrite "
                                      "or another --out", name="out", value=str(self.out)) from exc
                old_ident = None
            if old_ident != ident and not overwrite:
                diff = sorted(k for k in set(ident) | set(old_ident or {})
                              if (old_ident or {}).get(k) != ident.get(k))
                raise ConfigError(f"output directory {str(self.out)!r} holds a {self.LABEL} with different arguments "
                                  f"(differs in: {', '.join(diff)}); use --overwrite (overwrite=True) to replace "
                                  "it, or another --out", name="out", value=str(self.out))
            if old_ident != ident:
                self.clear()
        elif self.cells_dir.exists() and any(self.cells_dir.glob("*.json")) and not overwrite:
            raise ConfigError(f"output directory {str(self.out)!r} holds cell files but no {self.MANIFEST}; "
                              "use --overwrite or another --out", name="out", value=str(self.out))
        elif overwrite:
            self.clear()
        out_subdir(self.out, CELLS)  # a real folder, never a link out of ``out``
        if not manifest.exists():
            doc = {"kind": self.KIND, "version": __version__, "digest": self.digest,
                   "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "cells": len(spec.cells),
                   **self.header(), "spec": ident}
            write_json(manifest, doc)
        remove_temporaries(self.cells_dir)  # left by a killed run
        self.check_targets()

    def check_targets(self) -> None:
        """Refuse, before any cell runs, an output path holding a file wdcmm-qp did not write, or a link.

        Raises:
            OutputError: naming the first such path.
        """
        names = [self.MANIFEST, *self.output_names()]
        for p in [*(self.out / n for n in names), *(self.path(c) for c in self.spec.cells)]:
            if p.exists() or p.is_symlink():
                check_target(p)

    def clear(self) -> None:
        """Remove the sweep's files from ``out`` (cells, manifest, table, plots, summary) that wdcmm-qp
        wrote (listed in the directories' manifests); nothing else."""
        remove_listed(self.cells_dir, lambda n: n.endswith(".json"))
        remove_listed(self.out, self.owns)

    def path(self, cell: Any) -> Path:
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
                why = self._invalid(rec, c)
            except (OSError, ValueError, RecursionError) as exc:
                why = f"unreadable: {type(exc).__name__}"
            if why:
                self.log(f"{self.LABEL}: warning: {CELLS}/{p.name} is not a valid cell record of this sweep ({why}); "
                         "recomputing it")
                continue
            if rec.get("status") != "ok" and (retry_failed or not rec.get("expected", True)):
                continue
            done[c.key] = rec
        return done

    def _invalid(self, rec: Any, c: Any) -> str | None:
        """Why ``rec`` is not a record of cell ``c`` of this sweep, or ``None``."""
        if not isinstance(rec, dict):
            return f"a JSON {type(rec).__name__}, not an object"
        if rec.get("checksum") != _checksum(rec):
            return "checksum mismatch: edited or damaged"
        if rec.get("digest") != self.digest or any(rec.get(k) != v for k, v in self.cell_fields(c)[0].items()):
            return f"another {self.LABEL}'s or another cell's record"
        m = rec.get("metrics")
        if rec.get("status") not in ("ok", "failed") or not isinstance(m, dict):
            return "no status or metrics"
        if rec["status"] == "ok" and not m:
            return "no metrics"
        bad = [k for k, v in m.items() if not isinstance(v, (bool, int, float, str))
               or (isinstance(v, float) and not math.isfinite(v))]
        return f"bad metric values {bad[:3]}" if bad else None

    def write(self, cell: Any, rec: dict[str, Any]) -> None:
        doc = to_jsonable(dict(rec, key=cell.key, **self.cell_fields(cell)[1], digest=self.digest))
        doc.pop("checksum", None)
        doc["checksum"] = _checksum(doc)
        write_json(self.path(cell), doc)


def _checksum(rec: dict[str, Any]) -> str:
    """SHA-256 of a cell record's canonical JSON, the ``checksum`` entry left out."""
    body = {k: v for k, v in rec.items() if k != "checksum"}
    return hashlib.sha256(json_text(body, indent=None, sort_keys=True).encode()).hexdigest()
