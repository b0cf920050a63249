# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Output files that appear whole or not at all, and locks on what two processes could share.

A tool writes each output under a temporary name next to its final one and
renames it into place only once it is complete (``os.replace`` is atomic on
one file system): a crash, Ctrl-C or a full disk leaves the previous file
intact and no half-written one under the real name. :class:`OutputFolder`
does the same for a folder of several outputs (``halfev-sim --out``): the new
set is built in a staging folder inside it and swapped in as a whole.
:func:`exclusive_lock` takes an advisory ``flock`` that a second process is
refused, not made to wait.
"""

import contextlib
import errno
import fcntl
import os
import shutil
import signal
import tempfile
from collections.abc import Iterable, Iterator
from typing import IO, Any

# Prefix of every temporary name: a leftover of a killed tool is recognisable (and ignored).
TEMP_PREFIX = ".halfev-partial-"


def temp_path(path: str | os.PathLike[str]) -> str:
    """A temporary name in the folder of ``path`` (same file system, hence an atomic rename)."""
    folder, name = os.path.split(os.path.abspath(path))
    return os.path.join(folder, f"{TEMP_PREFIX}{os.getpid()}-{name}")


def _remove(path):
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[str]:
    """Yield a temporary path to write ``path``'s content to (file or folder); on success it
    is renamed to ``path`` (replacing a file there), on any exception it is removed."""
    tmp = temp_path(path)
    _remove(tmp)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        _remove(tmp)
        raise


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str], mode: str = "w",
                encoding: str | None = "utf-8") -> Iterator[IO[Any]]:
    """``open(path, mode)`` that publishes the file only when the block ends without error."""
    if "b" in mode:
        encoding = None
    with atomic_path(path) as tmp, open(tmp, mode, encoding=encoding) as fh:
        yield fh
        fh.flush()
        os.fsync(fh.fileno())


class LockedError(OSError):
    """Another process holds the lock."""


@contextlib.contextmanager
def exclusive_lock(lock_path: str | os.PathLike[str]) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``lock_path`` for the block; raises :class:`LockedError`
    at once if another process holds it. A folder is locked itself (nothing is added to it);
    a file is created if missing (the empty file stays). The lock ends with the process, so
    a killed tool leaves none behind."""
    if os.path.isdir(lock_path):
        fd = os.open(lock_path, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    else:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise LockedError(errno.EWOULDBLOCK, "locked by another process", lock_path) from None
        yield
    finally:
        os.close(fd)


class OutputFolder:
    """A folder whose output files ``names`` are replaced as one set.

    :meth:`stage` gives the path where a new output is written (inside a staging
    folder in the output folder); :meth:`commit` moves the staged outputs in and
    removes every name of ``names`` the new set lacks, so old and new outputs are
    never mixed; :meth:`discard` (also on an exception in a ``with`` block) leaves
    the folder as it was.
    """

    def __init__(self, folder: str, names: Iterable[str]) -> None:
        self.folder, self.names = folder, tuple(names)
        self.staging = tempfile.mkdtemp(prefix=TEMP_PREFIX, dir=folder)

    def stage(self, name: str) -> str:
        return os.path.join(self.staging, name)

    def commit(self) -> None:
        old = os.path.join(self.staging, ".old")
        os.mkdir(old)
        # Ctrl-C or SIGTERM waits for the few renames: the folder never holds half a set
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            for name in self.names:
                target = os.path.join(self.folder, name)
                if os.path.lexists(target):
                    os.replace(target, os.path.join(old, name))
                new = self.stage(name)
                if os.path.lexists(new):
                    os.replace(new, target)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        self.discard()

    def discard(self) -> None:
        shutil.rmtree(self.staging, ignore_errors=True)

    def __enter__(self) -> "OutputFolder":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
