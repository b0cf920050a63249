# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Tests of halfev_ros.sim.bag: the offline runner's trajectory as a bag.

The bag is read back with two readers that share no code with the writer
(rosbags' AnyReader and mcap_ros2's decoder) and compared with the Result
arrays, message by message.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from msgchecks import check_dc_bus, check_odometry

from halfev_ros import contract
from halfev_ros.io import bag
from halfev_ros.sim import bag as offline_bag

CURRENT_TOPICS = ("hall", "phase_currents", "duty", "gates")
SPEED_TOPICS = ("/clock", "wheel_speed", "vehicle_speed", "wheel_state", "dc_bus", "odom",
                "plant_state", "speed_ref", "current_ref")
NS = "/"


def _full(name):
    return name if name.startswith("/") else f"{NS.rstrip('/')}/{name}"


@pytest.fixture(scope="module")
def result():
    from halfev_ros.config.params import load_config
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim import runner as sim
    scenario = Scenario.load("short_test")
    return sim.run(load_config(scenario.vehicle), scenario, duration=0.2)


@pytest.fixture(scope="module")
def written(result, tmp_path_factory):
    path = tmp_path_factory.mktemp("offline") / "run"
    counts = offline_bag.write_bag(result, path)
    return path, counts


def _rosbags(path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out = {}
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        for c, t, raw in reader.messages():
            out.setdefault(c.topic, []).append((t, reader.deserialize(raw, c.msgtype)))
    return conns, out


def _mcap_ros2(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    out = {}
    mcap = next(p for p in Path(path).iterdir() if p.suffix == ".mcap")
    with open(mcap, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append((message.log_time, msg))
    return out


def _expected_theta(result):
    """Wheel angle by an independent trapezoid rule on the speed-loop wheel speed."""
    w = result.column("wheel_speed")
    theta = [float(result.meta["y0"][3])]  # Y_THETA: the state vector's fourth entry
    for k in range(1, len(w)):
        theta.append(theta[-1] + (w[k] + w[k - 1]) / 2 * (result.t[k] - result.t[k - 1]))
    return np.array(theta)


def test_counts_and_types(result, written):
    path, counts = written
    n_speed, n_cur = len(result.t), len(result.duty)
    assert (n_speed, n_cur) == (200, 2000)
    expected = {_full(t): n_speed for t in SPEED_TOPICS}
    expected.update({_full(t): n_cur for t in CURRENT_TOPICS})
    expected[_full("plant_state")] = n_speed + 1   # and the end of the run's row
    assert counts == expected
    conns, _ = _rosbags(path)
    for name, count in expected.items():
        base = name.rsplit("/", 1)[-1] if name != "/clock" else "/clock"
        assert conns[name] == (contract.TOPIC_BY_NAME[base].type, count)
    meta = bag.read_metadata(path)
    assert meta["message_count"] == sum(expected.values())


def test_rosbags_values_equal_result(result, written):
    path, _ = written
    _, msgs = _rosbags(path)
    speed_ns = np.arange(200, dtype=np.int64) * 1_000_000
    cur_ns = np.arange(2000, dtype=np.int64) * 100_000

    def times(topic):
        return np.array([t for t, _ in msgs[_full(topic)]])

    def data(topic):
        return np.array([m.data for _, m in msgs[_full(topic)]])

    for topic in CURRENT_TOPICS:
        np.testing.assert_array_equal(times(topic), cur_ns)
    for topic in SPEED_TOPICS:   # plant_state ends with the end of the run's row
        np.testing.assert_array_equal(times(topic), np.append(speed_ns, 200_000_000)
                                      if topic == "plant_state" else speed_ns)
    codes = result.hall
    np.testing.assert_array_equal(data("hall"), np.column_stack([codes // 4, (codes // 2) % 2,
                                                                 codes % 2]))
    np.testing.assert_array_equal(data("phase_currents"), result.currents)
    np.testing.assert_array_equal(data("duty"), result.duty)
    np.testing.assert_array_equal(data("gates"), result.gates)
    np.testing.assert_array_equal(data("wheel_speed"), result.column("wheel_speed"))
    np.testing.assert_array_equal(data("vehicle_speed"), result.column("vehicle_speed"))
    np.testing.assert_array_equal(data("speed_ref"), result.speed_ref)
    np.testing.assert_array_equal(data("current_ref"), result.current_ref)
    np.testing.assert_array_equal(data("plant_state"), result.published_state)
    clock = [m.clock.sec * 10**9 + m.clock.nanosec for _, m in msgs["/clock"]]
    np.testing.assert_array_equal(clock, speed_ns)
    labels = [d.label for d in msgs[_full("plant_state")][0][1].layout.dim]
    assert labels == list(contract.PLANT_STATE_LABELS)
    assert all((d.size, d.stride) == (1, 1) for d in msgs[_full("plant_state")][0][1].layout.dim)

    js = [m for _, m in msgs[_full("wheel_state")]]
    assert all(list(m.name) == ["front_wheel"] for m in js)
    np.testing.assert_array_equal([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                                   for m in js], speed_ns)
    np.testing.assert_array_equal([m.velocity[0] for m in js], result.column("wheel_speed"))
    np.testing.assert_array_equal([m.effort[0] for m in js], result.column("motor_torque"))
    np.testing.assert_allclose([m.position[0] for m in js], _expected_theta(result),
                               rtol=0, atol=1e-12)

    bs = [m for _, m in msgs[_full("dc_bus")]]
    np.testing.assert_array_equal([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                                   for m in bs], speed_ns)
    dc_voltage = result.config["plant"]["dc_voltage"]
    np.testing.assert_array_equal([m.voltage for m in bs], np.float32(dc_voltage))
    check_dc_bus(bs, result.column("dc_current"), "base_link")

    odom = [m for _, m in msgs[_full("odom")]]
    np.testing.assert_array_equal([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                                   for m in odom], speed_ns)
    check_odometry(odom, result.column("position"), result.column("vehicle_speed"), "")


def test_mcap_ros2_decodes_every_message(result, written):
    path, counts = written
    msgs = _mcap_ros2(path)
    assert {t: len(v) for t, v in msgs.items()} == counts
    np.testing.assert_array_equal([list(m.data) for _, m in msgs[_full("phase_currents")]],
                                  result.currents)
    np.testing.assert_array_equal([m.data for _, m in msgs[_full("duty")]], result.duty)
    np.testing.assert_array_equal([list(m.data) for _, m in msgs[_full("plant_state")]],
                                  result.published_state)
    np.testing.assert_array_equal([m.effort[0] for _, m in msgs[_full("wheel_state")]],
                                  result.column("motor_torque"))
    # log time order across topics
    assert [t for t, _ in msgs[_full("gates")]] == sorted(t for t, _ in msgs[_full("gates")])


def test_custom_data(result, written):
    path, _ = written
    custom = bag.custom_data(path)
    assert custom[bag.SCENARIO_NAME_KEY] == "short_test"
    assert custom[bag.SCENARIO_TEXT_KEY] == result.scenario.text
    assert yaml.safe_load(custom[offline_bag.PARAMS_KEY]) == result.config.params_file_dict()
    assert custom[offline_bag.SOURCE_KEY] == "halfev-sim"
    assert float(custom["halfev.current_loop_rate"]) == 10000.0
    assert float(custom["halfev.speed_loop_rate"]) == 1000.0
    assert custom["halfev.namespace"] == NS
    assert bag.read_scenario(path).text == result.scenario.text


def test_fast_reader_agrees(result, written):
    path, _ = written
    a = bag.read_arrays(path, "/hall")
    assert a.data.tolist()[:3] == [[int(c) >> 2 & 1, int(c) >> 1 & 1, int(c) & 1]
                                   for c in result.hall[:3]]
    np.testing.assert_array_equal(bag.read_arrays(path, "/plant_state").data,
                                  result.published_state)


def test_fixed_layout_encoders_match_rclpy():
    from builtin_interfaces.msg import Time
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import BatteryState, JointState
    from std_msgs.msg import Header
    t = [1_500_000_001, 7]
    rows = offline_bag.joint_state(t, ["front_wheel"], [[1.25], [0.5]], [[2.5], [3.0]],
                                   [[-3.0], [4.0]])
    ref = JointState(name=["front_wheel"], position=[1.25], velocity=[2.5], effort=[-3.0],
                     header=Header(stamp=Time(sec=1, nanosec=500_000_001)))
    assert rows.shape[1] == len(serialize_message(ref))
    assert deserialize_message(bytes(rows[0]), JointState) == ref
    got = deserialize_message(bytes(rows[1]), JointState)
    assert (got.header.stamp.nanosec, list(got.position), list(got.effort)) == (7, [0.5], [4.0])
    empty = offline_bag.joint_state([0], ["a", "b"], None, [[1.0, 2.0]], [[3.0, 4.0]])
    got = deserialize_message(bytes(empty[0]), JointState)
    assert (list(got.name), list(got.position), list(got.velocity)) == (["a", "b"], [], [1.0, 2.0])

    # 12.5 A drawn, 3 A regenerated, nothing: current -12.5, 3, +0.0; the status follows
    rows = offline_bag.battery_state([2_000_000_000, 3, 4], 300.0, [12.5, -3.0, 0.0],
                                     "ev1/base_link")
    ref = BatteryState(voltage=300.0, current=-12.5, present=True, power_supply_status=2,
                       header=Header(stamp=Time(sec=2), frame_id="ev1/base_link"))
    for name in ("temperature", "charge", "capacity", "design_capacity", "percentage"):
        setattr(ref, name, float("nan"))
    assert rows.shape[1] == len(serialize_message(ref))
    got = [deserialize_message(bytes(row), BatteryState) for row in rows]
    assert (got[0].header.stamp.sec, got[0].voltage, got[0].current, got[0].present) == \
        (2, 300.0, -12.5, True)
    assert [(m.current, m.power_supply_status) for m in got] == [(-12.5, 2), (3.0, 1), (0.0, 3)]
    assert not np.signbit(got[2].current) and got[1].header.frame_id == "ev1/base_link"
    assert np.isnan(got[0].charge) and got[0].location == "" and list(got[0].cell_voltage) == []

    from nav_msgs.msg import Odometry
    rows = offline_bag.odometry([1_000_000_005], [12.5], [3.25], namespace="/ev1")
    ref = Odometry(header=Header(stamp=Time(sec=1, nanosec=5), frame_id="ev1/odom"),
                   child_frame_id="ev1/base_link")
    ref.pose.pose.position.x, ref.twist.twist.linear.x = 12.5, 3.25
    assert rows.shape[1] == len(serialize_message(ref))
    assert deserialize_message(bytes(rows[0]), Odometry) == ref
    assert deserialize_message(bytes(offline_bag.odometry([0], [0.0], [0.0])[0]),
                               Odometry).header.frame_id == "odom"


def test_hall_bits():
    np.testing.assert_array_equal(offline_bag.hall_bits([4, 6, 2, 3, 1, 5, 0, 7]),
                                  [[1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1],
                                   [1, 0, 1], [0, 0, 0], [1, 1, 1]])
    with pytest.raises(ValueError, match="0..7"):
        offline_bag.hall_bits([8])


def test_windows_and_decimation(result, tmp_path):
    path = tmp_path / "sample"
    windows = [(0.05, 0.06), (0.0595, 0.07), (0.15, 0.151)]
    counts = offline_bag.write_bag(result, path, windows=windows, speed_decimation=10)
    # Independent selection: a tick is kept when its time lies in a window (ends included).
    cur = [k for k in range(2000) if any(a <= k * 1e-4 + 1e-12 and k * 1e-4 <= b + 1e-12
                                         for a, b in windows)]
    spd = [j for j in range(200) if j % 10 == 0 or any(a <= j * 1e-3 + 1e-12
                                                       and j * 1e-3 <= b + 1e-12
                                                       for a, b in windows)]
    assert counts[_full("duty")] == len(cur) == 201 + 11
    assert counts[_full("plant_state")] == len(spd) + 1   # and the end of the run's row
    a = bag.read_arrays(path, _full("duty"))
    np.testing.assert_array_equal(a.time_ns, np.array(cur) * 100_000)
    np.testing.assert_array_equal(a.data, result.duty[cur])
    s = bag.read_arrays(path, _full("plant_state"))
    np.testing.assert_array_equal(s.time_ns, np.array(spd + [200]) * 1_000_000)
    np.testing.assert_array_equal(s.data, np.vstack([result.state[spd], result.final_state]))
    _, msgs = _rosbags(path)
    np.testing.assert_allclose([m.position[0] for _, m in msgs[_full("wheel_state")]],
                               _expected_theta(result)[spd], rtol=0, atol=1e-12)
    custom = bag.custom_data(path)
    assert custom[offline_bag.WINDOWS_KEY] == "0.05:0.06, 0.0595:0.07, 0.15:0.151"
    assert custom[offline_bag.DECIMATION_KEY] == "10"


def test_bad_options(result, tmp_path):
    with pytest.raises(ValueError, match="speed_decimation"):
        offline_bag.write_bag(result, tmp_path / "a", speed_decimation=0)
    with pytest.raises(ValueError, match="T0 < T1"):
        offline_bag.write_bag(result, tmp_path / "b", windows=[(0.1, 0.05)])
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "x").write_text("x")
    with pytest.raises(bag.BagError, match="already exists"):
        offline_bag.write_bag(result, tmp_path / "c")


def test_without_current_signals(tmp_path):
    from halfev_ros.config.params import load_config
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim import runner as sim
    scenario = Scenario.load("short_test")
    res = sim.run(load_config(scenario.vehicle), scenario, duration=0.05, record_current=False)
    counts = offline_bag.write_bag(res, tmp_path / "slow", namespace="/")
    assert counts == {("/" + t.lstrip("/")): 50 + (t == "plant_state") for t in SPEED_TOPICS}


def test_regeneration_and_namespace_frames(tmp_path):
    """Braking: the bus is charged (current > 0, CHARGING); under /ev1 every frame id has the
    ev1/ prefix. Read back by rosbags."""
    from halfev_ros.config.params import load_config
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim import runner as sim
    path = tmp_path / "brake.yaml"
    path.write_text(yaml.safe_dump({"scenario": {
        "name": "brake_check", "vehicle": "half_ev", "initial": {"speed_kmh": 60.0},
        "road": "dry", "segments": [{"name": "brake", "duration": 0.3,
                                     "ramp_kmh": [60.0, 50.0], "ramp_time": 0.3}]}}))
    scenario = Scenario.load(str(path))
    res = sim.run(load_config(scenario.vehicle), scenario, record_current=False)
    offline_bag.write_bag(res, tmp_path / "brake", namespace="/ev1")
    _, msgs = _rosbags(tmp_path / "brake")
    bus = [m for _, m in msgs["/ev1/dc_bus"]]
    check_dc_bus(bus, res.column("dc_current"), "ev1/base_link")
    status = [m.power_supply_status for m in bus]
    # tick 0: no current yet (NOT_CHARGING); then regeneration charges the bus
    assert status[0] == 3 and status.count(1) > 250 and bus[-1].current > 20.0
    odom = [m for _, m in msgs["/ev1/odom"]]
    check_odometry(odom, res.column("position"), res.column("vehicle_speed"), "ev1/")
    assert odom[-1].twist.twist.linear.x < odom[0].twist.twist.linear.x - 0.5   # braking
    assert all(m.header.frame_id == "" for _, m in msgs["/ev1/wheel_state"])


def test_dc_bus_voltage_follows_a_scheduled_sag(result, tmp_path):
    """A dc_sag event of the scenario shows on dc_bus.voltage over its ticks, as in the graph
    (the plant's schedule: active from the tick at its start, up to the tick before its end)."""
    from halfev_ros.config.params import load_config
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim import runner as sim
    path = tmp_path / "sag.yaml"
    path.write_text(yaml.safe_dump({"scenario": {
        "name": "sag", "initial": {"speed_kmh": 60.0}, "road": "dry",
        "segments": [{"duration": 0.03, "hold_kmh": 60.0}],
        "events": [{"fault": "dc_sag", "at": 0.010, "duration": 0.005, "voltage": 210.0}]}}))
    scenario = Scenario.load(str(path))
    res = sim.run(load_config(scenario.vehicle), scenario, record_current=False)
    offline_bag.write_bag(res, tmp_path / "b")
    _, msgs = _rosbags(tmp_path / "b")
    volts = np.array([m.voltage for _, m in msgs["/dc_bus"]])
    expected = np.where((np.arange(30) >= 10) & (np.arange(30) < 15), 210.0, 300.0)
    np.testing.assert_array_equal(volts, expected.astype(np.float32))
    assert offline_bag.bus_voltage(result) == 300.0   # short_test has no events: the nominal


def test_frame_prefix():
    """REP-105 frame ids: the namespace without its leading slash, nothing at the root."""
    assert [contract.frame_prefix(ns) for ns in ("/", "", None, "/ev1", "/ev1/", "/a/b")] == \
        ["", "", "", "ev1/", "ev1/", "a/b/"]
    assert contract.frame_id("/ev1", contract.ODOM_FRAME) == "ev1/odom"
    assert contract.frame_id("/", contract.BASE_FRAME) == "base_link"


def test_default_sample_windows():
    from halfev_ros.config.scenario import Scenario
    assert offline_bag.default_sample_windows(Scenario.load("paper_2022")) == [
        (0.0, 0.5), (11.75, 12.25)]
    assert offline_bag.default_sample_windows(Scenario.load("short_test")) == [(0.0, 0.5)]


@pytest.mark.graph
def test_command_line(tmp_path):
    env = dict(os.environ)
    out = tmp_path / "cli"
    r = subprocess.run([sys.executable, "-m", "halfev_ros.tools.sample_bag", "--sample", str(out),
                        "--scenario", "short_test", "--duration", "0.1", "--window", "0:0.01"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert bag.info(out)["topics"] and "/duty: 101" in r.stdout
    r = subprocess.run([sys.executable, "-m", "halfev_ros.tools.sample_bag", "--out", str(out)],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2 and "already exists" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "halfev_ros.tools.sample_bag", "--out",
                        str(tmp_path / "x"), "--scenario", "no_such_scenario"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2 and "no_such_scenario" in r.stderr and "Traceback" not in r.stderr
