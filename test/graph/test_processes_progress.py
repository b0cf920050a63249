# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The progress line of ``halfev-launch --processes``: each plant's sim time and the RTF,
read from the plants' statuses on ``/diagnostics`` (no tick topic)."""

import time

import pytest

from halfev_ros.graph.progress import PlantProgress, progress_text
from halfev_ros.io import diagnostics as D


def _msg(payload, level=0, message="ok", hardware_id=None):
    """A DiagnosticArray with the status of the node ``payload["node"]``."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    node = payload["node"]
    ns = hardware_id or D.hardware_id(node.rsplit("/", 1)[0])
    status = DiagnosticStatus(level=bytes([level]), name=D.status_name(node), message=message,
                              hardware_id=ns,
                              values=[KeyValue(key=k, value=v) for k, v in D.key_values(payload)])
    return DiagnosticArray(status=[status])


def test_line_shows_each_plants_sim_time_and_the_rtf_from_fed_diagnostics():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    mon = PlantProgress(["/car1", "/car2"])
    mon.on_diagnostics(_msg({"node": "/car1/plant", "tick": 24000, "sim_time": 1.2,
                             "real_time_factor": 0.4567}))
    mon.on_diagnostics(_msg({"node": "/car1/driver", "sim_time": 99.0}))   # not a plant
    # another package's status, and a plant of another graph (namespace), are left out
    mon.on_diagnostics(DiagnosticArray(status=[DiagnosticStatus(name="camera: driver",
                                                                hardware_id="/car2")]))
    mon.on_diagnostics(_msg({"node": "/car9/plant", "sim_time": 7.0}))
    text = progress_text(mon.latest, mon.namespaces)
    assert text.startswith("/car1 t   1.200 s | /car2 waiting for the plant")
    assert "RTF 0.457x" in text and "99" not in text and "/car9/plant" not in mon.latest
    mon.on_diagnostics(_msg({"node": "/car2/plant", "sim_time": 0.75}))
    assert "/car2 t   0.750 s" in progress_text(mon.latest, mon.namespaces)
    assert mon.warnings() == []
    mon.on_diagnostics(_msg({"node": "/car2/speed_pi", "rejected": {"wheel_speed": 2}}, level=1,
                            message="inputs not used as sent: 2 'wheel_speed' rejected"))
    assert mon.warnings() == [("/car2/speed_pi", "WARN",
                               "inputs not used as sent: 2 'wheel_speed' rejected")]


def test_root_namespace_has_no_label_and_no_rtf_before_the_start():
    text = progress_text({"/plant": {"node": "/plant", "tick": 0, "sim_time": 0.0}}, ["/"])
    assert text.startswith("t   0.000 s") and "RTF" not in text


@pytest.mark.graph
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
        status = plant.guard.status()
        assert status.name == "halfev/pp_run/plant" and status.hardware_id == "/pp_run"
        assert status.level == b"\x00" and status.message == "ok"
        values = {kv.key: kv.value for kv in status.values}
        assert float(values["sim_time"]) == plant.plant.time > 0   # exact: repr of the float
        rtf = float(values["real_time_factor"])
        assert rtf > 0 and int(values["tick"]) == plant.tick
        from diagnostic_msgs.msg import DiagnosticArray
        mon = PlantProgress(["/pp_run"])
        mon.on_diagnostics(DiagnosticArray(status=[status]))
        text = progress_text(mon.latest, mon.namespaces)
        assert f"/pp_run t {plant.plant.time:7.3f} s" in text
        assert f"RTF {rtf:5.3f}x" in text
    finally:
        graph.shutdown()


@pytest.mark.graph
def test_monitor_receives_diagnostics_over_dds_and_closes(rclpy_context):
    """Nothing is latched on /diagnostics: the monitor takes the next status a plant sends
    (every second), here sent until it arrives."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    from halfev_ros.nodes.guard import DIAGNOSTICS_QOS

    node = rclpy.create_node("plant", namespace="/pp_dds", context=rclpy_context)
    pub = node.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    msg = _msg({"node": "/pp_dds/plant", "sim_time": 3.5, "real_time_factor": 2.0})
    mon = PlantProgress(["/pp_dds"])
    try:
        text = mon.text()
        end = time.monotonic() + 20
        while "/pp_dds/plant" not in mon.latest and time.monotonic() < end:
            pub.publish(msg)
            time.sleep(0.05)
            text = mon.text()
        assert text.startswith("/pp_dds t   3.500 s") and "RTF 2.000x" in text
    finally:
        mon.close()
        node.destroy_node()
    mon.close()   # twice: a no-op


def test_progress_lines_come_every_ten_seconds_of_wall_time_only():
    import io

    from halfev_ros.graph.progress import LINE_PERIOD, ProgressLines
    now = [100.0]
    out = io.StringIO()
    lines = ProgressLines("halfev-launch", stream=out, clock=lambda: now[0])
    assert LINE_PERIOD == 10.0
    written = []
    for step in range(0, 351):          # 35 s of wall time in 0.1 s polls
        now[0] = 100.0 + step * 0.1
        if lines.write(f"t {step * 0.01:7.3f} s  RTF 0.100x "):
            written.append(round(now[0] - 100.0, 1))
    assert written == [10.0, 20.0, 30.0]
    text = out.getvalue().splitlines()
    assert text[0] == "halfev-launch: progress: t   1.000 s  RTF 0.100x, 10 s wall"
    assert len(text) == 3
    # a late poll (a stalled machine) keeps the grid: the next line is due at 50 s, not 54
    now[0] = 144.0
    assert lines.write("x") and not lines.due()
    now[0] = 149.9
    assert not lines.due()
    now[0] = 150.0
    assert lines.due()


@pytest.mark.graph
def test_in_process_launch_writes_progress_lines_off_a_terminal(ros_env, capfd):
    """A real in-process run with a short line period: lines with the sim time and RTF,
    each one line (no carriage return)."""
    import io

    from halfev_ros.config.params import load_config
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.graph.params import node_parameters
    from halfev_ros.graph.progress import ProgressLines
    from halfev_ros.tools import launch

    # the launcher looks at the run every 0.5 s of wall time: the run outlasts a few looks
    params = node_parameters(load_config("half_ev"), Scenario.load("paper_2022"),
                             duration=2.0)
    out = io.StringIO()
    lines = ProgressLines("halfev-launch", period=0.01, stream=out)   # due whatever the speed
    code = launch.launch_in_process([("/pl_run", params)], [], False, 300, lines=lines)
    assert code == 0
    text = out.getvalue()
    assert "\r" not in text and text.count("\n") >= 1, text
    first = text.splitlines()[0]
    assert first.startswith("halfev-launch: progress: /pl_run t ") and " RTF " in first
    assert "\r" not in capfd.readouterr().err   # no line over itself off a terminal
