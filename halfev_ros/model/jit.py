# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The package's ``njit``: numba's, with the disk cache keyed on the model's sources.

Numba keys a cached function on its own source file only, so a change in a
function it calls in another module would reuse stale machine code; the cache
directory is therefore keyed on a hash of every module in this package and its
subpackages. Every compiled model module imports ``njit`` from here, so the
directory is set before the first compiled function is defined, and importing
the model's plain data (e.g. :mod:`.plant.layout`) does not import numba.
:data:`njit_borrowing` compiles without numba's reference counting (see there).
"""

import functools
import hashlib
import os

import numba


def _cache_dir():
    here = os.path.dirname(os.path.abspath(__file__))
    digest = hashlib.sha256()
    for folder, dirs, files in sorted(os.walk(here)):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                digest.update(os.path.relpath(path, here).encode())
                with open(path, "rb") as fh:
                    digest.update(fh.read())
    tag = "numba-" + digest.hexdigest()[:16]
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(here, "__pycache__")
    path = os.path.join(base, tag)
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, ".write-test")
        with open(probe, "w", encoding="ascii"):
            pass
        os.remove(probe)
    except OSError:
        xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        path = os.path.join(xdg, "halfev_ros", tag)
        os.makedirs(path, exist_ok=True)
    return path


numba.config.CACHE_DIR = _cache_dir()
njit = numba.njit
# ``njit`` without numba's reference-counting runtime (NRT), for the hot functions that only
# read and write the arrays they are given and return no array (numba refuses an allocation
# in them when it compiles). The arrays are the caller's, alive for the whole call; with NRT
# numba puts an atomic increment and decrement around the arrays of every inlined helper,
# which took a fifth of the offline run's time (measured with perf).
njit_borrowing = functools.partial(numba.njit, _nrt=False)
