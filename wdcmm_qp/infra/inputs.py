"""Input files, read with resource caps: :func:`read_input_text`, :func:`read_input_bytes`, :func:`loads_json`.

Every CSV, TOML and JSON file the package reads on a user's behalf (trajectory samples,
formulation, robot and suite files, a run's JSON, a sweep's manifest) goes through
:func:`read_input_text`, so a hostile or mistaken input is a :class:`~wdcmm_qp.errors.ConfigError`
naming the file (and the line) instead of a hang, a ``MemoryError`` or a traceback:

* only regular files are read (a FIFO would block for ever, a link to ``/dev/zero`` never ends);
  the file is opened non-blocking and checked again after opening;
* at most ``max_bytes`` are read (:data:`MAX_INPUT_BYTES` unless told);
* the text must be UTF-8 (the error names the line of the first bad byte);
* lines longer than ``max_line`` characters are refused where a format has no use for them;
* JSON text nested deeper than :data:`MAX_NESTING` is refused before it is parsed
  (:func:`loads_json`; Python's parser would raise ``RecursionError``).
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

from ..errors import ConfigError

MAX_INPUT_BYTES = 64 * 2**20
"""The largest input file read [bytes] (64 MiB)."""

MAX_NESTING = 64
"""The deepest nesting of lists and objects accepted in JSON input."""

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _refuse_special(mode: int, p: Path, what: str) -> None:
    if not stat.S_ISREG(mode):
        kind = next((k for test, k in _KINDS if test(mode)), "not a regular file")
        raise ConfigError(f"{what} {str(p)!r} is {kind}, not a regular file", name=what, value=str(p))


def read_input_bytes(path: str | Path, *, what: str = "input file", max_bytes: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of the regular file ``path`` (links followed), at most ``max_bytes``.

    Raises:
        ConfigError: it cannot be read, is not a regular file (FIFO, device, directory, socket, or a
            link to one), or is larger than ``max_bytes``.
    """
    p = Path(path)
    try:
        _refuse_special(os.stat(p).st_mode, p, what)
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {str(p)!r}: {exc.strerror or exc}", name=what, value=str(p)) from None
    try:
        st = os.fstat(fd)
        _refuse_special(st.st_mode, p, what)  # it may have been replaced between the check and the open
        if st.st_size > max_bytes:
            raise ConfigError(f"{what} {str(p)!r} is {st.st_size} bytes, over the {max_bytes} read", name=what,
                              value=str(p))
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {str(p)!r}: {exc.strerror or exc}", name=what, value=str(p)) from None
    finally:
        os.close(fd)
    if size > max_bytes:
        raise ConfigError(f"{what} {str(p)!r} is over the {max_bytes} bytes read", name=what, value=str(p))
    return b"".join(chunks)


def read_input_text(path: str | Path, *, what: str = "input file", max_bytes: int = MAX_INPUT_BYTES,
                    max_line: int | None = None) -> str:
    """The UTF-8 text of the regular file ``path`` (:func:`read_input_bytes`).

    Args:
        what: how the file is named in errors (``"trajectory CSV"``, ``"formulation file"``, ...).
        max_line: refuse a line longer than this many characters (``None``: no limit).

    Raises:
        ConfigError: as :func:`read_input_bytes`; the text is not UTF-8, or a line is too long
            (naming the line).
    """
    data = read_input_bytes(path, what=what, max_bytes=max_bytes)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ConfigError(f"{what} {str(path)!r}: line {line} is not UTF-8 text (UnicodeDecodeError at "
                          f"byte 0x{data[exc.start]:02x})",
                          name=what, value=str(path)) from None
    if max_line is not None:
        for i, ln in enumerate(text.splitlines(), start=1):
            if len(ln) > max_line:
                raise ConfigError(f"{what} {str(path)!r}: line {i} has {len(ln)} characters, over the {max_line} "
                                  "accepted", name=what, value=str(path))
    return text


def json_depth(text: str) -> int:
    """The deepest nesting of ``[`` and ``{`` in JSON text (brackets inside strings not counted)."""
    depth = deepest = 0
    in_str = escaped = False
    for ch in text:
        if in_str:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def loads_json(text: str, *, what: str = "JSON input", max_depth: int = MAX_NESTING) -> Any:
    """``json.loads(text)`` after refusing a nesting deeper than ``max_depth``.

    Raises:
        ConfigError: too deeply nested.
        json.JSONDecodeError: not JSON (left to the caller, which may take the text as a string).
    """
    if json_depth(text) > max_depth:
        raise ConfigError(f"{what} is nested {json_depth(text)} levels deep, over the {max_depth} accepted: "
                          f"{text[:40]!r}...", name=what, value=text[:40])
    return json.loads(text)
