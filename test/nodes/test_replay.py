# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Tests of the replay node and its schedule."""

import os
import random
import subprocess
import sys
import threading
import time

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import rclpy  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from halfev_ros.io import bag, cdr

# noqa: E402
from halfev_ros.nodes import replay

# noqa: E402
from halfev_ros.nodes.recorder import LOCKSTEP_QOS

  # noqa: E402


@pytest.fixture(scope="module")
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def _make_bag(path, ns, n=200, start_ns=5_000_000_000):
    """/clock, speed_ref and wheel_speed every 1 ms of log time from start_ns."""
    with bag.BagWriter(path, metadata={bag.SCENARIO_NAME_KEY: "ramp",
                                       bag.SCENARIO_TEXT_KEY: "v: 3\n"}) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        w.add_topic(f"{ns}/speed_ref", "std_msgs/msg/Float64")
        w.add_topic(f"{ns}/wheel_speed", "std_msgs/msg/Float64")
        for k in range(n):
            t = start_ns + k * 1_000_000
            w.write("/clock", t, cdr.clock_bytes(t))
            w.write(f"{ns}/speed_ref", t, cdr.float64_bytes(0.1 * k))
            w.write(f"{ns}/wheel_speed", t, cdr.float64_bytes(-1.0 * k))


def test_plan_rate_offset_and_clock():
    msgs = [("/a", 1_000_000_000 + k * 10_000_000, b"x") for k in range(11)]
    base = list(replay.plan(msgs, rate=1.0))
    fast = list(replay.plan(msgs, rate=2.0))
    assert [d for d, *_ in base] == pytest.approx([0.01 * k for k in range(11)])
    # Twice the rate: every message is due at half the wall time.
    assert [d for d, *_ in fast] == pytest.approx([d / 2 for d, *_ in base])
    late = list(replay.plan(msgs, rate=1.0, start_offset=0.05))
    assert [t for _, _, t, _ in late] == [m[1] for m in msgs[5:]]
    assert late[0][0] == 0.0
    with_clock = list(replay.plan(msgs[:3], clock_rate=200.0))
    clocks = [(t, d) for _, topic, t, d in with_clock if topic == "/clock"]
    assert [t for t, _ in clocks] == [1_000_000_000 + k * 5_000_000 for k in range(5)]
    assert all(cdr.clock_time_ns(d) == t for t, d in clocks)
    with pytest.raises(ValueError):
        list(replay.plan(msgs, rate=0.0))


def test_topic_selection_and_remaps():
    available = {"/clock", "/ev/speed_ref", "/ev/hall"}
    assert replay.select_topics(available) == ["/clock", "/ev/hall", "/ev/speed_ref"]
    assert replay.select_topics(available, inputs_only=True) == ["/ev/speed_ref"]
    assert replay.select_topics(available, exclude=["/clock"]) == ["/ev/hall", "/ev/speed_ref"]
    assert replay.select_topics(available, topics=["/ev/hall"]) == ["/ev/hall"]
    with pytest.raises(ValueError, match="not in the bag"):
        replay.select_topics(available, topics=["/nope"])
    assert replay.parse_remaps(["/a:=/b"]) == {"/a": "/b"}
    with pytest.raises(ValueError, match="old:=new"):
        replay.parse_remaps(["/a=/b"])


@pytest.mark.graph
def test_replay_node_schedule_from_bag(ros, tmp_path):
    ns = f"/r{os.getpid()}"
    _make_bag(tmp_path / "b", ns, n=50)
    node = replay.Replay(parameter_overrides=[
        Parameter("bag", value=str(tmp_path / "b")), Parameter("rate", value=2.0),
        Parameter("start_offset", value=0.01), Parameter("exclude", value=[f"{ns}/wheel_speed"])])
    try:
        sched = list(node.plan())
    finally:
        node.destroy_node()
    times = [t for _, _, t, _ in sched]
    assert times == sorted(times) and times[0] == 5_010_000_000
    assert {topic for _, topic, _, _ in sched} == {"/clock", f"{ns}/speed_ref"}
    # 39 ms of log time after the offset, at rate 2: due 19.5 ms after the start.
    assert sched[-1][0] == pytest.approx(0.0195)
    assert bag.read_scenario(tmp_path / "b") == bag.RecordedScenario("ramp", "v: 3\n")


@pytest.mark.graph
def test_replay_publishes_in_order_with_clock(ros, tmp_path):
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64
    ns = f"/r{os.getpid()}_{random.randint(0, 1 << 20)}"
    n = 200
    _make_bag(tmp_path / "b", ns, n=n)
    got = {"/clock": [], "speed": [], "wheel": []}
    sub_node = rclpy.create_node("listener")
    sub_node.create_subscription(Clock, "/clock", lambda m: got["/clock"].append(
        m.clock.sec * 1_000_000_000 + m.clock.nanosec), LOCKSTEP_QOS)
    sub_node.create_subscription(Float64, f"{ns}/speed_ref",
                                 lambda m: got["speed"].append(m.data), LOCKSTEP_QOS)
    sub_node.create_subscription(Float64, f"{ns}/wheel_renamed",
                                 lambda m: got["wheel"].append(m.data), LOCKSTEP_QOS)
    player = replay.Replay(parameter_overrides=[
        Parameter("bag", value=str(tmp_path / "b")), Parameter("rate", value=4.0),
        Parameter("remap", value=[f"{ns}/wheel_speed:={ns}/wheel_renamed"]),
        Parameter("wait_for_subscribers", value=20.0)])
    ex = EventsExecutor()
    ex.add_node(sub_node)
    result = {}
    thread = threading.Thread(target=lambda: result.setdefault("n", player.run()))
    thread.start()
    try:
        deadline = time.monotonic() + 30
        while (thread.is_alive() or sum(map(len, got.values())) < 3 * n) \
                and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
    finally:
        thread.join(timeout=30)
        ex.shutdown(timeout_sec=1.0)
        player.destroy_node()
        sub_node.destroy_node()
    assert result["n"] == 3 * n
    assert got["/clock"] == [5_000_000_000 + k * 1_000_000 for k in range(n)]
    assert got["speed"] == pytest.approx([0.1 * k for k in range(n)])
    assert got["wheel"] == pytest.approx([-1.0 * k for k in range(n)])


@pytest.mark.graph
def test_cli_errors_without_traceback(tmp_path):
    env = dict(os.environ)
    code = "import sys; from halfev_ros.tools.replay import main; sys.exit(main(sys.argv[1:]))"
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "missing")], env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "does not exist" in r.stderr and "Traceback" not in r.stderr
    _make_bag(tmp_path / "b", "/ev", n=5)
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "b"), "--topics", "/nope"],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "not in the bag" in r.stdout + r.stderr
    assert "Traceback" not in r.stdout + r.stderr
