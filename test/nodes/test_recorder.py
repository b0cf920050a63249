# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Tests of the recorder node: in-process round trip, signals, SIGKILL + recover."""

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import rclpy  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from halfev_ros import contract
from halfev_ros.io import bag, cdr

# noqa: E402
from halfev_ros.nodes.recorder import LOCKSTEP_QOS, Recorder

pytestmark = pytest.mark.graph  # every test here starts ROS nodes or processes

  # noqa: E402


@pytest.fixture(scope="module")
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def _rosbags_read(path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        msgs = [(c.topic, t, reader.deserialize(raw, c.msgtype))
                for c, t, raw in reader.messages()]
    return conns, msgs


def _spin_until(ex, cond, timeout=20.0):
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            return False
        ex.spin_once(timeout_sec=0.01)
    return True


def _namespace():
    return f"/t{os.getpid()}_{random.randint(0, 1 << 20)}"


def _publish(pub, data, spin=None):
    # A full KEEP_ALL history makes publish fail after the middleware's blocking time.
    while True:
        try:
            pub.publish(data)
            return
        except _rclpy.RCLError:
            if spin:
                spin()
            else:
                time.sleep(0.002)


def test_round_trip_in_process(ros, tmp_path):
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import BatteryState, JointState
    from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray
    ns = _namespace()
    out = tmp_path / "rec"
    start = 2.0
    topics = ["/clock", "phase_currents", "hall", "duty", "wheel_speed", "wheel_state",
              "dc_bus", "plant_state", "extra"]
    rec = Recorder(namespace=ns, parameter_overrides=[
        Parameter("output", value=str(out)), Parameter("topics", value=topics),
        Parameter("start_time", value=start), Parameter("rescan_period", value=0.05),
        Parameter("scenario_name", value="flat"), Parameter("scenario_text", value="a: 1\n"),
        Parameter("compression", value="lz4")])
    node = rclpy.create_node("fake_plant", namespace=ns)
    types = {"/clock": Clock, "phase_currents": Float64MultiArray, "hall": UInt8MultiArray,
             "duty": Float64, "wheel_speed": Float64, "wheel_state": JointState,
             "dc_bus": BatteryState, "plant_state": Float64MultiArray, "extra": Float64}
    pubs = {n: node.create_publisher(t, n, LOCKSTEP_QOS) for n, t in types.items()}
    ex = EventsExecutor()
    ex.add_node(rec)
    ex.add_node(node)
    try:
        # "extra" is not in the contract: the recorder learns its type from the graph.
        assert _spin_until(ex, lambda: all(p.get_subscription_count() for p in pubs.values()))
        received = lambda: sum(s["received"] for s in rec.stats().values())  # noqa: E731
        sent = 0

        def send(name, data):
            nonlocal sent
            # Keep at most 100 messages in flight, like a lockstep graph would.
            _spin_until(ex, lambda: sent - received() < 100)
            _publish(pubs[name], data, lambda: ex.spin_once(timeout_sec=0.01))
            sent += 1

        n_fast, n_slow = 1000, 100
        layout = cdr.MultiArrayLayout.labelled(contract.PLANT_STATE_LABELS)
        for i in range(n_fast):
            send("phase_currents", cdr.float64_multiarray_bytes([i, -i, 0.5]))
            send("hall", cdr.uint8_multiarray_bytes([i % 2, 1, 0]))
            send("duty", cdr.float64_bytes(i / n_fast))
            if i % 10 == 0:
                k = i // 10
                clock_ns = int(start * 1e9) + k * 1_000_000
                send("/clock", cdr.clock_bytes(clock_ns))
                send("wheel_speed", cdr.float64_bytes(10.0 + k))
                js = JointState(name=["rear"], position=[0.1 * k], velocity=[1.0 * k],
                                effort=[-2.0 * k])
                js.header.stamp.sec, js.header.stamp.nanosec = divmod(clock_ns, 1_000_000_000)
                send("wheel_state", cdr.serialize(js))
                send("dc_bus", cdr.serialize(BatteryState(voltage=48.0, current=float(k))))
                send("plant_state", cdr.float64_multiarray_bytes(
                    np.arange(len(contract.PLANT_STATE_LABELS)) + k, layout))
                # Stamped with the latest /clock: wait until that clock has arrived.
                assert _spin_until(ex, lambda k=k: rec.stats()["/clock"]["received"] == k + 1)
                send("extra", cdr.float64_bytes(-1.0 * k))
        assert _spin_until(ex, lambda: received() == sent)
    finally:
        rec.close()
        ex.shutdown(timeout_sec=1.0)
        rec.destroy_node()
        node.destroy_node()

    stats = rec.stats()
    assert all(s["received"] == s["written"] for s in stats.values())
    conns, msgs = _rosbags_read(out)
    resolved = {("/clock" if n == "/clock" else f"{ns}/{n}"): t for n, t in types.items()}
    expected_types = {name: cls.__module__.split(".")[0] + "/msg/" + cls.__name__
                      for name, cls in resolved.items()}
    assert {k: v[0] for k, v in conns.items()} == expected_types
    counts = {k: v[1] for k, v in conns.items()}
    for name in ("phase_currents", "hall", "duty"):
        assert counts[f"{ns}/{name}"] == n_fast
    for name in ("/clock", f"{ns}/wheel_speed", f"{ns}/wheel_state", f"{ns}/extra"):
        assert counts[name] == n_slow

    def series(topic):
        return [(t, m) for tp, t, m in msgs if tp == topic]

    # Tick topics: the n-th message is at start + n / rate of its loop.
    pc = series(f"{ns}/phase_currents")
    assert [t for t, _ in pc] == [int(start * 1e9) + n * 100_000 for n in range(n_fast)]
    assert [m.data[0] for _, m in pc] == [float(n) for n in range(n_fast)]
    ws = series(f"{ns}/wheel_speed")
    assert [t for t, _ in ws] == [int(start * 1e9) + k * 1_000_000 for k in range(n_slow)]
    assert [m.data for _, m in ws] == [10.0 + k for k in range(n_slow)]
    # /clock at its own time; other topics at the latest /clock.
    clock_times = [t for t, _ in series("/clock")]
    assert clock_times == [int(start * 1e9) + k * 1_000_000 for k in range(n_slow)]
    assert [t for t, _ in series(f"{ns}/extra")] == clock_times
    # Same values through the mcap_ros2 decoder.
    js = [m for _, _, _, m in bag.read_messages(out, [f"{ns}/wheel_state"])]
    assert [m.effort[0] for m in js] == [-2.0 * k for k in range(n_slow)]
    hall = bag.read_arrays(out, f"{ns}/hall")
    np.testing.assert_array_equal(hall.data[:, 0], np.arange(n_fast) % 2)
    state = bag.read_arrays(out, f"{ns}/plant_state")
    assert state.labels == contract.PLANT_STATE_LABELS
    assert bag.read_scenario(out) == bag.RecordedScenario("flat", "a: 1\n")
    assert bag.info(out)["compression"] == ["lz4"]


def _recorder_proc(out, ns, *params):
    env = dict(os.environ)
    args = [sys.executable, "-m", "halfev_ros.nodes.recorder", "--ros-args", "-r",
            f"__ns:={ns}", "-p", f"output:={out}"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def test_refuses_existing_output_and_missing_param(tmp_path):
    old = tmp_path / "old"
    old.mkdir()
    (old / "keep.txt").write_text("data")
    proc = _recorder_proc(old, _namespace())
    text, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2   # a bag (user) error
    assert "already exists" in text and "Traceback" not in text
    assert (old / "keep.txt").read_text() == "data"
    env = dict(os.environ)
    r = subprocess.run([sys.executable, "-m", "halfev_ros.nodes.recorder"], env=env,
                       capture_output=True, text=True, timeout=60)
    # a bad parameter is a user error like any other: exit status 2, one line
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "'output' is required" in lines[0], lines


def _publish_and_wait(tmp_path, ns, out, proc, n_fast):
    """Publish n_fast phase_currents ticks (+ /clock every 10) and wait until the recorder
    has them on disk. Returns the number of messages published."""
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    node = rclpy.create_node("fake_plant", namespace=ns)
    try:
        pc = node.create_publisher(Float64MultiArray, "phase_currents", LOCKSTEP_QOS)
        clock = node.create_publisher(Clock, "/clock", LOCKSTEP_QOS)
        deadline = time.monotonic() + 30
        while not (pc.get_subscription_count() and clock.get_subscription_count()):
            assert proc.poll() is None and time.monotonic() < deadline, "recorder did not start"
            time.sleep(0.05)
        sent = 0
        for i in range(n_fast):
            _publish(pc, cdr.float64_multiarray_bytes([i, 0.0, 0.0]))
            sent += 1
            if i % 10 == 0:
                _publish(clock, cdr.clock_bytes(i * 100_000))
                sent += 1
            if i % 100 == 99:
                time.sleep(0.005)  # about 20k msg/s: a paced graph, not a flood
        # Chunks close every 0.2 s of wall time, so everything received reaches the disk.
        deadline = time.monotonic() + 30
        while sum(bag.scan(out)[0].values()) < sent and time.monotonic() < deadline:
            time.sleep(0.1)
        return sent
    finally:
        node.destroy_node()


def test_sigkill_then_recover(ros, tmp_path):
    ns = _namespace()
    out = tmp_path / "killed"
    proc = _recorder_proc(out, ns, "topics:=[/clock,phase_currents]")
    try:
        sent = _publish_and_wait(tmp_path, ns, out, proc, 3000)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    with pytest.raises(bag.BagError):
        bag.info(out)
    result = bag.recover(out)
    assert result.recovered
    assert result.message_count >= 0.99 * sent
    conns, msgs = _rosbags_read(out)
    assert sum(c for _, c in conns.values()) == result.message_count
    values = [m.data[0] for tp, _, m in msgs if tp.endswith("phase_currents")]
    assert values == [float(i) for i in range(len(values))]  # in order, no gaps
    assert sum(1 for _ in bag.read_messages(out)) == result.message_count
    assert (out / "killed_0.mcap.truncated").exists()


def test_sigterm_closes_bag(ros, tmp_path):
    ns = _namespace()
    out = tmp_path / "stopped"
    proc = _recorder_proc(out, ns, "topics:=[/clock,phase_currents]")
    try:
        sent = _publish_and_wait(tmp_path, ns, out, proc, 500)
    finally:
        proc.send_signal(signal.SIGTERM)
        text, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, text
    info = bag.info(out)  # complete without recover
    assert info["message_count"] == sent
    assert f"{ns}/phase_currents: received 500, written 500" in text


def test_parameter_events_of_this_namespace_are_recorded(ros, tmp_path, monkeypatch):
    """/parameter_events is recorded by default, for the nodes directly in the recorder's
    namespace only (another vehicle's or a tool's events are counted, not written), at the
    latest /clock time; the bag's metadata names kilted and no rosbag2 compression."""
    from rosgraph_msgs.msg import Clock
    monkeypatch.delenv("ROS_DISTRO", raising=False)
    ns = _namespace()
    out = tmp_path / "events"
    # the nodes first: their use_sim_time declarations go out before the recorder listens
    mine = rclpy.create_node("speed_pi", namespace=ns)
    other = rclpy.create_node("speed_pi", namespace=ns + "_other")
    rec = Recorder(namespace=ns, parameter_overrides=[Parameter("output", value=str(out)),
                                                       Parameter("start_time", value=1.0)])
    clock = mine.create_publisher(Clock, "/clock", LOCKSTEP_QOS)
    ex = EventsExecutor()
    for n in (rec, mine, other):
        ex.add_node(n)
    events = bag.PARAMETER_EVENTS
    try:
        sub = next(s for s in rec._subs if s.topic_name == bag.PARAMETER_EVENTS)
        assert _spin_until(ex, lambda: clock.get_subscription_count() >= 1
                           and sub.get_publisher_count() >= 3)   # the two nodes' and its own
        _publish(clock, cdr.clock_bytes(3_250_000_000))
        assert _spin_until(ex, lambda: rec.stats()["/clock"]["received"] == 1)
        for n in (mine, other):
            n.declare_parameter("kp", 1.0)
            n.set_parameters([Parameter("kp", value=30.0)])
        assert _spin_until(ex, lambda: rec.stats()[events]["received"] == 2
                           and rec.stats()[events].get("other_nodes") == 2)
    finally:
        rec.close()
        ex.shutdown(timeout_sec=1.0)
        for n in (rec, mine, other):
            n.destroy_node()
    conns, msgs = _rosbags_read(out)
    assert conns[events] == ("rcl_interfaces/msg/ParameterEvent", 2)
    got = [(t, m) for topic, t, m in msgs if topic == events]
    assert {m.node for _, m in got} == {f"{ns}/speed_pi"}
    assert [t for t, _ in got] == [3_250_000_000] * 2   # the latest /clock
    assert [p.name for p in got[0][1].new_parameters] == ["kp"]
    assert [(p.name, p.value.double_value) for p in got[1][1].changed_parameters] == \
        [("kp", 30.0)]
    changes = bag.parameter_changes(out)
    assert [(c["t"], c["node"], c["name"], c["value"]) for c in changes] == \
        [(3.25, f"{ns}/speed_pi", "kp", 30.0)]
    assert "kp" in bag.format_parameter_changes(changes)
    meta = bag.read_metadata(out)
    assert meta["ros_distro"] == "kilted"
    assert (meta["compression_format"], meta["compression_mode"]) == ("", "")
    from halfev_ros.io.bag.metadata import offered_qos
    offered = offered_qos(meta)[events][0]   # as rclpy publishes parameter events
    assert (offered["history"], offered["depth"], offered["reliability"]) == \
        ("keep_last", 1000, "reliable")
