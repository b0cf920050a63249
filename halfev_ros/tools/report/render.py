# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Rendering the report's figures to PNG bytes, on every core the process may use.

Drawing a figure (matplotlib's constrained layout, ticks, text, the PNG encoder) is
pure Python work of 0.3 to 2 s each and the figures are independent, so
:func:`render_all` draws them in worker processes forked once the log is read (they
share its arrays, nothing is copied or read again). The bytes come back to the caller
in the order of the jobs, so files are written in the same order as one process would
write them, and the first failing job raises there, after the figures before it. With
one core, other threads in the process, or no ``fork``, the jobs run one after the other.
"""

from __future__ import annotations

import io
import multiprocessing
import os
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DPI = 110
# zlib level of the PNG files: 1 instead of Pillow's 6 encodes a figure about 10 % faster
# for files about 15 % larger (the same pixels)
PNG_COMPRESS_LEVEL = 1
# (file name, what draws the figure: None when it has nothing to show, relative cost)
Job = tuple[str, "Callable[[], Figure | None]", float]
# A job's result: (index, PNG bytes or None, the exception it raised or None)
_Result = tuple[int, bytes | None, BaseException | None]

_JOBS: Sequence[Job] = ()   # the jobs of the running render_all, inherited by the workers


def png_bytes(fig: Figure) -> bytes:
    """The PNG file of ``fig`` at the report's resolution."""
    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format="png", pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    return buf.getvalue()


def _render(i: int) -> _Result:
    """Job ``i`` of :data:`_JOBS` drawn, in a worker: its failure goes back as a value."""
    try:
        fig = _JOBS[i][1]()
        return i, None if fig is None else png_bytes(fig), None
    except Exception as exc:  # noqa: BLE001 - re-raised by the parent in job order
        return i, None, exc


def worker_count(jobs: int) -> int:
    """Worker processes for ``jobs`` figures: the cores this process may run on (at most
    one per job); 1 means drawing in this process, as where ``fork`` is missing or other
    threads run here (a forked child can inherit a lock one of them held, or crash)."""
    if "fork" not in multiprocessing.get_all_start_methods() or threading.active_count() > 1:
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)
    return max(1, min(cores, jobs))


def _in_process(jobs: Sequence[Job]) -> Iterator[tuple[str, bytes | None]]:
    for name, make, _ in jobs:
        fig = make()
        yield name, None if fig is None else png_bytes(fig)


def render_all(jobs: Sequence[Job], workers: int | None = None
               ) -> Iterator[tuple[str, bytes | None]]:
    """``(file name, PNG bytes or None)`` of every job, in job order.

    ``workers``: processes to draw in (default :func:`worker_count`); the costliest jobs
    start first. A job's exception is raised when its turn comes. Should a worker die
    (a signal, a crash), the figures not yet handed back are drawn in this process.
    """
    n = worker_count(len(jobs)) if workers is None else max(1, min(workers, len(jobs)))
    if n < 2:
        yield from _in_process(jobs)
        return
    import matplotlib.backends.backend_agg  # noqa: F401 - imported once, not in every worker
    import matplotlib.figure  # noqa: F401
    global _JOBS
    _JOBS = jobs
    done = 0
    pool = ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("fork"))
    try:
        order = sorted(range(len(jobs)), key=lambda i: -jobs[i][2])
        futures = {i: pool.submit(_render, i) for i in order}
        for i in range(len(jobs)):
            try:
                _, png, exc = futures[i].result()
            except BrokenProcessPool:
                break
            if exc is not None:
                raise exc
            yield jobs[i][0], png
            done = i + 1
    finally:
        pool.shutdown(wait=True, cancel_futures=True)   # a failure: the rest not drawn
        _JOBS = ()
    yield from _in_process(jobs[done:])
