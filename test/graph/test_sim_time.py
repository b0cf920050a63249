# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""use_sim_time in the graph's parameters: every node but the /clock owner, the recorder too;
in one process the sim-time nodes share one /clock reader."""

import pytest
import yaml

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.params import node_parameters, recorder_parameters, write_params_file


def test_every_node_but_the_clock_owner_uses_sim_time(tmp_path):
    sc = Scenario.load("short_test")
    cfg = load_config(sc.vehicle)
    first = node_parameters(cfg, sc, publish_clock=True)
    second = node_parameters(cfg, sc, publish_clock=False)
    assert first["plant"]["use_sim_time"] is False       # it publishes /clock
    assert second["plant"]["use_sim_time"] is True       # another vehicle's plant reads it
    for params in (first, second):
        assert all(params[n]["use_sim_time"] is True for n in params if n != "plant")
    assert recorder_parameters(cfg, sc, str(tmp_path / "bag"))["use_sim_time"] is True
    # node processes get it from their params file
    path = tmp_path / "car1.yaml"
    write_params_file(path, "/car1", first)
    data = yaml.safe_load(path.read_text())
    assert data["/car1/speed_pi"]["ros__parameters"]["use_sim_time"] is True
    assert data["/car1/plant"]["ros__parameters"]["use_sim_time"] is False


def _info(gid, seq):
    return {"publisher_gid": {"implementation_identifier": "rmw_fastrtps_cpp", "data": gid},
            "publication_sequence_number": seq, "source_timestamp": 0}


@pytest.mark.graph
def test_in_process_nodes_share_one_clock_reader(rclpy_context):
    import rclpy
    from rclpy.parameter import Parameter

    from halfev_ros.graph.simtime import share_clock_subscription
    sim = [Parameter("use_sim_time", value=True)]
    nodes = [rclpy.create_node(f"st{i}", context=rclpy_context, parameter_overrides=sim)
             for i in range(3)]
    wall = rclpy.create_node("st_wall", context=rclpy_context)
    plant = rclpy.create_node("plant", namespace="/st", context=rclpy_context)
    intruder = rclpy.create_node("intruder", namespace="/st", context=rclpy_context)
    from rosgraph_msgs.msg import Clock
    for n in (intruder, plant):
        n.create_publisher(Clock, "/clock", 10)
    by_name = {ep.node_name: bytes(ep.endpoint_gid)
               for ep in wall.get_publishers_info_by_topic("/clock")}
    gids = [by_name["intruder"], by_name["plant"]]
    try:
        assert share_clock_subscription(nodes + [wall]) == 3
        readers = [s for n in nodes + [wall] for s in n.subscriptions if s.topic_name == "/clock"]
        assert len(readers) == 1 and readers[0] in list(nodes[0].subscriptions)
        from halfev_ros.io.cdr import clock_bytes
        # a publisher that is no plant is not taken, even first
        readers[0].callback(clock_bytes(10**18), _info(gids[0], 1))
        assert all(n.get_clock().now().nanoseconds == 0 for n in nodes)
        # one /clock message sets every sim-time clock; the wall-clock node keeps its own
        readers[0].callback(clock_bytes(7_000_000_005), _info(gids[1], 1))
        assert [n.get_clock().now().nanoseconds for n in nodes] == [7_000_000_005] * 3
        assert wall.get_clock().now().nanoseconds > 10**18
        # (best effort: a missed sample is no gap) ...
        readers[0].callback(clock_bytes(8_000_000_000), _info(gids[1], 5))
        assert [n.get_clock().now().nanoseconds for n in nodes] == [8_000_000_000] * 3
        # ... and a second publisher's clock is not taken
        readers[0].callback(clock_bytes(10**18), _info(gids[0], 2))
        assert [n.get_clock().now().nanoseconds for n in nodes] == [8_000_000_000] * 3
    finally:
        for n in nodes + [wall, plant, intruder]:
            n.destroy_node()
