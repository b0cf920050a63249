# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""read_payloads (several topics, one pass over the chunks) gives what read_raw gives; the
column decoders of io.cdr.columns equal the one-message decoders; the summary and
metadata.yaml kept per process are read again once the files change."""

import numpy as np
import pytest

from halfev_ros.io import bag, cdr
from halfev_ros.io.bag import metadata
from halfev_ros.io.cdr.columns import battery_voltage_column, odometry_columns
from halfev_ros.io.cdr.message import battery_voltage_from_bytes, odometry_from_bytes

ODOM = "nav_msgs/msg/Odometry"
BATTERY = "sensor_msgs/msg/BatteryState"


def _stamps(t):
    t = np.asarray(t, dtype=np.int64)
    return {"stamp.sec": t // 1_000_000_000, "stamp.nanosec": t % 1_000_000_000}


def _odom_rows(t, frame="odom", child="base_link"):
    rng = np.random.default_rng(len(t))
    values = {**_stamps(t), "position.x": rng.normal(size=len(t)),
              "linear.x": rng.normal(size=len(t))}
    return cdr.odometry_layout(frame, child).encode(len(t), values)


def _battery_rows(t, frame=""):
    values = {**_stamps(t), "voltage": np.linspace(40.0, 48.0, len(t), dtype=np.float32),
              "current": np.zeros(len(t), dtype=np.float32),
              "power_supply_status": np.zeros(len(t), dtype=np.uint8)}
    return cdr.battery_state_layout(frame).encode(len(t), values)


def _write(path, frames=("odom",), chunk_size=4096):
    """A bag with odom (frame ids cycling through ``frames``), dc_bus, a Float64 topic
    written out of log-time order and messages of equal log time."""
    t = np.arange(600, dtype=np.int64) * 1_000_000
    with bag.BagWriter(path, chunk_size=chunk_size) as w:
        w.add_topic("/odom", ODOM)
        w.add_topic("/dc_bus", BATTERY)
        w.add_topic("/a", "std_msgs/msg/Float64")
        for i, ti in enumerate(t):
            w.write("/odom", int(ti), _odom_rows([ti], frames[i % len(frames)])[0].tobytes())
        w.write_batch("/dc_bus", t, _battery_rows(t, "bus"))
        for ti in list(t[300:]) + list(t[:300]) + [t[5]] * 3:
            w.write("/a", int(ti), cdr.float64_bytes(float(ti)))
    return path


def _raw(path, topic):
    return [(t_ns, data) for _, _, t_ns, data in bag.read_raw(path, [topic])]


@pytest.mark.parametrize("frames", [("odom",), ("odom", "odometry_frame")])
def test_read_payloads_equals_read_raw(tmp_path, frames):
    path = _write(tmp_path / "b", frames)
    got = bag.read_payloads(path, ["/odom", "/dc_bus", "/a"])
    for topic, p in got.items():
        raw = _raw(path, topic)
        assert p.complete
        assert p.time_ns.tolist() == [t for t, _ in raw]
        assert p.messages() == [d for _, d in raw]
    assert (got["/odom"].rows is None) == (len(frames) > 1)   # sizes differ: one by one
    a = bag.arrays_of("/a", got["/a"])
    np.testing.assert_array_equal(a.data, bag.read_arrays(path, "/a").data)
    np.testing.assert_array_equal(a.time_ns, np.sort(a.time_ns))


def test_read_payloads_names_a_missing_topic(tmp_path):
    path = _write(tmp_path / "b")
    with pytest.raises(bag.BagError, match="'/nope' is not in bag .*topics: /a, /dc_bus, /odom"):
        bag.read_payloads(path, ["/odom", "/nope"])


def test_columns_equal_the_one_message_decoders():
    t = np.arange(50, dtype=np.int64) * 1_000_000
    rows = _odom_rows(t, "car/odom", "car/base_link")
    frame, child, x, v = odometry_columns(rows)
    one = [odometry_from_bytes(r.tobytes()) for r in rows]
    assert (frame, child) == ("car/odom", "car/base_link") == one[0][1:3]
    assert x.tolist() == [o[3] for o in one] and v.tolist() == [o[4] for o in one]
    brows = _battery_rows(t, "bus")
    assert battery_voltage_column(brows).tolist() == [
        battery_voltage_from_bytes(r.tobytes()) for r in brows]
    # rows that do not share a layout: None (the caller decodes one at a time)
    mixed = rows.copy()
    mixed[3, 16] = ord("X")   # another frame id in one message
    assert odometry_columns(mixed) is None
    big_endian = rows.copy()
    big_endian[:, 1] = 0
    assert odometry_columns(big_endian) is None and battery_voltage_column(big_endian) is None
    assert odometry_columns(rows[:0]) is None


def test_metadata_is_parsed_again_once_it_changes(tmp_path):
    path = _write(tmp_path / "b")
    first = bag.read_metadata(path)
    first["custom_data"]["x"] = "changed by the caller"
    again = bag.read_metadata(path)
    assert "x" not in again["custom_data"] and again == bag.read_metadata(path)
    info = dict(again, custom_data={"halfev.scenario": "other"})
    metadata.write_metadata(path, {"rosbag2_bagfile_information": info})
    assert bag.read_metadata(path)["custom_data"] == {"halfev.scenario": "other"}
    (tmp_path / "b" / "metadata.yaml").write_text("[not, a, map")
    with pytest.raises(bag.BagError, match="not valid YAML"):
        bag.read_metadata(path)


def test_summary_is_read_again_for_a_new_file(tmp_path):
    import shutil
    path = _write(tmp_path / "b")
    assert bag.topic_types(path)["/odom"] == ODOM
    shutil.rmtree(path)
    with bag.BagWriter(path) as w:
        w.add_topic("/other", "std_msgs/msg/Float64")
        w.write("/other", 1, cdr.float64_bytes(1.0))
    assert bag.topic_types(path) == {"/other": "std_msgs/msg/Float64"}
    assert bag.read_arrays(path, "/other").data.tolist() == [1.0]


@pytest.mark.parametrize("frames", [("odom",), ("odom", "odometry_frame")])
def test_report_decoders_equal_one_message_decoding(tmp_path, frames):
    """The report's odom and dc_bus series, column-wise or (frame ids of different
    lengths) one message at a time, equal decoding what read_raw yields."""
    from types import SimpleNamespace

    from halfev_ros.tools.report.log import Log
    from halfev_ros.tools.report.odom import read_odometry
    from halfev_ros.tools.report.source import Topics
    path = _write(tmp_path / "b", frames)
    topics = Topics(bag.topic_types(path))
    data = bag.read_payloads(path, ["/odom", "/dc_bus"])
    odom = read_odometry(path, topics, lambda text: None, data)
    one = [(t, odometry_from_bytes(d)) for t, d in _raw(path, "/odom")]
    assert odom.t.tolist() == [t / 1e9 for t, _ in one]
    assert odom.x.tolist() == [o[3] for _, o in one] and odom.v.tolist() == [o[4] for _, o in one]
    assert (odom.frame_id, odom.child_frame_id) == one[0][1][1:3]
    t, v = Log._dc_voltage(SimpleNamespace(topics=topics, path=path), data, lambda text: None)
    raw = _raw(path, "/dc_bus")
    assert t.tolist() == [ti / 1e9 for ti, _ in raw]
    assert v.tolist() == [battery_voltage_from_bytes(d) for _, d in raw]
