# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A quick process exit: one garbage collection at exit instead of the interpreter's many.

The interpreter's finalization runs the cyclic garbage collector over every object
several times while it clears the modules; with numba, numpy, scipy and rclpy loaded that
takes 0.2-0.3 s per process (about 120 000 tracked objects). :func:`collect_once_at_exit`
runs one collection at exit (the finalizers of what is garbage then still run) and moves
what is left to the permanent generation, which the later passes skip.
"""

import atexit
import gc

_registered = False


def _collect_then_freeze() -> None:
    gc.collect()
    gc.freeze()


def collect_once_at_exit() -> None:
    """Register the single exit collection (once per process; a tool's or a node's
    ``main()`` calls it)."""
    global _registered
    if not _registered:
        atexit.register(_collect_then_freeze)
        _registered = True
