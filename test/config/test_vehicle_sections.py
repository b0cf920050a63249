# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Params-file sections per vehicle: rcl's name rules, one vehicle's gains, refused sections.

A section applies to the nodes rcl applies it to (``/**``, ``/**/node``,
``/ns/node``, ``node`` = ``/node``); ``--set car2.speed_pi.kp=..`` sets one
vehicle; a section or override that names no node of the run is refused in one
line. The rules are checked against rcl itself (rclpy's parameter overrides).
"""

import subprocess
import sys

import pytest
import yaml

from halfev_ros.config import params
from halfev_ros.config.params import ConfigError, load_config, parse_set
from halfev_ros.tools import launch

CAR2_KP = {"/car2/speed_pi": {"ros__parameters": {"kp": 20.0}}}


def _file(tmp_path, data, name="extra.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return str(path)


def _launch_vehicles(argv):
    """[(namespace, node parameters)] halfev-launch would start for ``argv``."""
    args = launch.parse_args(argv)
    launch.check_args(args)
    args.rate = launch.DEFAULT_RATE
    config, scenario, duration = launch.load_inputs(args)
    return dict(launch.build_vehicles(args, config, scenario, duration))


def test_a_vehicle_section_sets_that_vehicle_only(tmp_path):
    vehicles = _launch_vehicles(["--scenario", "short_test", "--vehicles", "2",
                                 "--params", _file(tmp_path, CAR2_KP)])
    assert vehicles["/car2"]["speed_pi"]["kp"] == 20.0
    assert vehicles["/car1"]["speed_pi"]["kp"] == 60.0   # half_ev.yaml's


def test_set_with_a_vehicle_sets_that_vehicle_only():
    vehicles = _launch_vehicles(["--scenario", "short_test", "--vehicles", "2",
                                 "--set", "car2.speed_pi.kp=20", "--set", "current_pi.ki=9"])
    assert vehicles["/car2"]["speed_pi"]["kp"] == 20.0
    assert vehicles["/car1"]["speed_pi"]["kp"] == 60.0
    assert vehicles["/car1"]["current_pi"]["ki"] == vehicles["/car2"]["current_pi"]["ki"] == 9.0


@pytest.mark.parametrize("option", [["--params", "FILE"], ["--set", "car3.speed_pi.kp=20"]])
def test_a_vehicle_not_launched_is_refused_in_one_line(tmp_path, option):
    extra = _file(tmp_path, {"/car3/speed_pi": {"ros__parameters": {"kp": 20.0}}})
    option = [extra if o == "FILE" else o for o in option]
    proc = subprocess.run([sys.executable, "-m", "halfev_ros.tools.launch", "--scenario",
                           "short_test", "--vehicles", "2", *option],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "car3" in lines[0] and "/car1, /car2" in lines[0], lines[0]


def test_relative_section_is_the_root_namespace_only(tmp_path):
    # rcl reads `speed_pi:` as `/speed_pi`: a vehicle in a namespace is not named by it
    extra = _file(tmp_path, {"speed_pi": {"ros__parameters": {"kp": 20.0}}})
    assert load_config("half_ev", extra_files=[extra])["speed_pi"]["kp"] == 20.0
    with pytest.raises(ConfigError, match=r"section 'speed_pi' names no node.*/\*\*/<node>"):
        params.load_configs("half_ev", extra_files=[extra], namespaces=("/car1",))


def test_later_section_wins_in_file_order(tmp_path):
    # rcl applies the matching sections in file order, not the most specific one
    for first, then in (("/**/speed_pi", "/car1/speed_pi"), ("/car1/speed_pi", "/**/speed_pi")):
        extra = _file(tmp_path, {first: {"ros__parameters": {"kp": 20.0}},
                                 then: {"ros__parameters": {"kp": 30.0}}})
        config = load_config("half_ev", extra_files=[extra], namespace="/car1")
        assert config["speed_pi"]["kp"] == 30.0, (first, then)


def test_shipped_files_apply_in_any_namespace():
    for vehicle in ("half_ev", "half_ev_peak", "three_wheeler", "bldc_drive_paper2"):
        root = load_config(vehicle)
        for ns in ("/car9", "/a/b"):
            assert load_config(vehicle, namespace=ns).nodes == root.nodes, (vehicle, ns)
    assert load_config("three_wheeler", namespace="/car9")["plant"]["mass"] == 300.0
    assert load_config("half_ev", namespace="/car1")["speed_pi"]["feedback"] == "vehicle"


def test_parse_set_forms():
    assert parse_set(["speed_pi.kp=20", "car2.speed_pi.ki=5", "fleet/car2.plant.mass=700"]) == {
        "speed_pi": {"kp": 20.0}, "/car2/speed_pi": {"ki": 5.0},
        "/fleet/car2/plant": {"mass": 700.0}}
    for bad in ("speed_pi", "kp=3", "speed_pi.=3", "car2..kp=1"):
        with pytest.raises(ConfigError, match="expected"):
            parse_set([bad])
    with pytest.raises(ConfigError, match="unknown node 'speed'"):
        params.load_configs("half_ev", parse_set(["car1.speed.kp=1"]), namespaces=("/car1",))


SECTIONS = ["/**", "/*", "plant", "/**/plant", "/*/plant", "/car9/plant", "car9/plant",
            "/a/b/plant", "/**/b/plant", "/a/**", "/car9/*", "/**/speed_pi"]


@pytest.mark.graph   # an rclpy context and node
@pytest.mark.parametrize("ns", ["/", "/car9", "/a/b"])
def test_section_rules_are_rcls(tmp_path, ns):
    """Which sections rcl applies to a node in ``ns``: each section sets a parameter of its
    own; rclpy's overrides of a node built from the file say which reached it."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    data = {key: {"ros__parameters": {f"p{i}": i}} for i, key in enumerate(SECTIONS)}
    path = _file(tmp_path, data)
    context = Context()
    rclpy.init(args=["--ros-args", "--params-file", path], context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = Node("plant", namespace=ns, context=context, start_parameter_services=False)
        got = {k for k in node._parameter_overrides if k.startswith("p")}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    fqn = "/plant" if ns == "/" else ns + "/plant"
    want = {f"p{i}" for i, key in enumerate(SECTIONS) if params.section_matches(key, fqn)}
    assert got == want and got   # our loader and rcl agree on every form
