# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-launch --external ROLE``: a user's node (a separate process that imports nothing of
ours) in a role's place; a node that breaks the role's contract stops the run with one line.

The users' nodes are the scripts in ``test/tools/user_nodes``.
"""

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from halfev_ros.io import bag

USER_NODES = Path(__file__).resolve().parent / "user_nodes"
LAUNCH_TIMEOUT = 400   # s: the machine running the suite may be slow; no timing is asserted


def start_user_node(script, *args, env):
    """The user's node as its own process (stopped by the test with SIGINT)."""
    return subprocess.Popen([sys.executable, str(USER_NODES / script), *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def launch(*args, env, timeout=LAUNCH_TIMEOUT):
    return subprocess.run([os.path.join(sys.prefix, "bin", "halfev-launch"), *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


def lines_with(text, *words):
    return [ln for ln in text.splitlines() if all(w in ln for w in words)]


def test_a_speed_controller_written_from_the_docs_runs_in_the_graph(tmp_path, ros_env):
    """The docs-only controller subscribes to exactly vehicle_speed and speed_ref: it starts,
    answers every one of the 1500 speed ticks, and the report reads the bag."""
    out = tmp_path / "run"
    user = start_user_node("speed_controller.py", env=ros_env)
    try:
        res = launch("--scenario", "short_test", "--external", "speed_pi", "--record",
                     str(out), env=ros_env)
    finally:
        stop(user)
    assert res.returncode == 0, res.stderr[-3000:]
    assert len(lines_with(res.stdout, "waiting up to 60 s", "vehicle_speed", "speed_ref",
                          "current_ref")) == 1
    assert "your node /my_speed_controller" in res.stdout
    counts = {t["name"]: t["count"] for t in bag.info(out)["topics"]}
    assert counts["/current_ref"] == 1500 and counts["/vehicle_speed"] == 1500
    # the recorded answers are the user's law: P + I on (speed_ref - vehicle_speed) / r
    ref = bag.read_arrays(out, "/speed_ref").values
    v = bag.read_arrays(out, "/vehicle_speed").values
    i_ref = bag.read_arrays(out, "/current_ref").values
    err = (ref - v) / 0.28
    integral = np.clip(np.cumsum(400.0 * 1e-3 * err), -120, 120)   # not saturated here
    assert np.abs(integral).max() < 120
    np.testing.assert_allclose(i_ref, np.clip(60.0 * err + integral, -120, 120), rtol=1e-9,
                               atol=1e-9)
    rep = subprocess.run([os.path.join(sys.prefix, "bin", "halfev-report"), str(out), "--out",
                          str(tmp_path / "report"), "--no-figures"], env=ros_env,
                         capture_output=True, text=True, timeout=300)
    assert rep.returncode == 0, rep.stderr[-2000:]


def test_no_node_in_the_role_is_a_bounded_wait_with_one_line(tmp_path, ros_env):
    res = launch("--scenario", "short_test", "--external", "speed_pi", "--external-timeout",
                 "3", "--record", str(tmp_path / "run"), env=ros_env, timeout=200)
    assert res.returncode == 1
    line, = lines_with(res.stderr, "within 3 s", "--external-timeout")
    assert "/current_ref" in line and "speed_pi" in line
    assert bag.info(tmp_path / "run")["topics"] is not None   # closed and readable


@pytest.mark.parametrize("how, words", [
    ("twice", ("/bad_speed_controller", "answered twice", "speed-loop tick 5", "/current_ref",
               "one current_ref per speed tick")),
    ("never", ("/bad_speed_controller", "'current_ref'", "tick 0", "input_timeout",
               "one current_ref per speed tick")),
    ("late", ("/bad_speed_controller", "'current_ref'", "tick 200", "input_timeout",
              "one current_ref per speed tick")),
    ("float32", ("/bad_speed_controller", "/current_ref", "std_msgs/msg/Float32",
                 "std_msgs/msg/Float64", "before tick 0")),
    ("best_effort", ("/bad_speed_controller", "/current_ref", "best-effort",
                     "reliable, KEEP_ALL", "before tick 0")),
])
def test_a_node_that_breaks_the_role_stops_the_run_with_one_line(tmp_path, ros_env, how,
                                                                 words):
    out = tmp_path / "run"
    user = start_user_node("misbehaving_controller.py", how, env=ros_env)
    try:
        res = launch("--scenario", "short_test", "--external", "speed_pi", "--record",
                     str(out), "--set", "current_pi.input_timeout=1.5", env=ros_env)
    finally:
        stop(user)
    assert res.returncode == 1, (res.stdout[-2000:], res.stderr[-2000:])
    launcher = [ln for ln in lines_with(res.stderr, *words) if ln.startswith("halfev-launch:")]
    assert len(launcher) == 1, res.stderr[-3000:]
    assert "Traceback" not in res.stderr
    info = bag.info(out)   # the bag is closed and readable
    counts = {t["name"]: t["count"] for t in info["topics"]}
    if how in ("twice", "late"):
        assert counts["/vehicle_speed"] > 5


def test_replay_drives_a_graph_started_with_external_driver_bit_for_bit(tmp_path, ros_env):
    """``halfev-replay BAG --inputs-only`` in the driver's place: the run records the replayed
    speed_ref bit for bit, and (same references, same graph) the trajectory of halfev-sim."""
    sim = subprocess.run([os.path.join(sys.prefix, "bin", "halfev-sim"), "--scenario",
                          "short_test", "--format", "mcap", "--no-current-signals", "--out",
                          str(tmp_path / "sim")], env=ros_env, capture_output=True, text=True,
                         timeout=300)
    assert sim.returncode == 0, sim.stderr[-2000:]
    source = tmp_path / "sim" / "bag"
    out = tmp_path / "run"
    graph = subprocess.Popen([os.path.join(sys.prefix, "bin", "halfev-launch"), "--scenario",
                              "short_test", "--external", "driver", "--external-timeout", "200",
                              "--record", str(out)], env=ros_env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        replay = subprocess.run([os.path.join(sys.prefix, "bin", "halfev-replay"), str(source),
                                 "--inputs-only", "--subscribers", "2",
                                 "--wait-for-subscribers", "200"], env=ros_env,
                                capture_output=True, text=True, timeout=LAUNCH_TIMEOUT)
        stdout, stderr = graph.communicate(timeout=LAUNCH_TIMEOUT)
    finally:
        stop(graph)
    assert replay.returncode == 0, replay.stderr[-2000:]
    assert "published 1500 messages" in replay.stdout
    assert graph.returncode == 0, stderr[-3000:]
    assert "foreign" not in stderr
    assert lines_with(stdout, "waiting up to 200 s", "driver", "speed_ref")
    recorded = bag.read_arrays(out, "/speed_ref").values
    replayed = bag.read_arrays(source, "/speed_ref").values
    assert recorded.shape == (1500,) and np.array_equal(recorded, replayed)
    assert np.array_equal(bag.read_arrays(out, "/vehicle_speed").values,
                          bag.read_arrays(source, "/vehicle_speed").values)
