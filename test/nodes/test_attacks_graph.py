# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Attacks on the running graph: foreign publishers, malformed bytes, stalled readers, stale
commands.

A second rclpy process in the same domain and namespace (the ``ATTACKER``
script below) publishes into, or stalls on, a lockstep run; the run must stay
bit-identical to the offline runner (what it rejected is counted) or stop
with a message saying what came from whom. Node-level attacks use a probe in
the test process as the producer.
"""

import itertools
import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from spinning import probe as _probe
from spinning import spin

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.inprocess import InProcessGraph
from halfev_ros.graph.params import node_parameters, recorder_parameters
from halfev_ros.io import bag
from halfev_ros.io.cdr import topics as T
from halfev_ros.sim import runner as sim

pytestmark = pytest.mark.graph  # every test here starts ROS nodes or processes

_RUNS = itertools.count()
DURATION = 1.0   # s of sim time of the lockstep runs here (the attacks land during them)

# The second process: wait for the run (its first 'hall'), then publish or stall.
ATTACKER = r'''
import sys, time, rclpy
from rclpy.qos import QoSProfile, HistoryPolicy, ReliabilityPolicy, DurabilityPolicy
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray
mode, name, topic, payload, count, period = sys.argv[1:7]
count, period = int(count), float(period)
qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
rclpy.init()
node = rclpy.create_node(name)
seen = []
node.create_subscription(UInt8MultiArray, "hall", lambda m: seen.append(1), qos, raw=True)
types = {"gates": Float64MultiArray, "duty": Float64}
print("ready", flush=True)
end = time.monotonic() + 60
while not seen and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.01)
if mode == "stall":
    import os, signal
    print("stalling", flush=True)
    os.kill(os.getpid(), signal.SIGSTOP)   # at the run's first tick: the writers' queues fill
    while True:
        time.sleep(1.0)    # (after SIGCONT) never takes a message again
pub = node.create_publisher(types[topic], topic, qos)
# the node (the recorder in the graph's process takes our nodes' tick topics from their
# publish calls, nodes.tap: no reader of its own)
while pub.get_subscription_count() < 1 and time.monotonic() < end:
    time.sleep(0.002)
from halfev_ros.io.cdr import topics as T
data = {"gates": T.gates_bytes(0.8, 0.0, 0.0, 0.0, 0.8, 0.0), "nan": T.duty_bytes(float("nan")),
        "malformed": b"\x00\x01\x00\x00\x05"}[payload]
sent = 0
for i in range(count):
    pub.handle.publish_raw(data)
    sent += 1
    if period:
        time.sleep(period)
print(f"sent {sent}", flush=True)
time.sleep(30.0)   # stays in the graph (to be named) until the test ends it
'''


def _attacker(ros_env, *args):
    """The attacker process, once it listens for the run's first 'hall'."""
    proc = subprocess.Popen([sys.executable, "-c", ATTACKER, *map(str, args)], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
    return proc


@pytest.fixture(scope="module")
def offline():
    sc = Scenario.load("short_test")
    return sim.run(load_config(sc.vehicle), sc, duration=DURATION)


def _graph(tmp_path, context, **plant):
    sc = Scenario.load("short_test")
    cfg = load_config(sc.vehicle)
    params = node_parameters(cfg, sc, duration=DURATION, record=True)
    for node in params:
        params[node].update({k: v for k, v in plant.items() if k in ("output_timeout",)})
    out = str(tmp_path / "bag")
    return InProcessGraph([("/", params)], [("/", recorder_parameters(cfg, sc, out))],
                          context=context), out


def _assert_equal_to_offline(out, res):
    for name, ref in (("gates", res.gates), ("duty", res.duty), ("phase_currents", res.currents),
                      ("plant_state", res.published_state), ("current_ref", res.current_ref)):
        got = bag.read_arrays(out, "/" + name).data
        assert got.shape == ref.shape and np.array_equal(got, ref), f"{name} differs"


# ---- a foreign publisher of a tick topic during a lockstep run ---------------------------------
@pytest.mark.parametrize("topic, payload, count, name, period", [
    ("gates", "gates", 50, "intruder", 0.0),
    ("gates", "gates", 50, "commutation", 0.0),      # the producer's own node name, spoofed
    ("duty", "nan", 5, "intruder", 0.0),
    ("duty", "malformed", 3, "intruder", 0.0),
    ("gates", "gates", 3000, "flooder", 0.0001),     # ~10k messages/s
])
def test_foreign_publisher_is_rejected_and_the_run_stays_identical(
        tmp_path, rclpy_context, ros_env, offline, topic, payload, count, name, period):
    attacker = _attacker(ros_env, "publish", name, topic, payload, count, period)
    graph, out = _graph(tmp_path, rclpy_context)
    try:
        failed = graph.spin(wall_limit=120)
        line = attacker.stdout.readline()   # the attacker's own deadline bounds the wait
        assert line.strip() == f"sent {count}", line
        # the attack landed while the run went on: every message rejected, none took a tick
        consumer = {"gates": graph.plants[0],
                    "duty": next(n for n in graph.nodes if n.get_name() == "commutation")}[topic]
        deadline = time.monotonic() + 10
        while consumer.guard.dropped.get("foreign", {}).get(topic, 0) < count and \
                time.monotonic() < deadline:
            graph.drain(limit=0.5)
        assert not failed, [n.failure for n in failed]
        assert consumer.guard.dropped["foreign"][topic] == count
        assert consumer.guard.rejected == {}
        # the recorder takes the topic from our producer's publish calls: never the attacker's
        rec = graph.recorders[0]
        assert f"/{topic}" in rec.tapped and rec.drops.get("foreign", topic) == 0
        notes = "\n".join(graph.notes())
        assert f"{count} '{topic}' message(s) from a foreign publisher" in notes
        assert f"/{name}" in notes   # named: what came from whom
        _check_foreign_status(consumer, topic, count, name)
    finally:
        graph.shutdown()
        attacker.kill()
        attacker.wait()
    _assert_equal_to_offline(out, offline)
    if topic == "gates":
        # the plant's statuses recorded in the bag (read by rosbags) say it too
        from diagchecks import last_status, rosbags_statuses
        rec = last_status(rosbags_statuses(out, "/diagnostics"), "halfev/plant")
        assert rec.level == 1 and int(rec.values["foreign.gates"]) >= 1, rec.message
        assert "from a foreign publisher" in rec.message and rec.hardware_id == "/"


def _check_foreign_status(consumer, topic, count, name):
    """The consumer's status on /diagnostics says WARN, how many came from whom."""
    st = consumer.guard.status()
    values = {kv.key: kv.value for kv in st.values}
    assert st.level == b"\x01" and st.hardware_id == "/"
    assert f"{count} '{topic}' from a foreign publisher" in st.message, st.message
    assert values[f"foreign.{topic}"] == str(count)
    assert values[f"foreign_publishers.{topic}.1"] == f"/{name}"
    assert f"a second publisher, /{name}" in values["faults.1"]


# ---- a reader that stalls: the run waits, or stops naming the readers -------------------------
def _wait_for_reader(context, topic, name, timeout=20.0):
    import rclpy
    probe = rclpy.create_node("graph_probe", context=context)

    def named():
        return any(ep.node_name == name for ep in probe.get_subscriptions_info_by_topic(topic))
    try:
        end = time.monotonic() + timeout
        while not named() and time.monotonic() < end:
            time.sleep(0.05)
        assert named()
    finally:
        probe.destroy_node()


def _stalled_run(tmp_path, rclpy_context, ros_env, resume_after, **plant):
    # a new name each time: a killed attacker stays in the graph until its lease expires
    name = f"stalled_reader_{next(_RUNS)}"
    attacker = _attacker(ros_env, "stall", name, "hall", "-", 0, 0)
    _wait_for_reader(rclpy_context, "/hall", name)   # so that the graph can name it
    graph, out = _graph(tmp_path, rclpy_context, **plant)
    resumed = threading.Event()

    def stop_then_resume():
        attacker.stdout.readline()   # "stalling": it stops itself at the run's first hall
        if resume_after is not None:
            time.sleep(resume_after)
            attacker.send_signal(signal.SIGCONT)
            resumed.set()

    helper = threading.Thread(target=stop_then_resume, daemon=True)
    helper.start()
    try:
        t0 = time.monotonic()
        failed = graph.spin(wall_limit=120)
        wall = time.monotonic() - t0
        notes = graph.notes()
    finally:
        graph.shutdown()
        attacker.send_signal(signal.SIGCONT)
        attacker.kill()
        attacker.wait()
    return failed, out, notes, wall, resumed.is_set(), name


def test_a_stalled_reader_holds_the_lockstep_back_and_the_run_stays_identical(
        tmp_path, rclpy_context, ros_env, offline):
    failed, out, notes, wall, resumed, _ = _stalled_run(tmp_path, rclpy_context, ros_env, 4.0)
    assert not failed, [n.failure for n in failed]
    assert resumed and wall > 4.0, (resumed, wall, notes)   # the run waited for the reader
    assert any("held back by a stalled reader" in line for line in notes), notes
    _assert_equal_to_offline(out, offline)


def test_a_reader_stalled_past_the_limit_stops_the_run_naming_it(
        tmp_path, rclpy_context, ros_env):
    failed, _, _, _, _, name = _stalled_run(tmp_path, rclpy_context, ros_env, None,
                                            output_timeout=1.0)
    assert failed
    text = " ".join(n.failure for n in failed)
    # the readers of the topic: the graph's (the recorder takes it from the publish calls)
    assert "stalled" in text and "output_timeout" in text and "/current_pi" in text
    assert "/recorder" not in text
    # the stopped process by its node name; when that name has not reached this graph
    # (seen after another stopped reader was killed), by its reader's gid
    assert f"/{name}" in text or "a node of unknown name (gid " in text, text


# ---- node level: malformed bytes, sequence gaps, stale commands --------------------------------
def _spin(ex, seconds, until=None):
    return spin(ex, seconds, until, step=0.02)


def _node(kind, context, ns, **values):
    from rclpy.parameter import Parameter

    from halfev_ros.graph.inprocess import _node_classes
    overrides = [Parameter(k, value=v) for k, v in values.items()]
    if kind in ("plant", "driver"):
        overrides.append(Parameter("scenario", value="short_test"))
    node = _node_classes()[kind](context=context, namespace=ns, parameter_overrides=overrides)
    node.trigger_configure()
    if kind == "plant":
        node.trigger_activate()   # the start handshake
    else:
        node.active = True   # what activation does once the outputs have their readers
    return node


MALFORMED = b"\x00\x01\x00\x00\x05"


@pytest.mark.parametrize("kind, topic", [
    ("commutation", "hall"), ("commutation", "duty"), ("current_pi", "hall"),
    ("current_pi", "phase_currents"), ("current_pi", "current_ref"),
    ("speed_pi", "wheel_speed"), ("speed_pi", "speed_ref"), ("driver", "wheel_state"),
    ("plant", "gates")])
def test_malformed_bytes_are_rejected_counted_and_the_node_goes_on(rclpy_context, kind, topic):
    from halfev_ros import contract
    from halfev_ros.nodes.qos import TICK_QOS
    ns = f"/mal_{kind}_{topic}"
    node = _node(kind, rclpy_context, ns)
    probe, ex = _probe(rclpy_context, ns)
    ex.add_node(node)
    try:
        if kind == "plant":
            node.started = True   # what the start handshake does once the graph is connected
        statuses = _status_listener(probe, f"{ns}/{kind}")
        msg_type = contract.msg_class(contract.TOPIC_BY_NAME[topic].type)
        pub = probe.create_publisher(msg_type, topic, TICK_QOS)
        assert _spin(ex, 10, lambda: pub.get_subscription_count() >= 1)
        pub.handle.publish_raw(MALFORMED)
        assert _spin(ex, 10, lambda: node.guard.rejected.get(topic) == 1), node.guard.rejected
        assert not node.finished and node.failure is None
        # the node's status on /diagnostics (within its 0.1 s change gap): WARN, and why
        assert _spin(ex, 10, lambda: statuses and statuses[-1].level == b"\x01")
        st = statuses[-1]
        assert st.message == f"inputs not used as sent: 1 '{topic}' rejected"
        assert {kv.key: kv.value for kv in st.values}[f"rejected.{topic}"] == "1"
        assert st.hardware_id == ns
    finally:
        ex.remove_node(node)
        node.destroy_node()
        probe.destroy_node()


def _status_listener(probe, node_fqn):
    """The statuses of node ``node_fqn`` on /diagnostics, as they arrive."""
    from diagnostic_msgs.msg import DiagnosticArray

    from halfev_ros.nodes.guard import DIAGNOSTICS_QOS
    seen = []
    name = "halfev" + node_fqn
    probe.create_subscription(DiagnosticArray, "/diagnostics",
                              lambda m: seen.extend(st for st in m.status if st.name == name),
                              DIAGNOSTICS_QOS)
    return seen


def _tick_callback(node, topic):
    sub = next(s for s in node.subscriptions if s.topic_name.endswith("/" + topic))
    assert sub._callback_type.name == "WithMessageInfo"
    return sub.callback


def _info(gid, seq):
    return {"publisher_gid": {"implementation_identifier": "rmw_fastrtps_cpp",
                              "data": bytes([gid]) * 16},
            "publication_sequence_number": seq, "source_timestamp": time.time_ns()}


def test_a_gap_in_the_producers_sequence_stops_the_lockstep_naming_topic_and_producer(
        rclpy_context):
    node = _node("commutation", rclpy_context, "/gap")
    try:
        gates = []
        node.publish = gates.append
        hall, duty = _tick_callback(node, "hall"), _tick_callback(node, "duty")
        # as the EventsExecutor calls it (one tuple) and as the other executors do (two args)
        hall((T.hall_bytes(4), _info(1, 1)))
        duty(T.duty_bytes(0.5), _info(2, 1))
        assert len(gates) == 1
        duty((T.duty_bytes(0.5), _info(3, 1)))        # another publisher: no tick, counted
        hall((T.hall_bytes(4), _info(1, 2)))
        assert len(gates) == 1 and node.guard.dropped["foreign"] == {"duty": 1}
        assert not node.finished
        duty((T.duty_bytes(0.5), _info(2, 4)))        # messages 2 and 3 of duty never came
        assert node.finished and node.exit_code == 1 and len(gates) == 1
        assert "2 'duty' message(s)" in node.failure and "lost" in node.failure
        assert node.guard.dropped["lost"] == {"duty": 2}
    finally:
        node.destroy_node()


def test_paced_inputs_older_than_their_validity_are_dropped_never_applied(rclpy_context):
    from std_msgs.msg import Float64, UInt8MultiArray

    from halfev_ros.nodes.qos import TICK_QOS
    # validity 1000 current-loop periods at the pace 1: 100 ms
    node = _node("commutation", rclpy_context, "/stale", mode="paced", input_validity=1000.0)
    probe, ex = _probe(rclpy_context, "/stale")
    ex.add_node(node)
    try:
        gates = []
        node.publish = gates.append
        hall = probe.create_publisher(UInt8MultiArray, "hall", TICK_QOS)
        duty = probe.create_publisher(Float64, "duty", TICK_QOS)
        assert _spin(ex, 10, lambda: hall.get_subscription_count()
                     and duty.get_subscription_count())
        duty.publish(Float64(data=0.5))
        hall.publish(UInt8MultiArray(data=[1, 0, 0]))
        assert _spin(ex, 5, lambda: len(gates) == 1)
        assert gates[0] == T.gates_bytes(0.75, 0.25, 0.0, 0.25, 0.75, 0.0)
        duty.publish(Float64(data=-0.5))
        hall.publish(UInt8MultiArray(data=[1, 0, 0]))
        time.sleep(0.3)          # the node stalls: both are older than 100 ms when it looks
        assert _spin(ex, 2, lambda: node.guard.dropped.get("stale", {}) == {"duty": 1, "hall": 1})
        assert len(gates) == 1 and node.latest("duty") == 0.5   # the stale one never applied
    finally:
        ex.remove_node(node)
        node.destroy_node()
        probe.destroy_node()


def test_paced_fail_safe_ticks_after_the_start_up_fail_the_run(rclpy_context):
    from std_msgs.msg import Float64MultiArray

    from halfev_ros.nodes.qos import TICK_QOS
    node = _node("plant", rclpy_context, "/failsafe", mode="paced", rate=0.05, duration=0.02,
                 start_timeout=0.2)
    probe, ex = _probe(rclpy_context, "/failsafe")
    ex.add_node(node)
    try:
        gates = probe.create_publisher(Float64MultiArray, "gates", TICK_QOS)
        assert _spin(ex, 10, lambda: node.started and gates.get_subscription_count())
        gates.handle.publish_raw(T.gates_bytes(0.8, 0.0, 0.0, 0.0, 0.8, 0.0))   # then silence
        assert _spin(ex, 30, lambda: node.finished)
        paced = node.paced
        after = paced.failsafe_ticks - paced.startup_failsafe
        assert after > 0.05 * node.n_ticks
        assert node.exit_code == 1 and "ran fail-safe after the start-up" in node.failure
        assert f"{after} of {node.n_ticks} ticks" in node.failure
    finally:
        ex.remove_node(node)
        node.destroy_node()
        probe.destroy_node()


def test_paced_recorder_stamps_tick_topics_by_arrival_and_counts_what_was_published(
        tmp_path, rclpy_context):
    sc = Scenario.load("short_test")
    cfg = load_config(sc.vehicle)
    params = node_parameters(cfg, sc, mode="paced", duration=0.05, rate=0.05, record=True)
    out = str(tmp_path / "paced")
    rec = recorder_parameters(cfg, sc, out, mode="paced", rate=0.05)
    graph = InProcessGraph([("/", params)], [("/", rec)], context=rclpy_context)
    try:
        graph.spin(wall_limit=120)
        stats = graph.recorders[0].stats()
    finally:
        graph.shutdown()
    for topic in ("/hall", "/gates", "/duty"):
        s = stats[topic]
        assert s["published"] == s["received"] == s["written"], (topic, s)
        t = bag.read_arrays(out, topic).time_ns
        span = (t[-1] - t[0]) / 1e9
        # stamped at arrival: the messages spread over the run's sim time, whatever their count
        assert math.isclose(span, 0.05, rel_tol=0.3), (topic, span, len(t))
    assert os.path.isdir(out)


def test_a_second_publisher_of_a_plant_sensor_at_the_start_is_refused(tmp_path, rclpy_context):
    import rclpy
    from std_msgs.msg import UInt8MultiArray

    from halfev_ros.nodes.qos import TICK_QOS
    intruder = rclpy.create_node("intruder", context=rclpy_context)
    intruder.create_publisher(UInt8MultiArray, "hall", TICK_QOS)
    graph, _ = _graph(tmp_path, rclpy_context)
    try:
        failed = [(n.get_name(), n.failure) for n in graph.spin(wall_limit=60)]
    finally:
        graph.shutdown()
        intruder.destroy_node()
    assert [name for name, _ in failed] == ["plant"]
    assert "lockstep start: /hall has 2 publishers" in failed[0][1]


def test_processes_a_stopped_recorder_holds_the_run_back_and_the_bag_is_complete(
        tmp_path, ros_env, offline):
    """One process per node: the recorder stopped for 3 s; the plant waits, nothing crashes."""
    out = tmp_path / "bag"
    proc = subprocess.Popen([sys.executable, "-m", "halfev_ros.tools.launch", "--scenario",
                             "short_test", "--duration", str(DURATION), "--processes",
                             "--record", str(out), "--wall-limit", "120"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        end = time.monotonic() + 90
        while not any("starting lockstep run" in ln for ln in lines):
            assert time.monotonic() < end and proc.poll() is None, "".join(lines)[-3000:]
            time.sleep(0.05)
        recorder = _child(proc.pid, "halfev_ros.nodes.recorder")
        os.kill(recorder, signal.SIGSTOP)
        time.sleep(3.0)
        os.kill(recorder, signal.SIGCONT)
        assert proc.wait(timeout=120) == 0, "".join(lines)[-3000:]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    reader.join(timeout=5)
    text = "".join(lines)
    # whether the writers' queues filled (then: "waiting for a stalled reader") depends on
    # when the stop came; either way no node failed and the bag is the undisturbed run's
    assert "Traceback" not in text and "failed" not in text and "died" not in text
    _assert_equal_to_offline(str(out), offline)


def _child(parent, module):
    """Pid of the child process of ``parent`` that runs ``python -m module``."""
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/stat") as fh:
                ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                argv = fh.read().split(b"\0")
        except (OSError, ValueError, IndexError):
            continue
        node = module.rsplit(".", 1)[-1].encode()
        # started as python -m <module>, or through the installed lib/halfev_ros/<node>
        # `python -m module`, or the lib/halfev_ros/<node> launcher after its exec
        # (`python -c '... from module import main ...'`)
        if ppid == parent and any(module.encode() in a or a.endswith(b"/halfev_ros/" + node)
                                  for a in argv):
            return int(pid)
    raise AssertionError(f"no child {module} of {parent}")
