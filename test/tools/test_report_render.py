# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The report's figures drawn in worker processes are the bytes one process draws, handed
back in job order; a failing job raises at its turn, after the figures before it."""

import os
from pathlib import Path

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from halfev_ros.tools.report import render  # noqa: E402
from halfev_ros.tools.report.figures import write_figures  # noqa: E402
from halfev_ros.tools.report.log import open_log  # noqa: E402

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "paper_2022_sample"


def _line(n):
    from matplotlib.figure import Figure
    fig = Figure(figsize=(3, 2), layout="constrained")
    fig.subplots().plot(range(n), [i * i for i in range(n)], label=f"n = {n}")
    return fig


def _fails():
    raise ValueError("this figure cannot be drawn")


def _jobs():
    return [(f"f{n}.png", lambda n=n: _line(n), n) for n in (3, 9, 5)] + [
        ("none.png", lambda: None, 1)]


def _forks():
    import multiprocessing
    return "fork" in multiprocessing.get_all_start_methods() and os.cpu_count() > 1


@pytest.mark.skipif(not _forks(), reason="one core or no fork")
def test_workers_give_the_bytes_of_one_process_in_job_order():
    serial = list(render.render_all(_jobs(), workers=1))
    assert [name for name, _ in serial] == ["f3.png", "f9.png", "f5.png", "none.png"]
    assert serial[-1][1] is None and all(png[:4] == b"\x89PNG" for _, png in serial[:-1])
    assert list(render.render_all(_jobs(), workers=2)) == serial


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_job_raises_after_the_figures_before_it(workers):
    jobs = _jobs()[:1] + [("bad.png", _fails, 100)] + _jobs()[1:]
    got = render.render_all(jobs, workers=workers)
    assert next(got)[0] == "f3.png"
    with pytest.raises(ValueError, match="cannot be drawn"):
        next(got)


@pytest.mark.skipif(not _forks(), reason="one core or no fork")
def test_a_worker_that_dies_leaves_the_rest_to_this_process():
    parent = os.getpid()

    def dies():
        if os.getpid() != parent:
            os._exit(3)   # a worker killed mid-figure
        return _line(4)
    jobs = _jobs()[:1] + [("dies.png", dies, 100)] + _jobs()[1:]
    serial = list(render.render_all(jobs, workers=1))
    assert list(render.render_all(jobs, workers=2)) == serial
    assert [name for name, _ in serial] == ["f3.png", "dies.png", "f9.png", "f5.png", "none.png"]


def test_no_workers_while_other_threads_run():
    """Forking a process with other threads can give a child a lock held forever."""
    import threading
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert render.worker_count(8) == 1
    finally:
        stop.set()
        other.join()


@pytest.mark.skipif(not _forks(), reason="one core or no fork")
def test_report_figures_in_workers_equal_those_of_one_process(tmp_path):
    log = open_log(SAMPLE)
    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir()
    two.mkdir()
    paths = write_figures(log, str(one), workers=1)
    assert [Path(p).name for p in write_figures(log, str(two), workers=2)] == [
        Path(p).name for p in paths]
    for p in paths:
        assert (two / Path(p).name).read_bytes() == Path(p).read_bytes(), p
