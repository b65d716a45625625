"""Output files: checked output directories and names, atomic writes, and the JSON encoding of results.

Every file the package writes goes through :func:`atomic_path` (or :func:`atomic_write_text`,
:func:`atomic_write_bytes`, :func:`write_json` built on it), so that a reader, or a crash in the
middle of a write, sees either the old file or the whole new one, and an existing file is
replaced only under the rule of :mod:`.manifest`. Every JSON file goes through :func:`to_jsonable`
(numpy arrays and scalars, tuples, paths; non-finite floats as the text ``"nan"``/``"inf"``/
``"-inf"``, or as ``null`` where a reader wants a missing number).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..errors import ConfigError, OutputError
from .lock import check_unlocked, take_deferred
from .manifest import check_target, record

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


NAME_MAX = 255
"""The longest file or folder name most file systems take [bytes]."""


def check_path_text(p: Path, what: str = "output directory") -> None:
    """Refuse a path with a NUL byte or a component longer than :data:`NAME_MAX` bytes (ENAMETOOLONG).

    Raises:
        OutputError: naming the path and the component.
    """
    text = str(p)
    if "\0" in text:
        raise OutputError(f"{what} {text!r} contains a NUL byte")
    for part in p.parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise OutputError(f"{what} {text[:80]!r}...: the component {part[:40]!r}... is "
                              f"{len(os.fsencode(part))} bytes, over the {NAME_MAX} a file system takes")


def _refuse_link(p: Path) -> None:
    """Refuse an output directory that is itself a symbolic link (its parents may be links)."""
    if p.is_symlink():
        raise OutputError(f"output directory {str(p)!r} is a symbolic link (to {os.readlink(p)!r}); outputs are "
                          "never written through a link: give the folder it points to, or another --out")


def ensure_out_dir(out: str | Path) -> Path:
    """Create ``out`` if needed and check it is writable (with a probe file of a fresh name, removed).

    Raises:
        OutputError: it cannot be created or written, it is a symbolic link, or a name in it is too long.
    """
    p = Path(out)
    check_path_text(p)
    _refuse_link(p)
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".wdcmm_write_test.", dir=p)  # unique: processes may share p
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"output directory {str(p)!r} cannot be written: {exc}") from exc
    take_deferred(p)
    return p


def out_subdir(out: str | Path, name: str) -> Path:
    """The folder ``out/name`` (``name`` a plain name), created if needed; never a link or a file.

    Raises:
        ConfigError: ``name`` is not a plain file name.
        OutputError: ``out/name`` is a symbolic link or not a folder, or cannot be created.
    """
    d = Path(out) / plain_name(name, "folder name")
    _refuse_link(d)
    if d.exists() and not d.is_dir():
        raise OutputError(f"{str(d)!r} is not a folder: move it away, or choose another --out")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"output directory {str(d)!r} cannot be created: {exc}") from exc
    return d


def check_out_dir(out: str | Path) -> Path:
    """Check that ``out`` is, or can be created as, a writable directory -- creating nothing.

    Raises:
        OutputError: ``out`` is a symbolic link, a name in it is too long, ``out`` or an ancestor is
            not a directory, the nearest existing one is not writable, or ``out`` or an ancestor is
            locked by another running command (:func:`.lock.check_unlocked`).
    """
    p = Path(out)
    check_path_text(p)
    _refuse_link(p)
    anc = p
    while not anc.exists() and not anc.is_symlink() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(f"output directory {str(p)!r} cannot be written: {str(anc)!r} is not a directory")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise OutputError(f"output directory {str(p)!r} cannot be written: {str(anc)!r} is not writable")
    check_unlocked(p)
    return p


def plain_name(name: Any, what: str = "name") -> str:
    """``name`` if it is a plain file name (no directory part, not hidden, not ``.``/``..``).

    Raises:
        ConfigError: anything that could put a file outside its directory, or is no name.
    """
    seps = [s for s in (os.sep, os.altsep, "/", "\\") if s]
    if not isinstance(name, str) or not name.strip() or name in (".", "..") or name.startswith(".") \
            or any(s in name for s in seps) or "\0" in name or len(name.encode()) > 200:
        raise ConfigError(f"{what} must be a plain file name (no '/', not starting with '.', at most 200 "
                          f"bytes), got {name!r}", name=what, value=name)
    return name


TMP_MARK = ".wdcmm-tmp"
"""The end of every temporary output file's name (``.<name>.<random>.wdcmm-tmp``)."""


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed over ``path`` when the block ends.

    The target must be a new file or one wdcmm-qp wrote (:func:`.manifest.check_target`; the one rule
    for replacing outputs); it is listed in the directory's manifest before the rename. The temporary
    ends in :data:`TMP_MARK`, not in the target's suffix (a glob for ``*.json`` never sees it; writers
    that pick a format by the suffix must be told it), and is removed on failure, so a reader sees
    the old file or the whole new one.

    Raises:
        OutputError: the target is refused, or cannot be written.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write {str(path)!r}: {exc}") from exc
    check_target(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TMP_MARK, dir=path.parent)
        os.close(fd)
    except OSError as exc:
        raise OutputError(f"cannot write {str(path)!r}: {exc}") from exc
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would make outputs private to their writer
        record(path)
        check_target(path)
        os.replace(tmp, path)
    except OSError as exc:
        _unlink(tmp)
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"cannot write {str(path)!r}: {exc}") from exc
    except BaseException:
        _unlink(tmp)
        raise


def _umask() -> int:
    """The process's umask, read without changing it where the OS allows (threads may be writing)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _unlink(p: str | Path) -> None:
    try:
        os.unlink(p)
    except OSError:
        pass


def remove_temporaries(directory: str | Path) -> None:
    """Remove the temporaries a killed writer left in ``directory`` (names with :data:`TMP_MARK` only)."""
    d = Path(directory)
    if d.is_dir():
        for p in d.glob(f".*{TMP_MARK}*"):
            if p.is_file() and not p.is_symlink():
                _unlink(p)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` (parents created) through :func:`atomic_path`.

    Raises:
        OutputError: the file is refused or cannot be written.
    """
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` (parents created) through :func:`atomic_path`.

    Raises:
        OutputError: the file is refused or cannot be written.
    """
    if not isinstance(text, str):
        raise TypeError(f"text must be a str, got {type(text).__name__}")
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def atomic_savefig(fig: Any, path: str | Path, **kwargs: Any) -> Path:
    """Save a matplotlib figure to ``path`` through :func:`atomic_path`, in the format of the path's
    suffix (the temporary's name has none); ``kwargs`` go to ``fig.savefig`` (``dpi=``, ...).

    Raises:
        OutputError: the file is refused or cannot be written.
    """
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", **kwargs)
    return path


def write_json(path: str | Path, doc: Any, *, indent: int | None = 1, nonfinite: NonFinite = "text") -> Path:
    """Write ``doc`` as JSON (:func:`json_text`) atomically (:func:`atomic_write_text`).

    Raises:
        OutputError: the file cannot be written.
    """
    return atomic_write_text(path, json_text(doc, indent=indent, nonfinite=nonfinite))
