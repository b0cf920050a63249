# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""What every part of the bag package shares: the error type and the file constants."""

import errno
import os

from halfev_ros import __version__
from halfev_ros.errors import UserError

MAGIC = b"\x89MCAP0\r\n"
PROFILE = "ros2"
LIBRARY = f"halfev_ros/{__version__}"

COMPRESSIONS = ("zstd", "lz4", "none")

DEFAULT_CHUNK_SIZE = 256 * 1024
DEFAULT_CHUNK_INTERVAL = 0.2

# Message record: opcode u8, length u64, channel u16, sequence u32, log u64, publish u64.
MESSAGE_HEAD_SIZE = 31
# Record content before the payload (the length field counts from here): 22 bytes.
MESSAGE_FIXED_SIZE = MESSAGE_HEAD_SIZE - 9


class BagError(UserError):
    """A bag cannot be written, read or recovered; the message says which file and why."""


class BagIncompleteError(BagError):
    """The storage file has no readable summary (a killed writer): ``recover`` fixes it."""


class BagStorageError(BagError):
    """Writing the bag failed in the file system (full disk, read-only, not a directory).

    ``path`` is the file or directory, ``errno`` the OS error number; what was
    written before stays recoverable with ``halfev-bag recover``.
    """

    def __init__(self, path: str | os.PathLike[str], exc: OSError, what: str = "write") -> None:
        self.path = path
        self.errno = exc.errno
        code = errno.errorcode.get(exc.errno, "?") if exc.errno else "?"
        super().__init__(f"cannot {what} {path}: {exc.strerror or exc} "
                         f"(errno {exc.errno}, {code})")


class NotMcapError(BagError):
    """The file is not an MCAP file at all (wrong magic or unreadable header)."""


# A bag argument: its folder (or, where a function says so, its storage file).
BagPath = str | os.PathLike[str]
