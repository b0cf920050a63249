# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""QoS overrides: taken by the event publishers, refused at start on the lockstep tick topics."""

import os
import subprocess
import sys
import time

import pytest

from halfev_ros import contract
from halfev_ros.config.params import ConfigError
from halfev_ros.nodes import qos

RUN_NODE = "import sys; from halfev_ros.nodes.{0} import main; sys.exit(main())"


def test_lockstep_topics_cover_the_contract_and_odom():
    names = qos.lockstep_topics()
    for t in contract.TOPICS + contract.OPTIONAL_TOPICS:
        assert t.name in names
    assert "/clock" in names and "odom" in names
    for t in contract.EVENT_TOPICS:
        assert t.name not in names


def test_override_topic_parsing():
    assert qos.override_topic("qos_overrides./car1/hall.publisher.depth") == "/car1/hall"
    assert qos.override_topic("qos_overrides./x.subscription_id1.reliability") == "/x"
    assert qos.override_topic("kp") is None
    assert qos.override_topic("qos_overrides.nothing") is None


def _publisher_qos(probe, topic, ns, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for info in probe.get_publishers_info_by_topic(topic):
            if info.node_name == "commutation" and info.node_namespace == ns:
                return info.qos_profile
        time.sleep(0.05)
    raise AssertionError(f"no publisher of {topic} from {ns}/commutation")


@pytest.mark.graph
def test_event_publisher_takes_overrides_as_another_node_sees_them(rclpy_context):
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    from halfev_ros.nodes.commutation import CommutationNode
    key = "qos_overrides./diagnostics.publisher."
    node = CommutationNode(namespace="/car7", context=rclpy_context, parameter_overrides=[
        Parameter(key + "reliability", value="best_effort"),
        Parameter(key + "durability", value="transient_local"),
        Parameter(key + "history", value="keep_last"),
        Parameter(key + "depth", value=3)])
    plain = CommutationNode(namespace="/car8", context=rclpy_context)
    probe = rclpy.create_node("qos_probe", context=rclpy_context)
    try:
        for n in (node, plain):   # configure creates the publishers
            n.trigger_configure()
        qos.refuse_lockstep_qos_overrides(node)   # event topics only: accepted
        got = _publisher_qos(probe, "/diagnostics", "/car7")
        assert got.reliability == ReliabilityPolicy.BEST_EFFORT
        assert got.durability == DurabilityPolicy.TRANSIENT_LOCAL
        # history and depth stay on the writer's side (discovery does not carry them)
        own = node.guard.diag_pub.qos_profile
        assert own.history == HistoryPolicy.KEEP_LAST and own.depth == 3
        # without overrides the node's own QoS stays
        default = _publisher_qos(probe, "/diagnostics", "/car8")
        assert default.reliability == ReliabilityPolicy.RELIABLE
        assert default.durability == DurabilityPolicy.VOLATILE
        assert plain.guard.diag_pub.qos_profile.depth != 3
        # the lockstep output is not affected and stays reliable
        gates = _publisher_qos(probe, "/car7/gates", "/car7")
        assert gates.reliability == ReliabilityPolicy.RELIABLE
    finally:
        for n in (node, plain, probe):
            n.destroy_node()


@pytest.mark.graph
def test_lockstep_override_is_refused_in_process(rclpy_context):
    from rclpy.parameter import Parameter

    from halfev_ros.nodes.commutation import CommutationNode
    node = CommutationNode(namespace="/car9", context=rclpy_context, parameter_overrides=[
        Parameter("qos_overrides./car9/gates.publisher.reliability", value="best_effort")])
    try:
        with pytest.raises(ConfigError, match=r"/car9/gates is a lockstep tick topic"):
            qos.refuse_lockstep_qos_overrides(node)
    finally:
        node.destroy_node()


@pytest.mark.graph
@pytest.mark.parametrize("node,args,topic", [
    ("plant", ["-p", "qos_overrides./phase_currents.publisher.reliability:=best_effort"],
     "/phase_currents"),
    ("current_pi", ["-r", "__ns:=/car1", "-p", "qos_overrides./car1/hall.subscription.depth:=5"],
     "/car1/hall"),
    ("plant", ["-p", "qos_overrides./clock.publisher.history:=keep_last"], "/clock"),
])
def test_lockstep_override_refused_at_start_exit_2(ros_env, node, args, topic):
    run = subprocess.run([sys.executable, "-c", RUN_NODE.format(node), "--ros-args", *args],
                         env=ros_env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr[-2000:]
    assert f"{topic} is a lockstep tick topic" in run.stderr
    assert "KEEP_ALL" in run.stderr and "Traceback" not in run.stderr


@pytest.mark.graph
def test_bad_event_override_value_is_a_clear_error(ros_env):
    run = subprocess.run([sys.executable, "-c", RUN_NODE.format("commutation"), "--ros-args",
                          "-p", "autostart:=true", "-p",
                          "qos_overrides./diagnostics.publisher.reliability:=sometimes"],
                         env=ros_env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr[-2000:]
    assert "qos_overrides./diagnostics.publisher" in run.stderr
    assert "Traceback" not in run.stderr


@pytest.mark.graph
def test_clock_readers_of_use_sim_time_do_not_count_as_reliable(rclpy_context):
    """The plant's start waits for the recorder's reliable /clock reader; the best-effort
    readers of nodes under use_sim_time must not stand in for it."""
    import rclpy
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from halfev_ros.nodes.qos import TICK_QOS
    topic = f"/qos_clock_{os.getpid()}"
    owner = rclpy.create_node("clock_owner", context=rclpy_context)
    pub = owner.create_publisher(Clock, topic, TICK_QOS)
    sim = rclpy.create_node("sim_reader", context=rclpy_context,
                            parameter_overrides=[Parameter("use_sim_time", value=True)])
    best_effort = sim.create_subscription(Clock, topic, lambda m: None,
                                          sim._time_source._clock_sub.qos_profile)
    reliable = None
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and pub.get_subscription_count() < 1:
            time.sleep(0.05)
        assert pub.get_subscription_count() >= 1
        assert qos.reliable_subscription_count(owner, pub, topic) == 0
        reliable = sim.create_subscription(Clock, topic, lambda m: None, TICK_QOS)
        while time.monotonic() < deadline and \
                qos.reliable_subscription_count(owner, pub, topic) < 1:
            time.sleep(0.05)
        assert qos.reliable_subscription_count(owner, pub, topic) == 1
    finally:
        sim.destroy_subscription(best_effort)
        if reliable is not None:
            sim.destroy_subscription(reliable)
        sim.destroy_node()
        owner.destroy_node()
