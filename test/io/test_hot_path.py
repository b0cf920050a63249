# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The per-tick fast paths of the nodes equal the general ones they stand in for.

Each node decodes its hot topics with one lookup or unpack and one compiled
call per tick; anything unusual falls back to rclpy's deserializer and the
guard. These tests compare every fast path with the general computation
(rclpy serialization, the separate compiled functions), exactly.
"""

import math
import struct

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import BatteryState, JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, UInt8MultiArray

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.io import cdr
from halfev_ros.io.cdr import topics as T
from halfev_ros.io.cdr.message import (
    float64_from_bytes,
    float64_six_from_bytes,
    float64_triple_from_bytes,
)
from halfev_ros.model.control.commutation import pair_current
from halfev_ros.model.control.pi import current_pi_sample, pi_step
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.plant.system import Plant, initial_conditions
from halfev_ros.nodes import decode


def test_fast_decoders_read_rclpy_messages_and_refuse_other_layouts():
    rng = np.random.default_rng(3)
    for _ in range(20):
        v = rng.normal(0.0, 50.0, 6).tolist()
        triple = serialize_message(Float64MultiArray(data=v[:3]))
        assert float64_triple_from_bytes(triple) == tuple(v[:3])
        assert float64_six_from_bytes(serialize_message(Float64MultiArray(data=v))) == tuple(v)
        assert float64_from_bytes(serialize_message(Float64(data=v[0]))) == v[0]
    # the fast paths return None (the caller then takes the general path) for anything else
    labelled = Float64MultiArray(data=[1.0, 2.0, 3.0])
    labelled.layout.dim = [MultiArrayDimension(label="phase", size=3, stride=3)]
    assert float64_triple_from_bytes(serialize_message(labelled)) is None
    assert decode.float64_array_data(serialize_message(labelled), 3) == (1.0, 2.0, 3.0)
    assert float64_triple_from_bytes(serialize_message(Float64MultiArray(data=[1.0, 2.0]))) \
        is None
    assert float64_six_from_bytes(serialize_message(Float64MultiArray(data=[0.5] * 5))) is None
    big_endian = b"\x00\x00\x00\x00" + serialize_message(Float64(data=1.0))[4:]
    assert float64_from_bytes(big_endian) is None
    assert float64_from_bytes(b"\x00\x01") is None


def test_hall_lookup_holds_exactly_the_six_valid_codes():
    for code in range(8):
        bits = [(code >> 2) & 1, (code >> 1) & 1, code & 1]
        data = serialize_message(UInt8MultiArray(data=bits))
        assert T.hall_code_from_bytes(data) == (code if 1 <= code <= 6 else None)
        # between processes the message arrives padded to a multiple of 4 bytes
        assert T.hall_code_from_bytes(data + b"\x00") == (code if 1 <= code <= 6 else None)
        assert list(decode.uint8_data(data + b"\x00")) == bits
    assert T.hall_code_from_bytes(serialize_message(UInt8MultiArray(data=[1, 0, 0, 1]))) is None


def test_named_encoders_are_the_rclpy_messages_and_decode_back():
    for code in range(8):
        bits = [(code >> 2) & 1, (code >> 1) & 1, code & 1]
        assert T.hall_bytes(code) == serialize_message(UInt8MultiArray(data=bits))
    rng = np.random.default_rng(7)
    for _ in range(20):
        v = rng.normal(0.0, 50.0, 6).tolist()
        currents = T.phase_currents_bytes(*v[:3])
        assert list(deserialize_message(currents, Float64MultiArray).data) == v[:3]
        assert T.phase_currents_from_bytes(currents) == tuple(v[:3])
        gates = T.gates_bytes(*v)
        assert list(deserialize_message(gates, Float64MultiArray).data) == v
        assert T.gates_from_bytes(gates) == tuple(v)
        assert T.duty_bytes(v[0]) == serialize_message(Float64(data=v[0]))
        assert T.duty_from_bytes(T.duty_bytes(v[0])) == v[0]
    # the general decoders read what the fast ones refuse, as rclpy does
    big_endian = b"\x00\x00\x00\x00" + struct.pack(">d", 2.5)   # CDR_BE from another machine
    assert T.duty_from_bytes(big_endian) is None and decode.float64_data(big_endian) == 2.5
    labelled = Float64MultiArray(data=[0.5, 0.0, 0.0, 0.0, 0.5, 0.0])
    labelled.layout.dim = [MultiArrayDimension(label="switch", size=6, stride=6)]
    assert T.gates_from_bytes(serialize_message(labelled)) is None
    assert decode.float64_array_data(serialize_message(labelled), 6) == tuple(labelled.data)
    longer = serialize_message(UInt8MultiArray(data=[1, 0, 0, 1]))
    assert T.hall_code_from_bytes(longer) is None
    assert list(decode.uint8_data(longer)) == [1, 0, 0, 1]


def test_header_stamp_from_bytes():
    msg = JointState(name=["front_wheel"], position=[1.0], velocity=[2.0], effort=[3.0])
    msg.header.stamp.sec = 12
    msg.header.stamp.nanosec = 345_678_901
    assert decode.header_stamp_ns(serialize_message(msg), JointState) == 12_345_678_901


@pytest.mark.parametrize("names", [("front_wheel",),
                                   ("front_wheel", "rear_left_wheel", "rear_right_wheel")])
def test_one_message_encoders_equal_rclpy_and_the_series_encoder(names):
    layout = cdr.joint_state_layout(names)
    n = len(names)
    pos, vel = [0.5 + i for i in range(n)], [-2.0 * i for i in range(n)]
    eff = [10.0 / (i + 1) for i in range(n)]
    one = layout.encode_one(3, 250_000_000, *pos, *vel, *eff)
    got = deserialize_message(one, JointState)
    assert (list(got.name), list(got.position), list(got.velocity), list(got.effort)) == \
        (list(names), pos, vel, eff)
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (3, 250_000_000)
    values = {"stamp.sec": [3], "stamp.nanosec": [250_000_000]}
    for field, data in (("position", pos), ("velocity", vel), ("effort", eff)):
        values.update({f"{field}[{i}]": [x] for i, x in enumerate(data)})
    assert bytes(layout.encode(1, values)[0]) == one
    with pytest.raises(ValueError, match="slot values"):
        layout.encode_one(1, 2)

    bus = cdr.battery_state_layout("car1/base_link").encode_one(1, 5, 296.5, -12.25, 2)
    got = deserialize_message(bus, BatteryState)
    stamp = got.header.stamp
    assert (stamp.sec, stamp.nanosec, got.voltage, got.current, got.present) == \
        (1, 5, 296.5, -12.25, True)
    assert (got.power_supply_status, got.header.frame_id) == (2, "car1/base_link")
    assert math.isnan(got.temperature) and math.isnan(got.percentage)
    bus_layout = cdr.battery_state_layout("car1/base_link")
    assert bytes(bus_layout.encode(1, {"stamp.sec": [1], "stamp.nanosec": [5],
                                       "voltage": [296.5], "current": [-12.25],
                                       "power_supply_status": [2]})[0]) == bus

    odom = cdr.odometry_layout("car1/odom", "car1/base_link").encode_one(3, 9, 120.5, 16.25)
    got = deserialize_message(odom, Odometry)
    assert (got.header.frame_id, got.child_frame_id) == ("car1/odom", "car1/base_link")
    assert (got.pose.pose.position.x, got.twist.twist.linear.x) == (120.5, 16.25)
    q = got.pose.pose.orientation
    assert q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2 == 1.0
    assert bytes(cdr.odometry_layout("car1/odom", "car1/base_link").encode(
        1, {"stamp.sec": [3], "stamp.nanosec": [9], "position.x": [120.5],
            "linear.x": [16.25]})[0]) == odom


def test_battery_current_and_status_agree_between_one_message_and_series():
    """The plant node rounds one value at a time, the offline bags a series: the same bytes.
    Current = -(drawn DC current) as float32, +0.0 for none (also below float32's range);
    the status follows the published sign."""
    drawn = np.array([40.0, -3.0, 0.0, -0.0, 1e-50, -1e-50, 1e-3, 123.456789, math.nan])
    series = cdr.battery_current(drawn)
    one = np.array([cdr.battery_current(x) for x in drawn], dtype=np.float32)
    assert series.tobytes() == one.tobytes()
    assert series.tolist()[:3] == [-40.0, 3.0, 0.0] and not np.signbit(series[2:6]).any()
    assert series[7] == np.float32(-123.456789)
    status = cdr.power_supply_status(series)
    assert status.tolist() == [cdr.power_supply_status(c) for c in one]
    assert status.tolist() == [BatteryState.POWER_SUPPLY_STATUS_DISCHARGING,
                               BatteryState.POWER_SUPPLY_STATUS_CHARGING] + \
        [BatteryState.POWER_SUPPLY_STATUS_NOT_CHARGING] * 4 + \
        [BatteryState.POWER_SUPPLY_STATUS_DISCHARGING] * 2 + \
        [BatteryState.POWER_SUPPLY_STATUS_UNKNOWN]


def test_current_pi_sample_is_the_pair_current_then_the_pi_step():
    rng = np.random.default_rng(5)
    p = np.array([0.02, 40.0, -0.95, 0.95, 0.0, 0.0, 1e-4, 1.0])   # 1.0: "pair"
    for mode in (0.0, 1.0):
        p[4] = mode
        p[5] = 3.0 * mode
        a, b = np.array([0.1]), np.array([0.1])
        for _ in range(500):
            code = int(rng.integers(0, 8))
            ia, ib, ic = rng.normal(0.0, 30.0, 3)
            ref = float(rng.normal(0.0, 40.0))
            u = current_pi_sample(a, p, code, ia, ib, ic, ref)
            assert u == pi_step(b, p, ref - pair_current(code, ia, ib, ic))
            assert a[0] == b[0]


@pytest.fixture(scope="module")
def plant():
    cfg = load_config("half_ev")
    pl = Plant(cfg["plant"])
    pl.y[:] = initial_conditions(cfg["plant"], Scenario.load("short_test"))[0]
    return pl


def test_checked_tick_equals_advance_then_the_sensor(plant):
    y, p, env = plant.y.copy(), plant.p, plant.env
    duties = (0.8, 0.0, 0.0, 0.0, 0.8, 0.0)   # sector 1 at u = 0.6: A high, B low
    ref = y.copy()
    for k in range(50):
        K.advance(ref, p, env, np.array(duties), k * 1e-4, 1e-4)
        code = K.advance_checked(y, p, env, np.zeros(6), k * 1e-4, 1e-4, *duties)
        assert code == K.sensor_hall(ref, p)
        assert np.array_equal(y, ref)


@pytest.mark.parametrize("duties, status", [
    ((float("nan"), 0, 0, 0, 0, 0), -1), ((1.5, 0, 0, 0, 0, 0), -1), ((0, 0, 0, -0.1, 0, 0), -1),
    ((0, 0, float("inf"), 0, 0, 0), -1), ((0.7, 0, 0, 0.7, 0, 0), -2),
    ((0, 0, 0.6, 0, 0, 0.5), -2)])
def test_checked_tick_refuses_unsafe_duties_and_leaves_the_state(plant, duties, status):
    y = plant.y.copy()
    gates = np.full(6, 7.0)
    assert K.advance_checked(y, plant.p, plant.env, gates, 0.0, 1e-4, *duties) == status
    assert np.array_equal(y, plant.y) and np.all(gates == 7.0)


@pytest.mark.graph
def test_lockstep_plant_node_applies_safe_gates_and_opens_the_switches_otherwise(rclpy_context):
    """The plant node's per-tick path, without middleware: gates bytes in, state out."""
    from rclpy.parameter import Parameter

    from halfev_ros.nodes.plant import PlantNode
    node = PlantNode(context=rclpy_context, namespace="/hot_plant", parameter_overrides=[
        Parameter("scenario", value="short_test"), Parameter("duration", value=0.01)])
    node.trigger_configure()   # the plant and its subscription exist from configure on
    try:
        ref = Plant(node.values)
        ref.y[:] = node.plant.y
        node.started = True          # what the start handshake does once the graph is connected
        sent = []
        node.sensors.hall = sent.append
        node.sensors.phase_currents = sent.append
        good = T.gates_bytes(0.8, 0.0, 0.0, 0.0, 0.8, 0.0)
        labelled = Float64MultiArray(data=[0.8, 0.0, 0.0, 0.0, 0.8, 0.0])
        labelled.layout.dim = [MultiArrayDimension(label="switch", size=6, stride=6)]
        for data, gates in ((good, (0.8, 0, 0, 0, 0.8, 0)),
                            (T.gates_bytes(float("nan"), 0, 0, 0, 0, 0), (0.0,) * 6),
                            (T.gates_bytes(0.7, 0, 0, 0.7, 0, 0), (0.0,) * 6),
                            (serialize_message(labelled), (0.8, 0, 0, 0, 0.8, 0))):
            node.on_gates(data)
            ref.tick(np.array(gates, dtype=float))
            assert np.array_equal(node.plant.y, ref.y)
            assert sent[-2] == T.HALL_BYTES[ref.hall_code()]
            assert sent[-1] == T.phase_currents_bytes(*ref.y[0:3].tolist())
        assert node.tick == 4 and node.guard.rejected == {"gates": 2}
    finally:
        node.destroy_node()
