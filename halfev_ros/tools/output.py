# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Printing of the command-line tools: a reader that stops early is not an error.

``halfev-report BAG | head`` closes the pipe while the tool still prints; Python
then raises ``BrokenPipeError`` at the next write and once more when it flushes
stdout at exit. :func:`quiet_broken_pipe` wraps a tool's ``main`` so that both
end silently with status 0, as ``head`` asked for no more.
"""

import functools
import os
import sys
from collections.abc import Callable
from typing import ParamSpec

P = ParamSpec("P")


def _drop_stdout() -> None:
    """Point stdout at /dev/null, so the flush at interpreter exit cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):   # stdout without a file descriptor (a test's capture)
        pass


def quiet_broken_pipe(main: Callable[P, int]) -> Callable[P, int]:
    """``main`` returning its exit code, or 0 when the reader of stdout went away."""
    @functools.wraps(main)
    def wrapped(*args: P.args, **kwargs: P.kwargs) -> int:
        try:
            code = main(*args, **kwargs)
            sys.stdout.flush()
            return code
        except BrokenPipeError:
            _drop_stdout()
            return 0
    return wrapped
