# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The quick process exit: one collection at exit, finalizers of garbage still run."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# A process that leaves cyclic garbage with a finalizer, then a handler registered before
# the quick exit's (atexit runs handlers last-registered first) reports what it found.
CHILD = """
import atexit, gc, sys
atexit.register(lambda: print("frozen", gc.get_freeze_count() > 0, flush=True))
from halfev_ros.procexit import collect_once_at_exit
collect_once_at_exit()
collect_once_at_exit()   # once per process, however often main() runs

class Node:
    def __del__(self):
        print("finalized", flush=True)

gc.disable()   # no automatic collection before the exit
a, b = Node(), Node()
a.other, b.other = b, a
del a, b
"""


def test_exit_collects_once_then_freezes():
    out = subprocess.run([sys.executable, "-c", CHILD], cwd=REPO, capture_output=True,
                         text=True, timeout=60, check=True).stdout.split()
    assert out.count("finalized") == 2        # the cycle's finalizers ran at exit
    assert out[-2:] == ["frozen", "True"]     # the objects left were frozen, once
    assert out.index("frozen") > out.index("finalized")
