"""Output files: a checked output directory, atomic writes, and the JSON encoding of results.

Every JSON file the package writes goes through :func:`to_jsonable` (numpy arrays and scalars,
tuples, paths; non-finite floats as the text ``"nan"``/``"inf"``/``"-inf"``, or as ``null`` where
a reader wants a missing number) and :func:`atomic_write_text`, so that a reader, or a crash in
the middle of a write, sees either the old file or the whole new one.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..errors import OutputError

NonFinite = Literal["text", "null"]


def to_jsonable(x: Any, *, nonfinite: NonFinite = "text") -> Any:
    """``x`` with numpy values, tuples and paths turned into JSON types.

    Args:
        nonfinite: how NaN and +-inf are written: ``"text"`` (``"nan"``, ``"inf"``, ``"-inf"``,
            readable back with ``float()``) or ``"null"``.
    """
    if isinstance(x, dict):
        return {str(k): to_jsonable(v, nonfinite=nonfinite) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v, nonfinite=nonfinite) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist(), nonfinite=nonfinite)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        if math.isfinite(v):
            return v
        return str(v) if nonfinite == "text" else None
    if isinstance(x, Path):
        return str(x)
    return x


def json_text(doc: Any, *, indent: int | None = 1, nonfinite: NonFinite = "text", sort_keys: bool = False) -> str:
    """``doc`` as JSON text (through :func:`to_jsonable`), ending with a newline when indented."""
    text = json.dumps(to_jsonable(doc, nonfinite=nonfinite), indent=indent, sort_keys=sort_keys, allow_nan=False)
    return text + "\n" if indent is not None else text


def ensure_out_dir(out: str | Path) -> Path:
    """Create ``out`` if needed and check it is writable.

    Raises:
        OutputError: it cannot be created or written.
    """
    p = Path(out)
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".wdcmm_write_test.", dir=p)  # unique: processes may share p
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"output directory {str(p)!r} cannot be written: {exc}") from exc
    return p


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` (parents created) through a temporary file and a rename.

    The temporary file sits beside ``path`` as ``.<name>.<random>.tmp``; it is removed on failure.

    Raises:
        OutputError: the file cannot be written.
    """
    path = Path(path)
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


def write_json(path: str | Path, doc: Any, *, indent: int | None = 1, nonfinite: NonFinite = "text") -> Path:
    """Write ``doc`` as JSON (:func:`json_text`) atomically (:func:`atomic_write_text`).

    Raises:
        OutputError: the file cannot be written.
    """
    return atomic_write_text(path, json_text(doc, indent=indent, nonfinite=nonfinite))
