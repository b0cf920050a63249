# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A lock per ROS domain and namespace: two launches of one user never share a namespace.

The look at the ROS graph (``refused.refuse_a_taken_namespace``) finds another graph once
DDS discovery reaches it: at once mostly, but up to ~3 s on an idle machine (measured: a
fresh participant listed a running node after 0.1 s .. 3.2 s, the later ones at the other
participant's periodic announcement), so a look of 2 s can miss it. A launch of this user
on this machine is found at once and for certain by the file lock it holds for each of its
namespaces (``flock``: the kernel drops it when the process ends, however it ends).
"""

import fcntl
import os
import tempfile
from collections.abc import Iterable
from typing import IO

from halfev_ros.graph.refused import NamespaceTaken


def lock_dir() -> str:
    """The directory of this user's namespace locks (made with mode 0700)."""
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    path = os.path.join(tempfile.gettempdir(), f"halfev_ros-{uid}", "graphs")
    os.makedirs(path, mode=0o700, exist_ok=True)
    return path


def lock_name(domain: str, namespace: str) -> str:
    """The lock file's name of ``namespace`` ("/" or "/car1") in ROS domain ``domain``."""
    ns = namespace.strip("/").replace("/", ".") or "(root)"
    return f"domain{domain}-{ns}.lock"


class NamespaceLock:
    """Holds the lock of each namespace of a launch for as long as it lives (``release()``,
    or the end of the process, frees them)."""

    def __init__(self, namespaces: Iterable[str], *, domain: str | None = None,
                 directory: str | None = None) -> None:
        """Take the lock of every namespace in ROS domain ``domain`` (default: the
        ``ROS_DOMAIN_ID`` of the environment, 0 when unset); raise NamespaceTaken naming the
        process that holds one, with nothing held."""
        self.domain = (os.environ.get("ROS_DOMAIN_ID") or "0") if domain is None else domain
        self.directory = lock_dir() if directory is None else directory
        self._files: list[IO[str]] = []
        try:
            for ns in sorted(set(namespaces)):
                self._take(ns)
        except BaseException:
            self.release()
            raise

    def _take(self, namespace: str) -> None:
        path = os.path.join(self.directory, lock_name(self.domain, namespace))
        f = open(path, "a+", encoding="utf-8")   # noqa: SIM115 (held while the launch runs)
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            f.close()
            raise NamespaceTaken(
                f"namespace {namespace} of ROS domain {self.domain} is held by {holder} "
                f"(lock {path}): another simulation runs in this ROS domain and namespace; "
                "use another ROS_DOMAIN_ID or --namespace (nothing started, nothing "
                "recorded)") from None
        f.seek(0)
        f.truncate()
        f.write(f"halfev-launch (pid {os.getpid()})\n")
        f.flush()
        self._files.append(f)

    def release(self) -> None:
        """Free every lock this object holds (the files stay: a lock is on the open file)."""
        for f in self._files:
            f.close()   # closing drops the flock
        self._files.clear()
