"""``results.json`` of a benchmark and its per-record arrays, read back checked, never trusted.

Every record is sealed when it is written: ``checksum`` is the SHA-256 of its JSON content, and
``arrays_sha256`` that of its ``records/<key>.npz``. On resume a record is kept only if its seal
holds (a record of an older wdcmm-qp without a seal: if it has the fields the report reads and its
arrays load). Anything else -- a results.json that is not JSON, not an object, of an older
format, with a runs / sets / records entry of the wrong type, a record edited, emptied or of
another shape, an arrays file truncated, missing or outside ``records/`` -- is recomputed, with
one warning naming it. A results.json of a newer format than this wdcmm-qp writes is refused
(:class:`~wdcmm_qp.errors.ConfigError`): its records are another version's to read.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from ..errors import ConfigError
from ..infra.files import atomic_path, atomic_write_text, json_text
from ..infra.manifest import check_target

#: Format of results.json. 2: records carry a QP form (key suffix) and the law's acceptance.
RESULTS_FORMAT = 2
#: Record statuses that ``--retry-failed`` recomputes (everything but ``ok`` and ``not_applicable``).
DONE_STATUSES = ("ok", "not_applicable")

Log = Callable[[str], None]


class _Record(BaseModel):
    """The fields the runner and the report index in every record."""

    model_config = ConfigDict(extra="allow", strict=True)
    key: str
    solver: str
    setting: str
    warm_start: bool
    set: str
    variant: str
    set_checksum: str
    status: str


class _OkRecord(_Record):
    """... and in a record of status ``ok``."""

    arrays: str
    n_problems: int
    solve_us: dict[str, Any]
    step_us: dict[str, Any]
    iterations: dict[str, Any]


def _digest(rec: dict[str, Any]) -> str:
    body = {k: v for k, v in rec.items() if k != "checksum"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=False).encode()).hexdigest()


def seal(rec: dict[str, Any]) -> dict[str, Any]:
    """``rec`` as it reads back from JSON, with its ``checksum``."""
    doc: dict[str, Any] = json.loads(json_text(rec, indent=None))
    doc["checksum"] = _digest(doc)
    return doc


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def arrays_name(key: str) -> str:
    """The arrays file of record ``key``, relative to the output directory."""
    return "records/" + "".join(c if c.isalnum() or c in "-_." else "_" for c in key) + ".npz"


def write_arrays(out: Path, key: str, arrays: dict[str, Any]) -> tuple[str, str]:
    """Write a record's per-problem arrays (atomically, :func:`~wdcmm_qp.infra.files.atomic_path`).

    Returns:
        (path relative to ``out``, SHA-256 of the file).

    Raises:
        OutputError: the file is refused or cannot be written.
    """
    name = arrays_name(key)
    with atomic_path(out / name) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return name, file_sha256(out / name)


def damage(out: Path, key: str, rec: Any) -> str | None:
    """Why the saved record ``rec`` (under ``key``) cannot be kept, or None if it can."""
    if not isinstance(rec, dict):
        return f"not a record (JSON {type(rec).__name__})"
    sealed = "checksum" in rec
    if sealed and rec["checksum"] != _digest(rec):
        return "its content does not match its checksum"
    try:
        (_OkRecord if rec.get("status") == "ok" else _Record).model_validate(rec)
    except ValidationError as exc:
        first = exc.errors()[0]
        return f"field {'.'.join(str(x) for x in first['loc'])!r}: {first['msg']}"
    if rec["key"] != key:
        return f"its key {rec['key']!r} is not its entry's"
    if rec["status"] != "ok":
        return None
    if rec["arrays"] != arrays_name(key):
        return f"its arrays path {rec['arrays']!r} is not {arrays_name(key)!r}"
    p = out / rec["arrays"]
    if not p.is_file() or p.is_symlink():
        return f"its arrays file {str(p)!r} is missing"
    try:
        if "arrays_sha256" in rec:
            if file_sha256(p) != rec["arrays_sha256"]:
                return f"its arrays file {str(p)!r} does not match its checksum (truncated or changed)"
        else:
            with np.load(p, allow_pickle=False) as z:
                for k in z.files:
                    z[k]
    except Exception as exc:  # noqa: BLE001 - any failure to read the file is damage, named in the warning
        return f"its arrays file {str(p)!r} cannot be read ({type(exc).__name__}: {exc})"
    return None


def _warn(log: Log, path: Path, what: str) -> None:
    log(f"bench: warning: {str(path)!r} {what}")


class Results:
    """``results.json``: environment of each run, set metadata, and the records (by key).

    Raises (on construction):
        OutputError: a results.json there was not written by wdcmm-qp (it is kept).
        ConfigError: it has a newer results format.
    """

    def __init__(self, path: Path, *, log: Log | None = None) -> None:
        self.path = path
        log = log or (lambda s: print(s, file=sys.stderr))
        self.data: dict[str, Any] = {"format": RESULTS_FORMAT, "runs": [], "sets": {}, "records": {}}
        self._record_text: dict[str, tuple[dict[str, Any], str]] = {}  # key -> (record, its JSON in the file)
        if not path.exists() and not path.is_symlink():
            return
        check_target(path)
        try:
            data = json.loads(path.read_bytes().decode("utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            _warn(log, path, f"is not readable JSON ({type(exc).__name__}: {str(exc)[:80]}); every record "
                  "is recomputed")
            return
        fmt = data.get("format") if isinstance(data, dict) else None
        if not isinstance(fmt, int) or isinstance(fmt, bool) or fmt < 1:
            _warn(log, path, f"is not a benchmark results file (a {type(data).__name__}"
                  f"{'' if not isinstance(data, dict) else f' with format {fmt!r}'}); every record is recomputed")
            return
        if fmt > RESULTS_FORMAT:
            raise ConfigError(f"existing {str(path)!r} has results format {fmt!r}, newer than this wdcmm-qp's "
                              f"{RESULTS_FORMAT}; use another --out", name="out", value=str(path))
        runs = data.get("runs")
        self.data["runs"] = [r for r in runs if isinstance(r, dict)] if isinstance(runs, list) else []
        if fmt < RESULTS_FORMAT:
            n_old = len(data["records"]) if isinstance(data.get("records"), dict) else 0
            _warn(log, path, f"has the older results format {fmt} (no QP form, no law acceptance); its {n_old} "
                  f"record(s) are recomputed in format {RESULTS_FORMAT}")
            return
        records = data.get("records")
        if not isinstance(records, dict):
            _warn(log, path, f"has no records object (records: a {type(records).__name__}); every record is "
                  "recomputed")
            return
        bad = {k: why for k, r in records.items() if (why := damage(path.parent, k, r)) is not None}
        if bad:
            k0 = next(iter(bad))
            _warn(log, path, f"has {len(bad)} damaged record(s), recomputed (first: {k0!r}: {bad[k0]})")
        self.data["records"] = {k: r for k, r in records.items() if k not in bad}
        sets = data.get("sets")
        self.data["sets"] = {k: v for k, v in sets.items() if isinstance(v, dict)} if isinstance(sets, dict) else {}
        # the other sections (kinematics timing, peers, step profile) are made again by the run that wants them

    def done(self, key: str, checksum: str, *, retry_failed: bool = False) -> bool:
        """Whether record ``key`` is there for the set ``checksum`` (a failed one not, with ``retry_failed``)."""
        r = self.data["records"].get(key)
        if r is None or r.get("set_checksum") != checksum:
            return False
        return not (retry_failed and r.get("status") not in DONE_STATUSES)

    def add(self, key: str, rec: dict[str, Any]) -> None:
        self.data["records"][key] = seal(rec)
        self.save()

    def save(self) -> None:
        """Write results.json: the text of ``write_json(path, data)``, with each record's JSON made once
        (the file is rewritten after every record; encoding every record again each time grew with the
        square of their number)."""
        atomic_write_text(self.path, self.text())

    def text(self) -> str:
        """The JSON text of :attr:`data` as :func:`~wdcmm_qp.infra.files.json_text` writes it (indent 1)."""
        mark = "\0records\0"
        doc = json_text({**self.data, "records": mark})
        parts = []
        for key, rec in self.data["records"].items():
            hit = self._record_text.get(key)
            if hit is None or hit[0] is not rec:  # a record is replaced, never changed in place
                hit = self._record_text[key] = (rec, json_text(rec).rstrip("\n").replace("\n", "\n  "))
            parts.append(f"  {json.dumps(str(key))}: {hit[1]}")
        body = "{\n" + ",\n".join(parts) + "\n }" if parts else "{}"
        return doc.replace(json.dumps(mark), body, 1)

    @property
    def records(self) -> list[dict[str, Any]]:
        return list(self.data["records"].values())
