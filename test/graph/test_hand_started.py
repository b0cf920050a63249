# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Nodes started one by one, the way a ROS user's own launch file starts them.

Each shipped params file reaches its nodes in any namespace (read back through
the parameter services), and a graph wired by hand from ``config/half_ev.yaml``
and the scenario records the bag ``halfev-launch`` records, bit for bit: each
node derives its feedforward gain, initial integrals and steady start itself.
"""

import os
import signal
import subprocess
import time

import pytest
from conftest import node_executable, tool

from halfev_ros.config.derived import DERIVED
from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.params import node_parameters
from halfev_ros.io import bag
from halfev_ros.resources import config_dir

pytestmark = pytest.mark.graph  # every test here starts ROS nodes or processes

LIB = os.path.dirname(node_executable("plant"))
NS = "/car9"
SHIPPED = ("half_ev", "half_ev_peak", "three_wheeler", "bldc_drive_paper2")
START_TIMEOUT = 240.0   # s: node processes start slowly on a loaded machine
RUN_S = 0.05            # s of sim time of the by-hand and launched runs
# Topics of a run that are not its data: node parameters, statuses, lifecycle events.
NOT_DATA = ("/parameter_events", "/diagnostics", "/rosout")


def _stop(procs, timeout=60.0):
    """SIGINT every process, then wait; returns their output (a process still running after
    ``timeout`` is killed, and its output says so)."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    out = []
    for proc in procs:
        try:
            out.append(proc.communicate(timeout=timeout)[0])
        except subprocess.TimeoutExpired:
            proc.kill()
            out.append(proc.communicate()[0] + f"\n(killed: still running {timeout:g} s "
                       "after SIGINT)")
    return out


def _start(node, args, env):
    return subprocess.Popen([os.path.join(LIB, node), "--ros-args", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _get_parameters(context, fqn, names, deadline):
    """Values of ``names`` of node ``fqn``, read through its get_parameters service."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import parameter_value_to_python
    node = Node("param_reader", context=context, start_parameter_services=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = node.create_client(GetParameters, f"{fqn}/get_parameters")
        while not client.wait_for_service(timeout_sec=1.0):
            assert time.monotonic() < deadline, f"{fqn}: no parameter service"
        # a request sent before the server has matched this client's response reader gets
        # no answer (its response is not delivered): asked again until the deadline
        for _ in range(6):
            future = client.call_async(GetParameters.Request(names=list(names)))
            executor.spin_until_future_complete(future, timeout_sec=10.0)
            if future.done():
                break
        assert future.done(), f"{fqn}: get_parameters did not answer"
        values = (parameter_value_to_python(v) for v in future.result().values)
        return dict(zip(names, values, strict=True))
    finally:
        executor.remove_node(node)
        node.destroy_node()


@pytest.mark.parametrize("vehicle", SHIPPED)
def test_shipped_params_file_reaches_its_nodes_in_a_namespace(vehicle, ros_env,
                                                              rclpy_context):
    """``<node> --ros-args -r __ns:=/car9 --params-file config/<vehicle>.yaml``: every
    parameter of the node's sections arrives, as our loader reads the file for /car9."""
    import yaml
    path = os.path.join(config_dir(), vehicle + ".yaml")
    with open(path, encoding="utf-8") as fh:
        sections = yaml.safe_load(fh)
    nodes = sorted({key.rsplit("/", 1)[-1] for key in sections if key != "/**"})
    config = load_config(path, namespace=NS)
    procs = {node: _start(node, ["-r", f"__ns:={NS}", "--params-file", path], ros_env)
             for node in nodes}
    try:
        deadline = time.monotonic() + START_TIMEOUT
        for node in nodes:
            # every key the file holds for the node (its section, whatever the key's form)
            own = {k for key, sec in sections.items()
                   if key == "/**" or key.rsplit("/", 1)[-1] == node
                   for k in sec["ros__parameters"] if k in config[node]}
            got = _get_parameters(rclpy_context, f"{NS}/{node}", sorted(own), deadline)
            assert got == {k: config[node][k] for k in own}, (vehicle, node)
            assert all(procs[n].poll() is None for n in nodes), (vehicle, node)
    finally:
        outputs = _stop(list(procs.values()))
    assert all("Traceback" not in out for out in outputs), outputs
    if vehicle == "half_ev":   # the README's example: the vehicle-speed feedback arrives
        assert config["speed_pi"]["feedback"] == "vehicle"
    if vehicle == "three_wheeler":
        assert config["plant"]["vehicle_layout"] == "three_wheeler"
        assert config["plant"]["mass"] == 300.0


def _data(path):
    """{topic: [(log time, CDR bytes)]} of the data topics of a bag."""
    out = {}
    for topic, _, t_ns, data in bag.read_raw(path):
        if topic in NOT_DATA or topic.endswith("/transition_event"):
            continue
        out.setdefault(topic, []).append((t_ns, bytes(data)))
    return out


def _same_message(a, b):
    """Equal (log time, CDR bytes), up to the trailing alignment padding (zero bytes, at most
    7) a message gets when it crosses a process boundary and not when passed in-process."""
    (ta, da), (tb, db) = a, b
    short, long_ = sorted((da, db), key=len)
    return (ta == tb and long_[:len(short)] == short and len(long_) - len(short) < 8
            and not any(long_[len(short):]))


# A user's second params file over the shipped one: the overlap law and traction control on,
# which change other nodes' wiring (machine constants, reference topics, start readers).
OVERLAY = """\
/**/commutation:
  ros__parameters:
    overlap: true
/**/traction:
  ros__parameters:
    enabled: true
"""


@pytest.mark.timeout(2 * START_TIMEOUT + 120)   # two graphs, process starts on a loaded machine
@pytest.mark.parametrize("overlay", [False, True], ids=["shipped", "overlap_traction"])
def test_nodes_started_by_hand_record_the_launch_bag(tmp_path, ros_env, rclpy_context, overlay):
    """plant, driver, speed_pi, current_pi, commutation (and traction) and the recorder as
    separate processes with the shipped ``config/half_ev.yaml`` (and a user's file over it)
    and the scenario, nothing derived by hand: the recorded data equal ``halfev-launch``'s
    bit for bit (tick 0 included: the speed PI's feedforward gain and initial integral, the
    current PI's initial integral and the plant's steady start are each node's own, and so
    are the wiring the overlap law and traction control change)."""
    cfg = os.path.join(config_dir(), "half_ev.yaml")
    files = ["--params-file", cfg]
    if overlay:
        extra = tmp_path / "mine.yaml"
        extra.write_text(OVERLAY)
        files += ["--params-file", str(extra)]
    hand = tmp_path / "hand"
    common = files + ["-p", "autostart:=true", "-p", "extra_subscribers:=1"]
    scenario = ["-p", "scenario:=short_test"]
    recorder = _start("recorder", ["-p", f"output:={hand}"], ros_env)
    controllers = ("driver", "speed_pi", "current_pi", "commutation") + \
        (("traction",) if overlay else ())
    others = [_start(node, common + scenario, ros_env) for node in controllers]
    # a cold numba cache on a loaded machine: the controllers compile before they connect
    plant = _start("plant", common + scenario + ["-p", f"duration:={RUN_S}", "-p",
                                                 f"start_timeout:={START_TIMEOUT}"], ros_env)
    try:
        out, _ = plant.communicate(timeout=600)
        assert plant.returncode == 0, out
        # what each controller runs is what halfev-launch passes: the ramp feedforward
        # (the first 0.05 s hold no ramp), the integrals and the wiring, read from the nodes
        config = load_config("half_ev", extra_files=[str(extra)] if overlay else ())
        launch = node_parameters(config, Scenario.load("short_test"))
        deadline = time.monotonic() + START_TIMEOUT
        for node, names in DERIVED.items():
            if node == "plant" or node not in controllers:
                continue   # ended; its steady start is tick 0 of the bag
            got = _get_parameters(rclpy_context, f"/{node}", names, deadline)
            assert got == {k: launch[node][k] for k in names}, node
            # 0 would be the underived default
            assert all(got[k] for k in ("feedforward_gain", "initial_integral") if k in got), got
            if overlay:   # the wiring traction control changes
                assert got.get("limiter_topic", "traction_ref") == "traction_ref", got
                assert got.get("reference_topic", "traction_ref") == "traction_ref", got
    finally:
        outputs = _stop(others + [plant])
        outputs += _stop([recorder])
    assert all("Traceback" not in o for o in outputs), outputs
    # a bag cut short reads back as its complete chunks: the recorder must have closed it
    assert recorder.returncode == 0 and f"bag {hand} closed" in outputs[-1], outputs[-1]
    launched = tmp_path / "launched"
    proc = subprocess.run([tool("halfev-launch"), "--scenario",
                           "short_test", "--duration", str(RUN_S), "--record", str(launched)]
                          + (["--params", str(extra)] if overlay else []),
                          env=ros_env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    by_hand, by_launch = _data(hand), _data(launched)
    assert sorted(by_hand) == sorted(by_launch)
    assert len(by_hand["/current_ref"]) == round(RUN_S * 1000)
    for topic in by_launch:   # (the recorder's own counts in the message, when short)
        assert len(by_hand[topic]) == len(by_launch[topic]), (topic, outputs[-1][-3000:])
    pairs = {topic: zip(by_hand[topic], by_launch[topic], strict=True) for topic in by_launch}
    differ = {topic: [i for i, (a, b) in enumerate(pairs[topic]) if not _same_message(a, b)][:3]
              for topic in by_launch}
    differ = {topic: first for topic, first in differ.items() if first}
    assert not differ, f"topics differing (first message index): {differ}"
