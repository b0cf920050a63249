# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The progress line of ``halfev-launch --processes``: each plant's sim time and the RTF,
read from the plants' ``diagnostics`` (no tick topic)."""

import json
import time

from halfev_ros.graph.progress import PlantProgress, progress_text


def _msg(data):
    from std_msgs.msg import String
    return String(data=data if isinstance(data, str) else json.dumps(data))


def test_line_shows_each_plants_sim_time_and_the_rtf_from_fed_diagnostics():
    mon = PlantProgress(["/car1", "/car2"])
    mon.on_diagnostics(_msg({"node": "/car1/plant", "tick": 24000, "sim_time": 1.2,
                             "real_time_factor": 0.4567}))
    mon.on_diagnostics(_msg({"node": "/car1/driver", "sim_time": 99.0}))   # not a plant
    mon.on_diagnostics(_msg("{not json"))
    text = progress_text(mon.latest, mon.namespaces)
    assert text.startswith("/car1 t   1.200 s | /car2 waiting for the plant")
    assert "RTF 0.457x" in text and "99" not in text
    mon.on_diagnostics(_msg({"node": "/car2/plant", "sim_time": 0.75}))
    assert "/car2 t   0.750 s" in progress_text(mon.latest, mon.namespaces)


def test_root_namespace_has_no_label_and_no_rtf_before_the_start():
    text = progress_text({"/plant": {"node": "/plant", "tick": 0, "sim_time": 0.0}}, ["/"])
    assert text.startswith("t   0.000 s") and "RTF" not in text


def test_plant_diagnostics_carry_its_sim_time_and_rtf(rclpy_context):
    """A short in-process run: the plant's own diagnostics give the line its figures."""
    from halfev_ros.config.params import load_config
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.graph.inprocess import InProcessGraph
    from halfev_ros.graph.params import node_parameters

    params = node_parameters(load_config("half_ev"), Scenario.load("paper_2022"),
                             duration=0.02)
    graph = InProcessGraph([("/pp_run", params)], [], context=rclpy_context)
    try:
        failed = graph.spin(wall_limit=120)
        assert not failed, [n.failure for n in failed]
        plant = graph.plants[0]
        diag = plant.guard.diagnostics()
        assert plant.guard.periodic   # lockstep too: the line updates every second
        assert diag["sim_time"] == plant.plant.time > 0
        assert diag["real_time_factor"] > 0
        mon = PlantProgress(["/pp_run"])
        mon.on_diagnostics(_msg(diag))
        text = progress_text(mon.latest, mon.namespaces)
        assert f"/pp_run t {plant.plant.time:7.3f} s" in text
        assert f"RTF {diag['real_time_factor']:5.3f}x" in text
    finally:
        graph.shutdown()


def test_monitor_receives_diagnostics_over_dds_and_closes(rclpy_context):
    import rclpy
    from std_msgs.msg import String
    from halfev_ros.nodes.common import LATCHED_QOS

    node = rclpy.create_node("plant", namespace="/pp_dds", context=rclpy_context)
    pub = node.create_publisher(String, "diagnostics", LATCHED_QOS)
    pub.publish(_msg({"node": "/pp_dds/plant", "sim_time": 3.5, "real_time_factor": 2.0}))
    mon = PlantProgress(["/pp_dds"])
    try:
        text = mon.text()
        end = time.monotonic() + 20
        while "/pp_dds/plant" not in mon.latest and time.monotonic() < end:
            time.sleep(0.05)
            text = mon.text()
        assert text.startswith("/pp_dds t   3.500 s") and "RTF 2.000x" in text
    finally:
        mon.close()
        node.destroy_node()
    mon.close()   # twice: a no-op
