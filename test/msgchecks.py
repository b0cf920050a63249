# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Checks of the plant's dc_bus (BatteryState) and odom (Odometry) messages, shared by the
tests of the offline bags and of recorded bags. The messages are any decoder's objects
(rosbags, mcap_ros2, rclpy); the references are plant_state columns."""

from pathlib import Path

import numpy as np


def rosbags_messages(path, topics):
    """``{topic: [(log_time_ns, msg)]}`` of ``topics`` decoded by rosbags' AnyReader, a reader
    that shares no code with this package."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out = {topic: [] for topic in topics}
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic in out]
        for c, t, raw in reader.messages(connections=conns):
            out[c.topic].append((t, reader.deserialize(raw, c.msgtype)))
    return out


def check_dc_bus(msgs, dc_current, frame):
    """BatteryState messages (any decoder's objects) against plant_state ``dc_current``:
    current its negative (float32), the status by its sign, the frame id."""
    current = np.array([m.current for m in msgs])
    np.testing.assert_array_equal(current, (-np.asarray(dc_current)).astype(np.float32))
    status = np.array([m.power_supply_status for m in msgs])
    # DISCHARGING (2) while drawing, CHARGING (1) while regenerating, NOT_CHARGING (3) at 0
    np.testing.assert_array_equal(status, np.where(current < 0, 2,
                                                   np.where(current > 0, 1, 3)))
    assert all(m.present and m.header.frame_id == frame for m in msgs)
    assert all(np.isnan([m.temperature, m.charge, m.capacity, m.design_capacity,
                         m.percentage]).all() for m in msgs)
    assert all((m.power_supply_health, m.power_supply_technology) == (0, 0) for m in msgs)


def check_odometry(msgs, position, speed, prefix):
    """Odometry messages against plant_state ``position`` and ``vehicle_speed`` (exact), and
    the position against the trapezoidal integral of the speed."""
    assert all((m.header.frame_id, m.child_frame_id) == (prefix + "odom", prefix + "base_link")
               for m in msgs)
    x = np.array([m.pose.pose.position.x for m in msgs])
    v = np.array([m.twist.twist.linear.x for m in msgs])
    np.testing.assert_array_equal(x, position)
    np.testing.assert_array_equal(v, speed)
    for m in msgs:
        q = m.pose.pose.orientation
        assert q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2 == 1.0   # normalised
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)     # planar odometry: facing x
        p, tw = m.pose.pose.position, m.twist.twist
        assert (p.y, p.z, tw.linear.y, tw.linear.z) == (0.0,) * 4
        assert (tw.angular.x, tw.angular.y, tw.angular.z) == (0.0,) * 3
        assert not any(m.pose.covariance) and not any(m.twist.covariance)
    check_distance(x, v)


def check_distance(x, v, dt=1e-3):
    """Odometry position [m] against the trapezoidal integral of the 1 kHz vehicle speed
    [m/s]. The plant integrates the position with RK4 at 25 us, so the two differ by the
    trapezoid rule's error (dt^3/12 * |d2v/dt2| per tick): measured at most 7.2e-8 m over the
    first 24 s (467 m) of paper_2022; the bound here is 1e-6 m + 1e-8 of the distance."""
    trap = x[0] + np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)))
    np.testing.assert_allclose(x, trap, rtol=1e-8, atol=1e-6)
