# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Robustness: bad input at every entry point, bad topic values, dead nodes, divergence, security.

User errors must give one clear message naming the file or parameter and
what was expected, a non-zero exit status and no traceback; bad messages are
replaced by documented safe values, counted on ``diagnostics`` and the node
keeps running.
"""

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from spinning import spin as _spin

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.inprocess import InProcessGraph
from halfev_ros.graph.params import node_parameters
from halfev_ros.io import bag
from halfev_ros.model.faults import DivergenceError
from halfev_ros.sim import runner as sim
from halfev_ros.tools import bag as bag_cli
from halfev_ros.tools import launch, report
from halfev_ros.tools import sim as sim_tool

GOOD_SCENARIO = """scenario:
  name: t
  initial: {speed_kmh: 60}
  segments:
    - {duration: 0.01, hold_kmh: 60}
"""


def _file(tmp_path, name, text):
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    return str(p)


def _no_traceback(text):
    assert "Traceback" not in text, text


# ---- files and parameters: halfev-sim (in process) --------------------------------------------
SCENARIO_CASES = [
    ("malformed.yaml", "scenario: [\n", ["malformed YAML"]),
    ("binary.yaml", b"\xff\xfe\x00\x81" * 20, ["not a UTF-8 text file"]),
    ("empty.yaml", "", ["top-level 'scenario:'"]),
    ("nosegs.yaml", "scenario: {name: x}\n", ["segments", "non-empty list"]),
    ("noform.yaml", "scenario:\n  segments: [{duration: 1}]\n", ["segment 1", "speed form"]),
    ("nodur.yaml", "scenario:\n  segments: [{hold_kmh: 10}]\n", ["segment 1", "duration"]),
    (
        "negdur.yaml",
        "scenario:\n  segments: [{hold_kmh: 10, duration: -1}]\n",
        ["duration", "> 0"],
    ),
    (
        "type.yaml",
        "scenario:\n  segments: [{duration: 1, hold: fast}]\n",
        ["hold", "finite number", "'fast'"],
    ),
    (
        "key.yaml",
        "scenario:\n  segments: [{duration: 1, hold: 1, colour: red}]\n",
        ["unknown key", "colour"],
    ),
    (
        "road.yaml",
        "scenario:\n  road: lava\n  segments: [{duration: 1, hold: 1}]\n",
        ["road", "lava"],
    ),
    (
        "vehicle.yaml",
        "scenario:\n  vehicle: rocket\n  segments: [{duration: 1, hold: 1}]\n",
        ["vehicle", "rocket"],
    ),
    (
        "event.yaml",
        "scenario:\n  segments: [{duration: 1, hold: 1}]\n  events: [{fault: dc_sag, at: 0.1}]\n",
        ["event 1", "voltage"],
    ),
]


@pytest.mark.parametrize("name, text, words", SCENARIO_CASES, ids=[c[0] for c in SCENARIO_CASES])
def test_bad_scenario_files_are_refused_by_the_offline_runner(tmp_path, capsys, name, text, words):
    path = _file(tmp_path, name, text)
    code = sim_tool.main(["--scenario", path, "--duration", "0.01"])
    err = capsys.readouterr().err
    assert code == 2 and path in err, err
    for w in words:
        assert w in err, err
    _no_traceback(err)


def test_bad_drive_cycle_csv_names_file_and_line(tmp_path, capsys):
    csv = _file(tmp_path, "c.csv", "time_s,speed_mps\n0,1\n1,fast\n")
    path = _file(tmp_path, "s.yaml", f"scenario:\n  segments: [{{cycle: {csv}}}]\n")
    assert sim_tool.main(["--scenario", path]) == 2
    err = capsys.readouterr().err
    assert "c.csv:3" in err and "fast" in err
    _no_traceback(err)


PARAM_CASES = [
    ("plant.mass=-1", ["mass", "> 0 kg", "-1"]),
    ("plant.phase_inductance=0", ["phase_inductance", "> 0 H"]),
    ("plant.dc_voltage=0", ["dc_voltage", "> 0 V"]),
    ("plant.wheel_radius=0", ["wheel_radius", "> 0 m"]),
    ("plant.integration_step=-0.00001", ["integration_step", "> 0 s"]),
    ("plant.speed_loop_rate=3000", ["integer multiple", "3000"]),
    ("plant.current_loop_rate=-10", ["current_loop_rate", "> 0 Hz"]),
    ("plant.mass=heavy", ["mass", "must be a number", "'heavy'"]),
    ("plant.tire_model=slick", ["tire_model", "slick"]),
    ("plant.colour=red", ["colour", "unknown parameter"]),
    ("rocket.mass=1", ["unknown node", "rocket"]),
    ("speed_pi.kp=-1", ["kp", ">= 0"]),
    ("commutation.phase_inductance=0", ["commutation", "phase_inductance", "> 0 H"]),
    ("commutation.overlap=1", ["commutation", "overlap", "true or false"]),
]


@pytest.mark.parametrize("item, words", PARAM_CASES, ids=[c[0] for c in PARAM_CASES])
def test_bad_parameters_are_refused_by_the_offline_runner(capsys, item, words):
    code = sim_tool.main(["--scenario", "short_test", "--duration", "0.01", "--set", item])
    err = capsys.readouterr().err
    assert code == 2
    for w in words:
        assert w in err, err
    _no_traceback(err)


def test_params_file_errors_name_the_file(tmp_path, capsys):
    for text, words in (
        ("plant: [\n", ["malformed YAML"]),
        ("plant:\n  ros__parameters: {mass: -3.0}\n", ["mass", "> 0"]),
        ("car:\n  ros__parameters: {mass: 3.0}\n", ["section 'car' names no node"]),
        ("- 1\n- 2\n", ["mapping of node sections"]),
    ):
        path = _file(tmp_path, "p.yaml", text)
        assert sim_tool.main(["--scenario", "short_test", "--params", path]) == 2
        err = capsys.readouterr().err
        assert path in err
        for w in words:
            assert w in err, err
        _no_traceback(err)
    assert (
        sim_tool.main(["--scenario", "short_test", "--params", str(tmp_path / "none.yaml")]) == 2
    )
    assert "no such file" in capsys.readouterr().err


def test_integer_for_a_double_is_accepted_in_files(tmp_path):
    path = _file(tmp_path, "p.yaml", "plant:\n  ros__parameters: {mass: 650}\n")
    cfg = load_config("half_ev", extra_files=[path])
    assert cfg["plant"]["mass"] == 650.0 and isinstance(cfg["plant"]["mass"], float)


def test_launch_refuses_bad_input_before_starting(tmp_path, capsys):
    bad = _file(tmp_path, "bad.yaml", "plant: [\n")
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "x").write_text("x")
    for argv, words in (
        (["--params", bad], ["malformed YAML", bad]),
        (["--mode", "paced", "--rate", "-1"], ["--rate", "positive"]),
        (["--duration", "0"], ["--duration"]),
        (["--vehicle", "rocket"], ["vehicle 'rocket'"]),
        (["--record", str(busy)], ["not empty"]),
        (["--set", "plant.mass=-1"], ["mass"]),
    ):
        assert launch.main(["--scenario", "short_test", *argv]) == 2
        err = capsys.readouterr().err
        for w in words:
            assert w in err, err
        _no_traceback(err)


def test_report_and_bag_tools_on_bad_paths(tmp_path, capsys):
    missing = str(tmp_path / "nope")
    assert report.main([missing]) == 2
    assert bag_cli.main(["info", missing]) != 0
    assert bag_cli.main(["info", str(tmp_path)]) != 0
    err = capsys.readouterr().err
    assert missing in err
    _no_traceback(err)


def test_bag_tool_on_a_file_that_is_not_mcap(tmp_path, capsys):
    junk = _file(tmp_path, "junk.mcap", b"\x00" * 64)
    assert bag_cli.main(["info", junk]) != 0
    _no_traceback(capsys.readouterr().err)


# ---- each node started alone ----------------------------------------------------------------
def _node(node, args, env):
    return subprocess.Popen(
        [sys.executable, "-m", f"halfev_ros.nodes.{node}", "--ros-args", *args],
        env=dict(env, PYTHONFAULTHANDLER="1"),   # a node that hangs shows where, on SIGABRT
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _communicate(proc, timeout):
    """``proc.communicate()``; a node still running after ``timeout`` s is sent SIGABRT and
    the test fails showing its threads' stacks (faulthandler)."""
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        _, err = proc.communicate(timeout=30)
        pytest.fail(f"{' '.join(proc.args[2:])} did not exit in {timeout:g} s; its "
                    f"threads:\n{err[-6000:]}")


@pytest.mark.graph
def test_nodes_started_alone_refuse_bad_parameters(tmp_path, ros_env):
    ros_env["PYTHONPATH"] = os.pathsep.join(
        p for p in (os.getcwd(), ros_env.get("PYTHONPATH")) if p
    )
    pwned = tmp_path / "pwned"
    malformed = _file(tmp_path, "malformed.yaml", "plant: [\n")
    binary = _file(tmp_path, "binary.yaml", b"\xff\xfe\x00\x81" * 20)
    as_int = _file(
        tmp_path, "int.yaml", "/**:\n  ros__parameters: {mass: 600, scenario: short_test}\n"
    )
    cases = [
        ("plant", ["-p", "mass:=-1.0"], 2, ["mass must be > 0 kg, got -1.0"]),
        ("plant", ["-p", "mass:=heavy"], 2, ["mass must be a number [kg], got 'heavy'"]),
        ("plant", ["-p", "phase_inductance:=0.0"], 2, ["phase_inductance must be > 0 H"]),
        # the scenario is loaded by configure: autostart brings the node up on its own
        ("plant", ["-p", "scenario:=nowhere", "-p", "autostart:=true"], 2,
         ["scenario 'nowhere': unknown"]),
        ("plant", ["--params-file", malformed], 2, [malformed, "malformed YAML"]),
        (
            "current_pi",
            ["--params-file", str(tmp_path / "none.yaml")],
            2,
            ["none.yaml", "no such file"],
        ),
        ("commutation", ["--params-file", binary], 2, [binary, "not a UTF-8"]),
        ("speed_pi", ["-p", "speed_loop_rate:=3000.0"], 2, ["integer multiple"]),
        ("current_pi", ["-p", "duty_limit:=1.5"], 2, ["duty_limit must be <= 1.0"]),
        ("driver", ["-p", f"scenario:=x; touch {pwned}", "-p", "autostart:=true"], 2,
         ["no such file"]),
        ("plant", ["-p", f"scenario:=$(touch {pwned})", "-p", "autostart:=true"], 2,
         ["no such file"]),
        ("plant", ["--bogus-flag"], 2, ["unknown ROS arguments"]),
        # an integer for a double in a params file is accepted: the plant then runs into its
        # start timeout (no controllers), which names the missing topics
        (
            "plant",
            ["--params-file", as_int, "-p", "start_timeout:=0.3", "-r", "__ns:=/int_check",
             "-p", "autostart:=true"],
            1,
            ["lockstep start", "/int_check/gates"],
        ),
    ]
    procs = [(c, _node(c[0], c[1], ros_env)) for c in cases]
    for (node, args, code, words), p in procs:
        out, err = _communicate(p, 120)
        assert p.returncode == code, (node, args, err[-2000:])
        for w in words:
            assert w in err, (node, args, err[-2000:])
        _no_traceback(err)
    assert not pwned.exists()


# ---- topic values -----------------------------------------------------------------------------
def _up(node):
    """A node fed by hand: configured, and active (a plant: its start handshake runs; a
    controller: what activation does once its outputs have their readers)."""
    node.trigger_configure()
    if node.get_name() == "plant":
        node.trigger_activate()
    else:
        node.active = True
    return node


def _probe(context, ns, name="probe"):
    import rclpy
    from rclpy.experimental import EventsExecutor

    node = rclpy.create_node(name, namespace=ns, context=context)
    ex = EventsExecutor(context=context)
    ex.add_node(node)
    return node, ex


def _diag_listener(probe, node_fqn):
    """The statuses of node ``node_fqn`` on /diagnostics, as they arrive: dicts with
    ``level`` (int), ``message``, ``hardware_id`` and the key-values read back."""
    from diagnostic_msgs.msg import DiagnosticArray

    from halfev_ros.io import diagnostics as D
    from halfev_ros.nodes.guard import DIAGNOSTICS_QOS

    seen = []

    def on_array(msg):
        for st in msg.status:
            if st.name == D.status_name(node_fqn):
                seen.append(dict(D.unflatten((kv.key, kv.value) for kv in st.values),
                                 level=st.level[0], message=st.message,
                                 hardware_id=st.hardware_id))

    probe.create_subscription(DiagnosticArray, "/diagnostics", on_array, DIAGNOSTICS_QOS)
    return seen


@pytest.mark.graph
def test_commutation_rejects_bad_hall_and_duty_and_keeps_running(rclpy_context):
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

    from halfev_ros.nodes.commutation import CommutationNode
    from halfev_ros.nodes.qos import TICK_QOS

    node = _up(CommutationNode(
        context=rclpy_context,
        namespace="/rb_com",
        parameter_overrides=[
            Parameter("mode", value="paced"),
            Parameter("input_validity", value=1e6),
        ],
    ))
    probe, ex = _probe(rclpy_context, "/rb_com")
    ex.add_node(node)
    try:
        gates = []
        probe.create_subscription(
            Float64MultiArray, "gates", lambda m: gates.append(list(m.data)), TICK_QOS
        )
        diags = _diag_listener(probe, "/rb_com/commutation")
        hall = probe.create_publisher(UInt8MultiArray, "hall", TICK_QOS)
        duty = probe.create_publisher(Float64, "duty", TICK_QOS)
        assert _spin(
            ex,
            10,
            lambda: (
                hall.get_subscription_count()
                and duty.get_subscription_count()
                and probe.count_publishers("gates")
            ),
        )
        _spin(ex, 0.3)
        for u in (float("nan"), 1.5, float("-inf"), 0.5):
            duty.publish(Float64(data=u))
        _spin(ex, 0.3)
        for h in ([1, 1, 1], [0, 0, 0], [2, 0, 0], [1, 0], [1, 0, 0]):
            hall.publish(UInt8MultiArray(data=h))
        assert _spin(ex, 10, lambda: len(gates) == 5)
        assert all(g == [0.0] * 6 for g in gates[:4])  # invalid or malformed Hall: switches off
        assert gates[4] == [0.75, 0.25, 0.0, 0.25, 0.75, 0.0]  # sector 1 (A high, B low), u = 0.5
        # NaN is the open-bridge command, taken as sent; 1.5 and -inf are rejected
        assert _spin(ex, 5, lambda: diags and diags[-1].get("rejected") == {"duty": 2, "hall": 4})
        last = diags[-1]
        assert last["node"] == "/rb_com/commutation" and last["hardware_id"] == "/rb_com"
        assert last["level"] == 1 and last["message"] == (
            "inputs not used as sent: 2 'duty' rejected, 4 'hall' rejected")
        assert not node.finished
    finally:
        ex.remove_node(node)
        node.destroy_node()
        probe.destroy_node()


@pytest.mark.graph
def test_lockstep_rejection_keeps_the_pairing(rclpy_context):
    from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

    from halfev_ros.nodes.commutation import CommutationNode
    from halfev_ros.nodes.qos import TICK_QOS

    node = _up(CommutationNode(context=rclpy_context, namespace="/rb_lock"))
    probe, ex = _probe(rclpy_context, "/rb_lock")
    ex.add_node(node)
    try:
        gates = []
        probe.create_subscription(
            Float64MultiArray, "gates", lambda m: gates.append(list(m.data)), TICK_QOS
        )
        hall = probe.create_publisher(UInt8MultiArray, "hall", TICK_QOS)
        duty = probe.create_publisher(Float64, "duty", TICK_QOS)
        assert _spin(
            ex,
            10,
            lambda: (
                hall.get_subscription_count()
                and duty.get_subscription_count()
                and probe.count_publishers("gates")
            ),
        )
        _spin(ex, 0.3)
        for h, u in (
            ([1, 0, 0], 0.5),
            ([1, 0, 0, 1], 0.5),
            ([1, 0, 0], float("nan")),
            ([1, 1, 0], 0.2),
        ):
            hall.publish(UInt8MultiArray(data=h))
            duty.publish(Float64(data=u))
        assert _spin(ex, 10, lambda: len(gates) == 4)
        assert gates[0] == [0.75, 0.25, 0.0, 0.25, 0.75, 0.0]  # sector 1, u = 0.5
        assert gates[1] == [0.0] * 6  # malformed Hall -> 000
        assert gates[2] == [0.0] * 6  # NaN duty: the open-bridge command, every switch off
        assert gates[3] == pytest.approx(
            [0.6, 0.0, 0.4, 0.4, 0.0, 0.6]
        )  # sector 2, u = 0.2: still paired
        assert node.guard.rejected == {"hall": 1}
    finally:
        ex.remove_node(node)
        node.destroy_node()
        probe.destroy_node()


@pytest.mark.graph
def test_overlap_commutation_pairs_three_inputs_and_rejects_bad_currents(rclpy_context):
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

    from halfev_ros.nodes.commutation import CommutationNode
    from halfev_ros.nodes.qos import TICK_QOS

    node = _up(CommutationNode(context=rclpy_context, namespace="/rb_overlap",
                               parameter_overrides=[Parameter("overlap", value=True)]))
    probe, ex = _probe(rclpy_context, "/rb_overlap")
    ex.add_node(node)
    try:
        gates = []
        probe.create_subscription(
            Float64MultiArray, "gates", lambda m: gates.append(list(m.data)), TICK_QOS
        )
        hall = probe.create_publisher(UInt8MultiArray, "hall", TICK_QOS)
        duty = probe.create_publisher(Float64, "duty", TICK_QOS)
        currents = probe.create_publisher(Float64MultiArray, "phase_currents", TICK_QOS)
        assert _spin(ex, 10, lambda: (hall.get_subscription_count()
                                      and duty.get_subscription_count()
                                      and currents.get_subscription_count()
                                      and probe.count_publishers("gates")))
        _spin(ex, 0.3)
        hall.publish(UInt8MultiArray(data=[1, 0, 0]))
        duty.publish(Float64(data=0.5))
        _spin(ex, 0.3)
        assert gates == [] and node._missing() == ("phase_currents", "plant")
        for i in ([1.0, -1.0, 0.0], [float("nan"), 0.0, 0.0], [1.0, -1.0]):
            currents.publish(Float64MultiArray(data=i))
        for h, u in (([1, 0, 0], 0.5), ([1, 1, 0], 0.2)):
            hall.publish(UInt8MultiArray(data=h))
            duty.publish(Float64(data=u))
        assert _spin(ex, 10, lambda: len(gates) == 3)
        # no speed estimate yet (no electrical period of Hall edges): the six-step table
        assert gates[0] == gates[1] == [0.75, 0.25, 0.0, 0.25, 0.75, 0.0]  # sector 1, u = 0.5
        assert gates[2] == pytest.approx([0.6, 0.0, 0.4, 0.4, 0.0, 0.6])  # sector 2: paired
        assert node.guard.rejected == {"phase_currents": 2}
    finally:
        ex.remove_node(node)
        node.destroy_node()
        probe.destroy_node()


@pytest.mark.graph
def test_current_pi_rejects_bad_currents_and_reference(rclpy_context):
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

    from halfev_ros.nodes.current_pi import CurrentPINode
    from halfev_ros.nodes.qos import TICK_QOS

    node = _up(CurrentPINode(
        context=rclpy_context,
        namespace="/rb_cpi",
        parameter_overrides=[
            Parameter("mode", value="paced"),
            Parameter("input_validity", value=1e6),
        ],
    ))
    probe, ex = _probe(rclpy_context, "/rb_cpi")
    ex.add_node(node)
    try:
        duty = []
        probe.create_subscription(Float64, "duty", lambda m: duty.append(m.data), TICK_QOS)
        hall = probe.create_publisher(UInt8MultiArray, "hall", TICK_QOS)
        cur = probe.create_publisher(Float64MultiArray, "phase_currents", TICK_QOS)
        ref = probe.create_publisher(Float64, "current_ref", TICK_QOS)
        assert _spin(
            ex,
            10,
            lambda: (
                hall.get_subscription_count()
                and cur.get_subscription_count()
                and ref.get_subscription_count()
                and probe.count_publishers("duty")
            ),
        )
        _spin(ex, 0.3)
        ref.publish(Float64(data=float("inf")))
        hall.publish(UInt8MultiArray(data=[1, 0, 0]))
        _spin(ex, 0.2)
        for c in ([float("nan"), 0.0, 0.0], [1.0, 2.0], [1.0, -1.0, 0.0]):
            cur.publish(Float64MultiArray(data=c))
        assert _spin(ex, 10, lambda: len(duty) == 3)
        assert all(math.isfinite(u) and abs(u) <= 1.0 for u in duty)
        assert node.guard.rejected == {"current_ref": 1, "phase_currents": 2}
        assert node.i_ref == 0.0
    finally:
        ex.remove_node(node)
        node.destroy_node()
        probe.destroy_node()


def _paced_plant(context, ns, **extra):
    from rclpy.parameter import Parameter

    from halfev_ros.nodes.plant import PlantNode

    values = {
        "scenario": "short_test",
        "mode": "paced",
        "rate": 0.05,
        "duration": 0.2,
        "start_timeout": 0.2,
    }
    values.update(extra)
    return _up(PlantNode(
        context=context,
        namespace=ns,
        parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
    ))


@pytest.mark.graph
def test_plant_rejects_unsafe_gates_and_keeps_running(rclpy_context):
    from std_msgs.msg import Float64MultiArray

    from halfev_ros.nodes.qos import TICK_QOS

    # a run long enough (100 s of wall time at most) that a loaded machine's slow start
    # does not end it before the gates arrive
    node = _paced_plant(rclpy_context, "/rb_gates", publish_clock=False, duration=5.0)
    probe, ex = _probe(rclpy_context, "/rb_gates")
    ex.add_node(node)
    try:
        diags = _diag_listener(probe, "/rb_gates/plant")
        pub = probe.create_publisher(Float64MultiArray, "gates", TICK_QOS)
        assert _spin(ex, 10, lambda: node.started and pub.get_subscription_count())
        _spin(ex, 0.2)
        for g in (
            [float("nan")] + [0.0] * 5,
            [1.5] + [0.0] * 5,
            [0.7, 0, 0, 0.7, 0, 0],
            [0.5] * 5,
            [0.75, 0, 0, 0, 0.25, 0],
        ):
            pub.publish(Float64MultiArray(data=g))
        assert _spin(ex, 10, lambda: node.guard.rejected.get("gates") == 4)
        assert list(node.gates) == [0.75, 0, 0, 0, 0.25, 0]  # the valid one is applied
        assert _spin(ex, 5, lambda: diags and diags[-1].get("rejected", {}).get("gates") == 4)
        assert diags[-1]["level"] == 1 and "4 'gates' rejected" in diags[-1]["message"]
        assert not node.finished and node.tick > 0
    finally:
        ex.remove_node(node)
        node.destroy_node()
        probe.destroy_node()


@pytest.mark.graph
def test_runtime_parameter_changes_to_invalid_values_are_refused(rclpy_context):
    from rclpy.parameter import Parameter

    from halfev_ros.nodes.commutation import CommutationNode
    from halfev_ros.nodes.current_pi import CurrentPINode

    plant = _paced_plant(rclpy_context, "/rb_params", publish_clock=False)
    cpi = _up(CurrentPINode(context=rclpy_context, namespace="/rb_params"))
    com = _up(CommutationNode(context=rclpy_context, namespace="/rb_params"))
    try:
        for node, name, value, words in (
            (
                plant,
                "rate",
                -1.0,
                ["rate", "out of range"],
            ),  # the descriptor range, checked by rclpy
            (plant, "rate", 5000.0, ["rate", "out of range"]),
            (plant, "fault_current_gain", 20.0, ["fault_current_gain", "out of range"]),
            (plant, "fault_hall", "broken", ["fault_hall", "broken"]),
            (plant, "mass", 700.0, ["mass"]),  # structural: read-only
            (
                plant,
                "rate",
                2,
                ["Wrong parameter type"],
            ),  # an integer for a double at run time (rclpy)
            (cpi, "duty_limit", 2.0, ["duty_limit", "out of range"]),
            (cpi, "kp", float("nan"), ["kp", "nan"]),
            (com, "input_timeout", 0.0, ["input_timeout", "out of range"]),
        ):
            res = node.set_parameters([Parameter(name, value=value)])[0]
            assert not res.successful, (name, value)
            for w in words:
                assert w in res.reason, res.reason
        assert plant.set_parameters([Parameter("rate", value=0.1)])[0].successful
        assert (
            cpi.set_parameters([Parameter("kp", value=0.02)])[0].successful and cpi.pi.p[0] == 0.02
        )
    finally:
        for n in (plant, cpi, com):
            n.destroy_node()


# ---- faults of the graph ----------------------------------------------------------------------
@pytest.mark.graph
def test_paced_plant_opens_the_switches_when_commands_stop(rclpy_context):
    """A commutation that stops answering: within two current-loop periods every switch opens."""
    from std_msgs.msg import Float64MultiArray, UInt8MultiArray

    from halfev_ros.model.control.commutation import decode_gates
    from halfev_ros.nodes.qos import TICK_QOS

    node = _paced_plant(
        rclpy_context, "/rb_failsafe", duration=0.1, rate=0.02, publish_clock=False
    )
    probe, ex = _probe(rclpy_context, "/rb_failsafe", "fake_commutation")
    ex.add_node(node)
    try:
        pub = probe.create_publisher(Float64MultiArray, "gates", TICK_QOS)
        answered = []
        g = np.zeros(6)

        def on_hall(msg):
            if len(answered) < 300:  # then this "commutation" dies
                code = msg.data[0] * 4 + msg.data[1] * 2 + msg.data[2]
                decode_gates(code, 0.2, g)
                pub.publish(Float64MultiArray(data=g.tolist()))
                answered.append(node.tick)

        probe.create_subscription(UInt8MultiArray, "hall", on_hall, TICK_QOS)
        assert _spin(ex, 120, lambda: node.finished)
        assert len(answered) == 300
        last_command_tick = node.gates_tick
        # every entry into the fail-safe is on the status, none left out; the last: the outage
        status = node.guard.status()
        values = {kv.key: kv.value for kv in status.values}
        entries = [int(t) for t in values["failsafe_entry_ticks"].split()]
        assert entries == node.paced.entry_ticks and len(entries) == node.paced.failsafe_entries
        assert entries, values
        opened_at = entries[-1]
        assert opened_at - last_command_tick <= 3  # the held command, then two missing ones
        assert node.failsafe_ticks >= node.n_ticks - opened_at
        # with the switches open and the back-EMF below Vdc, the currents die out
        assert np.all(np.abs(node.plant.y[:3]) < 1e-9)
        # most of the run after the start-up ran fail-safe: more than failsafe_error_share
        assert node.exit_code == 1 and "ran fail-safe after the start-up" in node.failure
        assert status.level == b"\x02" and status.message == node.failure
    finally:
        ex.remove_node(node)
        node.destroy_node()
        probe.destroy_node()


# a tiny inductance with a step of a whole current-loop period: RK4 is unstable (h R / L = 10)
UNSTABLE = {"plant": {"phase_inductance": 1e-6, "integration_step": 1e-4}}


def test_divergence_stops_the_offline_run_with_a_diagnostic(capsys):
    sc = Scenario.load("short_test")
    cfg = load_config("half_ev", UNSTABLE)
    with pytest.raises(DivergenceError) as err:
        sim.run(cfg, sc, duration=0.05)
    assert "tick 10" in str(err.value) and "phase current" in str(err.value)
    assert (
        sim_tool.main(
            [
                "--scenario",
                "short_test",
                "--duration",
                "0.05",
                "--set",
                "plant.phase_inductance=0.000001",
                "--set",
                "plant.integration_step=0.0001",
            ]
        )
        == 1
    )
    out = capsys.readouterr()
    assert "diverged" in out.err and "integration_step" in out.err
    _no_traceback(out.err)


@pytest.mark.graph
def test_divergence_stops_the_graph_at_the_same_tick(rclpy_context):
    """The plant checks the state before publishing a speed-loop tick: nothing diverged goes
    out."""
    sc = Scenario.load("short_test")
    cfg = load_config("half_ev", UNSTABLE)
    params = node_parameters(cfg, sc, duration=0.05)
    graph = InProcessGraph([("/rb_diverge", params)], [], context=rclpy_context)
    try:
        failed = graph.spin(wall_limit=60)
        plant = graph.plants[0]
        assert failed == [plant]
        assert "numerical divergence at tick 10" in plant.failure
        assert "phase current" in plant.failure
        assert plant.tick == 10
    finally:
        graph.shutdown()


def _children(pid):
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            return [int(x) for x in fh.read().split()]
    except OSError:
        return []


def _cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _environ(pid):
    with open(f"/proc/{pid}/environ", "rb") as fh:
        return dict(item.split(b"=", 1) for item in fh.read().split(b"\0") if b"=" in item)


@pytest.mark.graph
def test_killed_controller_is_named_and_the_bag_stays_readable(tmp_path, ros_env):
    import threading

    out = tmp_path / "bag"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "halfev_ros.tools.launch",
            "--scenario",
            "paper_2022",   # long enough for 3 s (short_test is 1.5 s)
            "--duration",
            "3.0",
            "--processes",
            "--record",
            str(out),
            "--wall-limit",
            "200",
        ],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 120
        while (
            time.monotonic() < deadline
            and proc.poll() is None
            and not any("starting lockstep run" in ln for ln in lines)
        ):
            time.sleep(0.1)
        time.sleep(1.0)  # the run is going
        children = _children(proc.pid)
        victims = [c for c in children if "speed_pi" in _cmdline(c)]
        assert len(victims) == 1, [_cmdline(c) for c in children]
        # every child got the loopback discovery range from the launcher
        for c in children:
            assert _environ(c).get(b"ROS_AUTOMATIC_DISCOVERY_RANGE") == b"LOCALHOST"
        os.kill(victims[0], signal.SIGKILL)
        proc.wait(timeout=120)
        reader.join(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = "".join(lines)
    assert proc.returncode == 1, err[-3000:]
    assert "node(s) died: /speed_pi (exit -9)" in err, err[-3000:]
    hall = bag.read_arrays(str(out), "/hall")  # the recorder closed the bag: it opens
    assert 0 < hall.data.shape[0] < 30000
    assert bag.read_arrays(str(out), "/gates").data.shape[0] > 0


# ---- security -----------------------------------------------------------------------------------
def _sockets(pid):
    """(kind, local address, port) of every socket of process ``pid``."""
    import socket as s
    import struct

    table = {}
    for proto in ("udp", "udp6", "tcp", "tcp6", "raw", "raw6"):
        try:
            with open(f"/proc/{pid}/net/{proto}") as fh:
                lines = fh.read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            ip, port = f[1].split(":")
            addr = s.inet_ntoa(struct.pack("<I", int(ip, 16))) if len(ip) == 8 else ip
            table[f[9]] = (proto, addr, int(port, 16))
    out = []
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            out.append(table.get(link[8:-1], ("other", None, None)))
    return out


LOOPBACK_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="loopback_only" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>loopback_udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


@pytest.mark.graph
def test_node_process_opens_only_dds_udp_sockets(tmp_path, ros_env):
    """No TCP, no raw sockets; with the loopback profile of docs/robustness.md every DDS port
    (7400 + 250 * domain and up) is bound to 127.0.0.1."""
    ros_env["PYTHONPATH"] = os.pathsep.join(
        p for p in (os.getcwd(), ros_env.get("PYTHONPATH")) if p
    )
    plain = _node("commutation", [], ros_env)
    env = dict(ros_env, FASTDDS_DEFAULT_PROFILES_FILE=_file(tmp_path, "lo.xml", LOOPBACK_PROFILE))
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    strict = _node("commutation", [], env)
    try:
        time.sleep(1.0)
        deadline = time.monotonic() + 60
        socks = {}
        while time.monotonic() < deadline:
            socks = {p: _sockets(p.pid) for p in (plain, strict)}
            if all(any(k == "udp" for k, _, _ in v) for v in socks.values()):
                break
            time.sleep(0.2)
        domain = int(ros_env["ROS_DOMAIN_ID"])
        base = 7400 + 250 * domain
        for p, found in socks.items():
            kinds = {k for k, _, _ in found}
            assert kinds <= {"udp", "udp6", "other"}, found  # 'other': unix / netlink sockets
            for kind, addr, port in found:
                if kind == "udp" and base <= port < base + 250:
                    if p is strict:
                        assert addr == "127.0.0.1", found
                    else:
                        assert addr in ("127.0.0.1", "0.0.0.0"), found
        assert any(k == "udp" and base <= port < base + 250 for k, _, port in socks[strict])
    finally:
        for p in (plain, strict):
            p.send_signal(signal.SIGINT)
        for p in (plain, strict):
            _communicate(p, 30)


def test_scenario_path_is_never_run_by_a_shell(tmp_path, capsys):
    target = tmp_path / "pwned"
    for path in (f"x; touch {target}", f"$(touch {target}).yaml", f"`touch {target}`/a.yaml"):
        assert sim_tool.main(["--scenario", path]) == 2
        err = capsys.readouterr().err
        assert "no such file" in err and path in err
        assert launch.main(["--scenario", path]) == 2
    assert not target.exists()
