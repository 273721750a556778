"""One writer per output folder: a lock that a run (``python -m cosim.master``) or a sweep holds on its output
folder while it writes there, so a second one pointed at the same folder is refused with one line instead of
the two overwriting each other's CSV files, summary and table.

The lock is a POSIX record lock (``fcntl.lockf``) on ``<folder>/.robofish.lock``, which holds the owner's
process id for people reading it. The kernel drops such a lock when its process ends, however it ends
(SIGKILL, a segfault, the out-of-memory killer), so the lock of a dead process is taken over by the next
run without any test of process ids; and a record lock is not inherited by a forked child, so the workers of
a local dask cluster never keep it after the sweep. The file is removed on release, while still locked;
a claimant that locked a file removed meanwhile sees that its inode is no longer the folder's and tries again.
On a file system without locks the run goes ahead unlocked. docs/reliability.md.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import fcntl
import os
import threading
from pathlib import Path
from typing import Iterator

#: The lock's file name in an output folder.
LOCK_NAME = ".robofish.lock"

_HELD: dict[str, "FolderLock"] = {}  # real path of the folder -> its lock, in this process
_GUARD = threading.Lock()


class FolderBusy(Exception):
    """Another run (of this process or another) writes to the folder; ``str()`` is the one-line reason."""


class FolderLock:
    """The lock of one output folder, held until :meth:`release` (or the process's end)."""

    def __init__(self, key: str, path: Path, fd: int):
        self.key, self.path, self.fd = key, path, fd

    def release(self) -> None:
        with _GUARD:
            if _HELD.get(self.key) is not self:
                return
            del _HELD[self.key]
            if self.fd >= 0:
                try:
                    os.unlink(self.path)  # while locked: a claimant of this inode will see it is gone
                except OSError:
                    pass
                os.close(self.fd)  # releases the record lock
            self.fd = -1


def _holder(path: Path) -> str:
    try:
        pid = path.read_text(encoding="ascii", errors="replace").split()[0]
    except (OSError, IndexError):
        return "another process"
    return f"process {pid}" if pid.isdigit() else "another process"


def claim(folder: str | Path) -> FolderLock:
    """Lock ``folder`` (an existing folder) for this process's writes.

    Raises
    ------
    FolderBusy
        Another process holds the lock, or this process does (two runs into one folder at once).
    """
    key = os.path.realpath(folder)
    path = Path(key) / LOCK_NAME
    with _GUARD:
        if key in _HELD:
            raise FolderBusy(f"{folder} is in use by another run of this process")
        for _ in range(100):  # a file removed between our open and our lock: open it again
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o644)
            try:
                fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno in (errno.EACCES, errno.EAGAIN):
                    raise FolderBusy(
                        f"{folder} is in use by another run ({_holder(path)} writes there); wait for it to end "
                        "or choose another output folder"
                    ) from None
                if exc.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL):  # no locks on this file system
                    lock = _HELD[key] = FolderLock(key, path, -1)
                    return lock
                raise
            try:
                same = os.stat(path, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            try:  # for people reading it; the lock itself is what counts
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            except OSError:
                pass
            lock = _HELD[key] = FolderLock(key, path, fd)
            return lock
    raise FolderBusy(f"{folder}: its lock file {LOCK_NAME} keeps being replaced")


#: The locks claimed by :func:`hold` in this context, released when its :func:`releasing` block ends.
_CLAIMED: contextvars.ContextVar[list | None] = contextvars.ContextVar("claimed", default=None)


@contextlib.contextmanager
def releasing() -> Iterator[None]:
    """A block at whose end (return or exception) every lock taken by :func:`hold` inside it is released."""
    held: list[FolderLock] = []
    token = _CLAIMED.set(held)
    try:
        yield
    finally:
        _CLAIMED.reset(token)
        for lock in held:
            lock.release()


def hold(folder: str | Path) -> None:
    """:func:`claim` ``folder`` until the end of the enclosing :func:`releasing` block (at once without one)."""
    lock = claim(folder)
    held = _CLAIMED.get()
    if held is None:
        lock.release()
    else:
        held.append(lock)
