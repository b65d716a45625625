"""Which files in a directory wdcmm-qp wrote: the directory's manifest ``.wdcmm-qp-files``.

The one rule for replacing outputs, the same in every command and API function that writes one:

* a file is written only through :func:`wdcmm_qp.infra.files.atomic_path` (a temporary in the
  same directory, renamed over the target), which first records its name here;
* an existing file is replaced only if this manifest lists it (wdcmm-qp wrote it); any other file
  at an output path (yours), a directory or a symbolic link there, stops the write with an
  :class:`~wdcmm_qp.errors.OutputError` and is left as it is;
* ``--overwrite`` (:func:`remove_listed`) deletes only files this manifest lists, and of those only
  the ones the command owns; nothing else is ever deleted.

The manifest holds one JSON string (a file name) per line and is only appended to (``O_APPEND``,
safe for several worker processes writing into one directory), except by :func:`remove_listed`,
which rewrites it under the directory's lock (:mod:`.lock`).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from ..errors import OutputError

MANIFEST_NAME = ".wdcmm-qp-files"
"""The manifest file in every directory wdcmm-qp writes into."""

_CACHE: dict[str, tuple[int, int, set[str]]] = {}  # manifest path -> (inode, bytes read, names)


def _parse(chunk: bytes, names: set[str]) -> int:
    """Add the names of the complete lines of ``chunk`` to ``names``; the bytes consumed."""
    end = chunk.rfind(b"\n") + 1
    for line in chunk[:end].splitlines():
        try:
            name = json.loads(line)
        except ValueError:
            continue  # a damaged line lists nothing: that file is then not replaced (the safe side)
        if isinstance(name, str):
            names.add(name)
    return end


def listed(directory: str | Path) -> set[str]:
    """Names of the files in ``directory`` that wdcmm-qp wrote (empty if it has no manifest)."""
    path = Path(directory) / MANIFEST_NAME
    key = str(path)
    try:
        st = os.stat(path, follow_symlinks=False)
    except OSError:
        _CACHE.pop(key, None)
        return set()
    ino, done, names = _CACHE.get(key, (st.st_ino, 0, set()))
    if ino != st.st_ino or st.st_size < done:  # rewritten: read again
        done, names = 0, set()
    if st.st_size > done:
        try:
            with open(path, "rb") as fh:
                fh.seek(done)
                done += _parse(fh.read(), names)
        except OSError:
            return set(names)
    _CACHE[key] = (st.st_ino, done, names)
    return set(names)


def check_target(path: str | Path) -> None:
    """Refuse to write ``path`` if a symbolic link, a directory, or a file wdcmm-qp did not write is there.

    Raises:
        OutputError: naming the path and what to do.
    """
    p = Path(path)
    if p.is_symlink():
        raise OutputError(f"{str(p)!r} is a symbolic link; outputs are never written through a link: remove "
                          "it, or choose another --out")
    if p.is_dir():
        raise OutputError(f"{str(p)!r} is a directory, not an output file: move it away, or choose another --out")
    if p.exists() and p.name not in listed(p.parent):
        raise OutputError(f"{str(p)!r} exists and was not written by wdcmm-qp (not listed in "
                          f"{MANIFEST_NAME}); it is kept: move it away, or choose another --out")


def record(path: str | Path) -> None:
    """List ``path`` in its directory's manifest (before the file is renamed into place).

    Raises:
        OutputError: the manifest cannot be written.
    """
    p = Path(path)
    m = p.parent / MANIFEST_NAME
    if p.name in listed(p.parent):
        return
    try:
        fd = os.open(m, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        try:
            os.write(fd, (json.dumps(p.name) + "\n").encode())
        finally:
            os.close(fd)
    except OSError as exc:
        raise OutputError(f"cannot record {p.name!r} in {str(m)!r}: {exc}") from exc


def remove_listed(directory: str | Path, owned: Callable[[str], bool] | None = None) -> list[Path]:
    """Delete the files of ``directory`` that its manifest lists (and ``owned(name)`` accepts).

    Symbolic links, directories and unlisted files are never touched; the manifest is rewritten
    without the deleted names. Call it while holding the directory's lock.

    Returns:
        The deleted paths.

    Raises:
        OutputError: a file or the manifest cannot be removed or rewritten.
    """
    d = Path(directory)
    keep: list[str] = []
    removed: list[Path] = []
    try:
        for name in sorted(listed(d)):
            p = d / name
            if owned is not None and not owned(name):
                keep.append(name)
            elif p.is_file() and not p.is_symlink():
                p.unlink()
                removed.append(p)
            elif p.exists() or p.is_symlink():
                keep.append(name)
        m = d / MANIFEST_NAME
        if m.exists():
            fd, tmp = tempfile.mkstemp(prefix=f"{MANIFEST_NAME}.", dir=d)
            with os.fdopen(fd, "w") as fh:
                fh.writelines(json.dumps(n) + "\n" for n in keep)
            os.replace(tmp, m)
            _CACHE.pop(str(m), None)
    except OSError as exc:
        raise OutputError(f"cannot remove the outputs in {str(d)!r}: {exc}") from exc
    return removed
