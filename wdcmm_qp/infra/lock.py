"""One writer per output directory: :class:`OutputLock`.

A command that writes into a directory for a long time (sweep, bench, reproduce, qp-experiment)
holds ``<dir>/.wdcmm-qp.lock`` while it runs. The lock is an advisory ``flock`` on that file, so
the kernel releases it when the holder exits, however it exits; the file's text names the holder
(pid, host, command) for the message a second writer gets. A lock file left behind by a process
that died is taken over: the kernel no longer holds its lock, whatever pid the file names.

A lock covers the directory's subfolders too: a command whose output directory lies inside a
locked one is refused (:func:`check_unlocked`). A lock that cannot be written (a full disk) leaves
no lock file behind.

Re-entrant within one process: a function that locks a directory its caller already holds nests.
:func:`deferred_lock` takes the lock only when the directory is first created or opened through
:func:`wdcmm_qp.infra.files.ensure_out_dir`, i.e. after the code inside has checked its inputs, so
a command rejecting bad input creates nothing. POSIX only (``fcntl``).
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any

from ..errors import OutputError

LOCK_NAME = ".wdcmm-qp.lock"
"""The lock file in a locked output directory."""

_HELD: dict[str, list[Any]] = {}  # resolved directory -> [fd, depth] of the locks this process holds


def _holder(fd: int) -> dict[str, Any]:
    """The holder's record in the lock file (retried briefly: the holder writes it just after locking)."""
    for _ in range(50):
        try:
            text = os.pread(fd, 4096, 0).decode("utf-8", "replace")
            doc = json.loads(text)
            if isinstance(doc, dict) and "pid" in doc:
                return doc
        except (OSError, ValueError):
            pass
        time.sleep(0.01)
    return {}


def _ancestors() -> set[int]:
    """The process ids above this one (its parent, the parent's parent, ...; Linux's /proc, else the
    parent only): the worker processes of a command, a fork server's included, lie below it."""
    out: set[int] = set()
    pid = os.getppid()
    while pid > 1 and pid not in out:
        out.add(pid)
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            pid = int(stat.rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            break
    return out


def _held_above(fd: int) -> bool:
    """Whether the lock open on ``fd`` is held by a process this one was started by, on this host."""
    who = _holder(fd)
    return who.get("host") == socket.gethostname() and who.get("pid") in _ancestors()


def _busy(what: str, directory: Path, lock_path: Path, fd: int, *, which: bool = False) -> OutputError:
    who = _holder(fd)
    pid = who.get("pid", "unknown")
    by = f"{who.get('command', 'another wdcmm-qp command')} (pid {pid}"
    by += f" on {who['host']})" if who.get("host") not in (None, socket.gethostname()) else ")"
    return OutputError(f"{what} {str(directory)!r}{', which' if which else ''} is in use by {by}; wait for it to "
                       f"finish, or choose another --out (lock file {str(lock_path)!r})")


def check_unlocked(directory: str | Path, *, ancestors_only: bool = False) -> None:
    """Refuse ``directory`` when it, or a folder it lies in, is locked by another process.

    Creates nothing; a lock this process holds, or a process it was started by (a command's worker
    processes write into the command's folder), does not count.

    Raises:
        OutputError: naming the locked folder and its holder.
    """
    try:
        p = Path(directory).resolve()
    except (OSError, RuntimeError):
        return
    chain = list(p.parents) if ancestors_only else [p, *p.parents]
    for d in chain:
        lock_path = d / LOCK_NAME
        if str(d) in _HELD or not os.path.lexists(lock_path):
            continue
        try:
            fd = os.open(lock_path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            if _held_above(fd):
                continue
            if d == p:
                raise _busy("output directory", d, lock_path, fd) from None
            raise _busy(f"output directory {str(directory)!r} lies in", d, lock_path, fd, which=True) from None
        except OSError:
            pass
        finally:
            os.close(fd)


class OutputLock:
    """Exclusive lock on an output directory (created if needed), as a context manager.

    Attributes:
        directory: the locked directory.
        command: what holds it (shown to a refused second writer).
        took_over: the record of a dead holder whose lock file was taken over, else ``None``.

    Raises (on entry):
        OutputError: another process holds the lock (its pid in the message), or the directory or
            lock file cannot be created.
    """

    def __init__(self, directory: str | Path, *, command: str = "wdcmm-qp") -> None:
        self.directory = Path(directory)
        self.command = command
        self.took_over: dict[str, Any] | None = None
        self._key: str | None = None

    @property
    def path(self) -> Path:
        return self.directory / LOCK_NAME

    def acquire(self) -> OutputLock:
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            key = str(self.directory.resolve())
        except OSError as exc:
            raise OutputError(f"output directory {str(self.directory)!r} cannot be created: {exc}") from exc
        if key in _HELD:
            _HELD[key][1] += 1
            self._key = key
            return self
        check_unlocked(self.directory, ancestors_only=True)
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
            except OSError as exc:
                raise OutputError(f"cannot create the lock {str(self.path)!r}: {exc}") from exc
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                err = _busy("output directory", self.directory, self.path, fd)
                os.close(fd)
                raise err from None
            except OSError as exc:
                os.close(fd)
                raise OutputError(f"cannot lock {str(self.path)!r}: {exc}") from exc
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path, follow_symlinks=False).st_ino
            except OSError:
                same = False
            if same:
                break
            os.close(fd)  # the file was removed by its releasing holder between open and flock: again
        old = _holder_nowait(fd)
        if old and old.get("pid") != os.getpid():
            self.took_over = old
        doc = {"pid": os.getpid(), "host": socket.gethostname(), "command": self.command,
               "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        try:
            os.ftruncate(fd, 0)
            if os.pwrite(fd, (json.dumps(doc) + "\n").encode(), 0) == 0:
                raise OSError(errno.ENOSPC, "nothing written")
        except OSError as exc:  # a full disk: no lock file is left behind
            try:
                os.unlink(self.path)
            except OSError:
                pass
            os.close(fd)
            raise OutputError(f"cannot write the lock {str(self.path)!r}: {exc}") from exc
        _HELD[key] = [fd, 1]
        self._key = key
        return self

    def release(self) -> None:
        key, self._key = self._key, None
        if key is None or key not in _HELD:
            return
        _HELD[key][1] -= 1
        if _HELD[key][1] > 0:
            return
        fd = _HELD.pop(key)[0]
        try:
            os.unlink(self.path)  # while still holding it: a waiter re-checks the inode
        except OSError:
            pass
        os.close(fd)

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        self.release()


def _holder_nowait(fd: int) -> dict[str, Any]:
    try:
        doc = json.loads(os.pread(fd, 4096, 0).decode("utf-8", "replace") or "{}")
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


_DEFERRED: dict[str, OutputLock] = {}  # resolved directory -> lock to take when it is created or opened


@contextmanager
def deferred_lock(directory: str | Path, *, command: str = "wdcmm-qp") -> Iterator[OutputLock]:
    """Lock ``directory`` when code inside the block first calls ``ensure_out_dir`` on it; release at the end.

    Raises (inside the block, from that call):
        OutputError: another process holds the lock.
    """
    lock = OutputLock(directory, command=command)
    key = str(Path(directory).resolve())
    _DEFERRED[key] = lock
    try:
        yield lock
    finally:
        _DEFERRED.pop(key, None)
        lock.release()


def take_deferred(directory: str | Path) -> None:
    """Take the :func:`deferred_lock` waiting for ``directory``, if any (called by ``ensure_out_dir``)."""
    if _DEFERRED:
        lock = _DEFERRED.get(str(Path(directory).resolve()))
        if lock is not None and lock._key is None:
            lock.acquire()
