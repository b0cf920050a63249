# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""use_sim_time in the graph's parameters: every node but the /clock owner, the recorder too;
in one process the sim-time nodes share one /clock reader."""

import yaml

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.params import (node_parameters, recorder_parameters, write_params_file)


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


def test_in_process_nodes_share_one_clock_reader(rclpy_context):
    import rclpy
    from rclpy.parameter import Parameter
    from halfev_ros.graph.simtime import share_clock_subscription
    sim = [Parameter("use_sim_time", value=True)]
    nodes = [rclpy.create_node(f"st{i}", context=rclpy_context, parameter_overrides=sim)
             for i in range(3)]
    wall = rclpy.create_node("st_wall", context=rclpy_context)
    try:
        assert share_clock_subscription(nodes + [wall]) == 3
        readers = [s for n in nodes + [wall] for s in n.subscriptions if s.topic_name == "/clock"]
        assert len(readers) == 1 and readers[0] in list(nodes[0].subscriptions)
        # one /clock message sets every sim-time clock; the wall-clock node keeps its own
        from halfev_ros.io.cdr import clock_bytes
        readers[0].callback(clock_bytes(7_000_000_005))
        assert [n.get_clock().now().nanoseconds for n in nodes] == [7_000_000_005] * 3
        assert wall.get_clock().now().nanoseconds > 10**18
    finally:
        for n in nodes + [wall]:
            n.destroy_node()
