# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The log records no lies: ``/parameter_events``, ``/diagnostics`` and ``/clock`` are taken
only from this graph's own nodes.

An attacker process (plain rclpy, nothing of this package) in the same domain and
namespace publishes, throughout a recorded run, a parameter event in speed_pi's name (kp
= 1e12), an ERROR status in the plant's name and a ``/clock`` at 1e9 s. None of it is in
the bag, ``halfev-bag params`` lists no such gain, the controllers' sim time stays the
plant's, and every reader counts the messages as foreign and says so. The launcher's
progress monitor (``--processes``) takes no spoofed plant status either.
"""

import subprocess
import sys
import time

import pytest

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.inprocess import InProcessGraph
from halfev_ros.graph.params import node_parameters, recorder_parameters

pytestmark = pytest.mark.graph

DURATION = 0.3
# the foreign-/clock run, and the plant's settle time before tick 0: the new participants
# discover the attacker and take its messages then, whatever the machine's load
ATTACKED_DURATION = 1.5
ATTACKED_SETTLE = 3.0
ATTACKER = r'''
import sys, time
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
name, ns, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
rclpy.init()
node = rclpy.create_node(name, namespace=ns)
reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
events = node.create_publisher(ParameterEvent, "/parameter_events", reliable)
diag = node.create_publisher(DiagnosticArray, "/diagnostics", reliable)
clock = node.create_publisher(Clock, "/clock", reliable)
target = ns.rstrip("/")
event = ParameterEvent(node=target + "/speed_pi", changed_parameters=[Parameter(
    name="kp", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1e12))])
status = DiagnosticStatus(level=DiagnosticStatus.ERROR, name="halfev" + target + "/plant",
                          message="spoofed failure", hardware_id=ns,
                          values=[KeyValue(key="sim_time", value="1000000000.0"),
                                  KeyValue(key="tick", value="1")])
print("ready", flush=True)
end = time.monotonic() + seconds
sent = 0
while time.monotonic() < end:
    event.stamp = Time(sec=1)
    events.publish(event)
    diag.publish(DiagnosticArray(status=[status]))
    clock.publish(Clock(clock=Time(sec=1_000_000_000)))
    sent += 1
    time.sleep(0.01)
print(f"sent {sent}", flush=True)
'''


def _attacker(ros_env, name, ns, seconds):
    proc = subprocess.Popen([sys.executable, "-c", ATTACKER, name, ns, str(seconds)],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
    return proc


def test_foreign_parameter_events_diagnostics_and_clock_are_not_taken(tmp_path, ros_env,
                                                                     rclpy_context):
    sc = Scenario.load("short_test")
    cfg = load_config(sc.vehicle)
    params = node_parameters(cfg, sc, duration=ATTACKED_DURATION, record=True,
                             start_delay=ATTACKED_SETTLE)
    out = str(tmp_path / "bag")
    attacker = _attacker(ros_env, "intruder", "/", 600)
    try:
        time.sleep(1.0)   # the attack is on before the graph is
        graph = InProcessGraph([("/", params)], [("/", recorder_parameters(cfg, sc, out))],
                               context=rclpy_context)
        try:
            failed = graph.spin(wall_limit=240)
            assert not failed, [n.failure for n in failed]
            nodes = {n.get_name(): n for n in graph.nodes}
            rec = graph.recorders[0]
            sim_now = {k: n.get_clock().now().nanoseconds for k, n in nodes.items()
                       if k != "plant"}
            foreign_clock = sum(n.guard.dropped.get("foreign", {}).get("/clock", 0)
                                for n in nodes.values())
            stats = rec.stats()
            tapped = set(rec.tapped)
        finally:
            graph.shutdown()
    finally:
        attacker.kill()
        attacker.wait()
    # the controllers' sim time is the plant's (at most the run's end), not 1e9 s
    assert all(0 < t <= ATTACKED_DURATION * 1e9 for t in sim_now.values()), sim_now
    assert foreign_clock > 0
    # the recorder took none of it, counted it as foreign
    assert stats["/parameter_events"].get("foreign", 0) > 0, stats["/parameter_events"]
    assert stats["/diagnostics"].get("foreign", 0) > 0, stats["/diagnostics"]
    # /clock: the recorder takes it from the plant's publish calls (nodes.tap), so the
    # attacker's never reach it (the nodes above dropped them as foreign)
    assert "/clock" in tapped and stats["/clock"].get("foreign", 0) == 0, stats["/clock"]
    from msgchecks import rosbags_messages
    got = rosbags_messages(out, ["/parameter_events", "/clock"])
    changed = [(m.node, p.name, p.value.double_value) for _, m in got["/parameter_events"]
               for p in m.changed_parameters]
    assert not [c for c in changed if c[2] == 1e12], changed
    assert got["/parameter_events"], "the graph's own declarations are recorded"
    assert max(m.clock.sec + m.clock.nanosec * 1e-9 for _, m in got["/clock"]) <= ATTACKED_DURATION
    from diagchecks import rosbags_statuses
    statuses = rosbags_statuses(out, "/diagnostics")
    assert statuses and not [st for _, _, st in statuses if st.message == "spoofed failure"]
    assert all(stamp <= ATTACKED_DURATION * 1e9 for _, stamp, _ in statuses)
    table = subprocess.run([sys.executable, "-m", "halfev_ros.tools.bag", "params", out],
                           capture_output=True, text=True, timeout=60)
    assert table.returncode == 0, table.stderr
    assert "1e+12" not in table.stdout and "1000000000000" not in table.stdout, table.stdout


def test_progress_monitor_takes_no_spoofed_plant_status(ros_env):
    """``--processes`` progress: a status named halfev/pg/plant from another node moves no
    progress line (t = 1e9 s) and is reported as foreign; the plant's own is taken."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.context import Context

    from halfev_ros.graph.progress import PlantProgress
    from halfev_ros.nodes.guard import DIAGNOSTICS_QOS
    attacker = _attacker(ros_env, "intruder", "/pg", 120)
    monitor = PlantProgress(["/pg"])
    context = Context()
    rclpy.init(args=[], context=context)
    plant = rclpy.create_node("plant", namespace="/pg", context=context)
    pub = plant.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    own = DiagnosticStatus(level=DiagnosticStatus.OK, name="halfev/pg/plant", message="ok",
                           hardware_id="/pg", values=[KeyValue(key="sim_time", value="0.25")])
    try:
        end = time.monotonic() + 60
        text = monitor.text()
        while time.monotonic() < end and not (monitor.foreign and "0.250" in text):
            pub.publish(DiagnosticArray(status=[own]))
            time.sleep(0.05)
            text = monitor.text()
        assert "t   0.250 s" in text and "1000000000" not in text, text
        assert monitor.latest["/pg/plant"]["sim_time"] == 0.25
        assert monitor.levels["/pg/plant"][0] == 0   # the spoofed ERROR is not the plant's
        lines = [w for w in monitor.warnings() if w[0] == "foreign publisher(s)"]
        assert lines and "/pg/intruder" in lines[0][2], monitor.warnings()
    finally:
        monitor.close()
        plant.destroy_node()
        rclpy.try_shutdown(context=context)
        attacker.kill()
        attacker.wait()


# The refusal of a launch into a taken namespace: before anything starts (the usual case),
# or, if the other graph was not in view yet, the plant's start removes the bag.
REFUSED_EARLY = "(nothing started, nothing recorded)"
REFUSED_LATE = ": removed, the launch was refused at its start"


@pytest.mark.timeout(600)   # two launches, one after the other's start, on a loaded machine
def test_a_launch_refused_at_its_start_leaves_no_bag(ros_env, tmp_path):
    """Two launches in one namespace: the second one is refused (the graph already holds
    nodes of its names; before it starts anything, so its readers do not stall the running
    graph), and leaves no bag: nothing opens as a run of that launch."""
    from pathlib import Path
    repo = Path(__file__).resolve().parents[2]
    launch = [sys.executable, "-m", "halfev_ros.tools.launch", "--namespace", "/tw",
              "--scenario", "short_test"]
    # the first runs long enough to be on while the second starts (killed below)
    first = subprocess.Popen(launch[:-1] + ["paper_2022", "--duration", "30"], env=ros_env,
                             cwd=repo, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
    seen = []
    try:
        end = time.monotonic() + 120
        for line in first.stdout:   # its run is on: its plant publishes the tick topics
            seen.append(line)
            if "starting lockstep run" in line or time.monotonic() > end:
                break
        assert first.poll() is None, "the first launch ended early:\n" + "".join(seen)
        out = tmp_path / "second"
        second = subprocess.run(launch + ["--duration", "0.2", "--record", str(out)],
                                env=ros_env, cwd=repo, capture_output=True, text=True,
                                timeout=240)
        alive = first.poll() is None
    finally:
        first.kill()
        rest, _ = first.communicate()
    assert second.returncode == 1, (f"first launch alive: {alive}\n" + "".join(seen) + rest
                                    + "\n--- second:\n" + second.stderr[-3000:])
    assert "another simulation runs in this ROS domain and namespace" in second.stderr
    assert REFUSED_EARLY in second.stderr or f"{out}{REFUSED_LATE}" in second.stderr, \
        second.stderr[-3000:]
    assert not out.exists()


def test_discard_refused_bags_removes_only_what_a_recorder_wrote(tmp_path):
    from halfev_ros.graph.refused import discard_refused_bags
    bag_dir, other = tmp_path / "bag", tmp_path / "other"
    for d in (bag_dir, other):
        d.mkdir()
        (d / "bag_0.mcap").write_bytes(b"\x89MCAP0\r\n")
        (d / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (other / "notes.txt").write_text("mine")
    lines = discard_refused_bags([("/a", {"output": str(bag_dir)}),
                                  ("/b", {"output": str(other)}),
                                  ("/c", {"output": str(tmp_path / "never")})], "refused")
    assert not bag_dir.exists() and (other / "notes.txt").read_text() == "mine"
    assert len(lines) == 2 and "removed" in lines[0] and "kept" in lines[1]


def test_processes_launch_refused_by_a_twin_node_name_leaves_no_bag(ros_env, tmp_path):
    """--processes: a node of the same name already runs in the namespace; the bring-up is
    refused before any transition and the bag its recorder started is removed."""
    from pathlib import Path

    from halfev_ros.graph.processes import executable
    repo = Path(__file__).resolve().parents[2]
    twin = subprocess.Popen(executable("commutation") + ["--ros-args", "-r", "__ns:=/ptw"],
                            env=ros_env, stderr=subprocess.DEVNULL)
    out = tmp_path / "bag"
    try:
        _wait_for_node(ros_env, "/ptw", "commutation")   # it runs before the launch starts
        run = subprocess.run([sys.executable, "-m", "halfev_ros.tools.launch", "--processes",
                              "--namespace", "/ptw", "--scenario", "short_test", "--duration",
                              "0.2", "--record", str(out)], env=ros_env, cwd=repo,
                             capture_output=True, text=True, timeout=300)
    finally:
        twin.send_signal(2)
        twin.wait(timeout=60)
    assert run.returncode == 1, run.stderr[-3000:]
    # refused by the look before the start, the bring-up (the twin's name) or, when DDS
    # discovery reached the twin only later (seconds on a loaded machine), the plant's
    # start handshake (two publishers of gates)
    assert "another simulation runs in this ROS domain and namespace" in run.stderr, \
        run.stderr[-3000:]
    assert REFUSED_EARLY in run.stderr or f"{out}{REFUSED_LATE}" in run.stderr, run.stderr[-3000:]
    assert not out.exists()


WAIT_FOR_NODE = """
import sys, time, rclpy
rclpy.init()
node = rclpy.create_node("test_look")
end = time.monotonic() + float(sys.argv[3])
while (sys.argv[2], sys.argv[1]) not in node.get_node_names_and_namespaces():
    assert time.monotonic() < end, "no such node"
    time.sleep(0.05)
"""


def _wait_for_node(env, ns, name, timeout=120):
    """Until a plain rclpy process sees node ``ns/name`` in the graph (bounded)."""
    subprocess.run([sys.executable, "-c", WAIT_FOR_NODE, ns, name, str(timeout)], env=env,
                   check=True, timeout=timeout + 60)
