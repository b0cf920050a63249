# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Interrupts: SIGINT stops a launcher cleanly, whoever sends it and whatever runs.

``halfev-launch --processes`` is started the way a script's background job is (SIGINT
ignored, which Python inherits) and interrupted the way a terminal's Ctrl-C is (SIGINT to
its whole process group) while its plant ticks: it must stop the graph, close the bag and
exit 130 without a traceback or a node reported dead. ``halfev-replay --loop`` plays until
Ctrl-C and must then exit 130 the same way. A node process whose start drops the interrupt
(Python ignores one raised in a finalizer) still ends once it has started.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from halfev_ros.errors import EXIT_INTERRUPTED
from halfev_ros.io import bag

pytestmark = pytest.mark.graph  # every test here starts ROS nodes or processes

REPO = Path(__file__).resolve().parents[2]
SAMPLE_BAG = str(REPO / "bags" / "paper_2022_sample")
# Longest wait for a run to reach the state in which it is interrupted [s].
START_TIMEOUT = 180.0
# Longest wait for a run to end after the signal [s] (teardown grace and recorder drain).
STOP_TIMEOUT = 60.0
# An MCAP file this large holds more than its header: the recorder writes ticks [bytes].
TICKING_SIZE = 64 * 1024
BAD_SIGNS = ("Traceback", "FATAL", "died", "interrupted while starting",
             "Failed to publish log message")


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _start(module, argv, env, ignore_sigint=False):
    return subprocess.Popen([sys.executable, "-m", module, *argv], env=env, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True,
                            preexec_fn=_ignore_sigint if ignore_sigint else None)


def _wait_for(condition, proc, what):
    deadline = time.monotonic() + START_TIMEOUT
    while not condition():
        assert proc.poll() is None, f"ended before {what}: {proc.communicate()[1][-3000:]}"
        assert time.monotonic() < deadline, f"no {what} within {START_TIMEOUT} s"
        time.sleep(0.2)


def _interrupt(proc):
    """SIGINT to the process group (a terminal's Ctrl-C); returns (status, stdout, stderr)."""
    os.killpg(proc.pid, signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=STOP_TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        raise AssertionError(
            f"still running {STOP_TIMEOUT} s after SIGINT: {err[-3000:]}") from None
    return proc.returncode, out, err


def _check_clean(status, out, err):
    tail = f"\n--- stdout:\n{out[-2000:]}\n--- stderr:\n{err[-3000:]}"
    assert status == EXIT_INTERRUPTED, f"exit status {status}{tail}"
    for sign in BAD_SIGNS:
        assert sign not in out + err, f"{sign!r} in the output{tail}"
    assert "interrupted" in err, tail


def _mcap_size(path):
    files = list(Path(path).glob("*.mcap"))
    return files[0].stat().st_size if files else 0


def test_sigint_stops_launch_processes_and_closes_the_bag(ros_env, tmp_path):
    out = tmp_path / "bag"
    proc = _start("halfev_ros.tools.launch",
                  ["--scenario", "short_test", "--processes", "--record", str(out),
                   "--namespace", "/intr"], ros_env, ignore_sigint=True)
    try:
        _wait_for(lambda: _mcap_size(out) > TICKING_SIZE, proc, "recorded ticks")
        status, stdout, stderr = _interrupt(proc)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    _check_clean(status, stdout, stderr)
    assert "the bag is closed" in stderr
    data = bag.info(out)   # a finished bag: summary, statistics and metadata
    plant_state = [t["count"] for t in data["topics"] if t["name"] == "/intr/plant_state"]
    assert plant_state and plant_state[0] > 0
    # interrupted before the end of the 1.5 s scenario
    assert data["duration_ns"] < 1.5e9


def test_sigint_ends_replay_loop(ros_env):
    proc = _start("halfev_ros.tools.replay",
                  [SAMPLE_BAG, "--loop", "--rate", "20", "--topics", "/speed_ref",
                   "--remap", "/speed_ref:=/intr_replay/speed_ref",
                   "--wait-for-subscribers", "0"], ros_env)
    started = time.monotonic()
    try:
        # 72 s of log at rate 20: a pass takes 3.6 s; let it loop at least once
        _wait_for(lambda: time.monotonic() - started > 8.0, proc, "a looping replay")
        status, stdout, stderr = _interrupt(proc)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    _check_clean(status, stdout, stderr)
    assert "interrupted after" in stderr


# A node whose start drops a SIGINT: the signal lands in a finalizer (numba's compiler frees
# its objects while a node starts), where Python prints and ignores the handler's interrupt.
SWALLOWED_START = """
import os, signal, sys
from halfev_ros.nodes.commutation import CommutationNode
from halfev_ros.nodes.process import main_for

class Finalized:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)

class SlowStart(CommutationNode):
    def __init__(self):
        Finalized()
        super().__init__()

sys.exit(main_for(SlowStart, []))
"""


def test_sigint_swallowed_while_a_node_starts_still_ends_it(ros_env):
    """A node process told to stop while it starts exits (status 0) once it has started,
    even when Python dropped the interrupt; it does not spin on, waiting for a signal
    already sent."""
    ros_env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), ros_env.get("PYTHONPATH"))
                                            if p)
    proc = subprocess.run([sys.executable, "-c", SWALLOWED_START], env=ros_env, timeout=60,
                          capture_output=True, text=True, check=False)
    assert "Exception ignored" in proc.stderr   # the interrupt was indeed dropped
    assert proc.returncode == 0, proc.stderr
