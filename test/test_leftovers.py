# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The leftover-process check of conftest.py sees a test's children and the grandchildren
their parents orphaned (the session is a child subreaper)."""

import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import _descendants


def _gone(pid, limit=5.0):
    end = time.monotonic() + limit
    while time.monotonic() < end:
        if pid not in _descendants(os.getpid()):
            return True
        time.sleep(0.05)
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc, Linux only")
def test_children_and_orphaned_grandchildren_are_seen():
    child = subprocess.Popen(["sleep", "30"])
    try:
        assert child.pid in _descendants(os.getpid())
    finally:
        child.kill()
        child.wait()
    assert _gone(child.pid)
    # a shell that starts a background job and exits: the job is orphaned, and comes back
    # to this process rather than to init
    out = subprocess.run(["sh", "-c", "sleep 30 >/dev/null 2>&1 & echo $!"], capture_output=True,
                         text=True, timeout=30)
    orphan = int(out.stdout.strip())
    try:
        seen = _descendants(os.getpid())
        assert orphan in seen and "sleep 30" in seen[orphan]
    finally:
        os.kill(orphan, signal.SIGKILL)
    assert _gone(orphan)
    os.waitpid(orphan, 0)   # a child of this process now: reaped here
