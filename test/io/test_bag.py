# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Tests of halfev_ros.io.bag (MCAP bags) and halfev_ros.io.cdr (fast CDR encoders)."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from halfev_ros import contract
from halfev_ros.io import bag, cdr

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def _rosbags_read(path):
    """(connections, messages) read by rosbags, an independent reader."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        msgs = [(c.topic, t, reader.deserialize(raw, c.msgtype))
                for c, t, raw in reader.messages()]
    return conns, msgs


def _write_sample(path, compression="zstd", chunk_size=bag.DEFAULT_CHUNK_SIZE, n=2000):
    """A bag with the fast contract types; returns the expected values."""
    rng = np.random.default_rng(1)
    currents = rng.normal(size=(n, 3))
    hall = rng.integers(0, 2, size=(n, 3))
    speed = rng.normal(size=n // 10)
    labels = contract.PLANT_STATE_LABELS
    state = rng.normal(size=(n // 10, len(labels)))
    t_fast = np.arange(n, dtype=np.int64) * 100_000
    t_slow = np.arange(n // 10, dtype=np.int64) * 1_000_000
    meta = {bag.SCENARIO_NAME_KEY: "hill", bag.SCENARIO_TEXT_KEY: "road:\n  slope: 0.05\n"}
    with bag.BagWriter(path, compression=compression, chunk_size=chunk_size, metadata=meta) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        w.add_topic("/ev/phase_currents", "std_msgs/msg/Float64MultiArray")
        w.add_topic("/ev/hall", "std_msgs/msg/UInt8MultiArray")
        w.add_topic("/ev/wheel_speed", "std_msgs/msg/Float64")
        w.add_topic("/ev/plant_state", "std_msgs/msg/Float64MultiArray")
        w.write_batch("/ev/phase_currents", t_fast, cdr.float64_multiarray(currents))
        w.write_batch("/ev/hall", t_fast, cdr.uint8_multiarray(hall))
        layout = cdr.MultiArrayLayout.labelled(labels)
        w.write_batch("/ev/plant_state", t_slow, cdr.float64_multiarray(state, layout))
        for t, v in zip(t_slow, speed, strict=False):  # the one-message path
            w.write("/clock", int(t), cdr.clock_bytes(int(t)))
            w.write("/ev/wheel_speed", int(t), cdr.float64_bytes(float(v)))
    return dict(currents=currents, hall=hall, speed=speed, state=state, t_fast=t_fast,
                t_slow=t_slow, labels=labels)


# -- cdr ------------------------------------------------------------------------

def _check_against_rclpy(mine, msg):
    """Same length, rclpy decodes it to an equal message, and it differs from rclpy's own
    bytes only where ours are zero padding (Fast-CDR leaves padding uninitialised)."""
    from rclpy.serialization import deserialize_message, serialize_message
    ref = serialize_message(msg)
    assert len(mine) == len(ref)
    assert deserialize_message(mine, type(msg)) == msg
    a, b = np.frombuffer(mine, np.uint8), np.frombuffer(ref, np.uint8)
    assert np.all((a == b) | (a == 0))


def _check_against_rosbags(mine, msgtype, **fields):
    """Byte-identical to rosbags' independent serializer (which zeroes padding)."""
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    assert mine == bytes(ts.serialize_cdr(ts.types[msgtype](**fields), msgtype))


def test_cdr_float64_and_clock_match_rclpy():
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64
    for v in (0.0, -1.5, 1e300, 3.25):
        _check_against_rclpy(cdr.float64_bytes(v), Float64(data=v))
        _check_against_rosbags(cdr.float64_bytes(v), "std_msgs/msg/Float64", data=v)
    rows = cdr.float64([1.0, 2.0])
    assert rows.shape == (2, 12) and rows[1].tobytes() == cdr.float64_bytes(2.0)
    for t in (0, 1, 999_999_999, 1_000_000_000, 12_345_678_901):
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t, 1_000_000_000)
        _check_against_rclpy(cdr.clock_bytes(t), msg)
        assert cdr.clock_time_ns(cdr.clock_bytes(t)) == t
    assert cdr.clock([5, 1_500_000_000])[1].tobytes() == cdr.clock_bytes(1_500_000_000)


@pytest.mark.parametrize("n", [0, 1, 3, 6])
def test_cdr_multiarrays_match_rclpy(n):
    from std_msgs.msg import Float64MultiArray, UInt8MultiArray
    values = [0.5 * i - 1.0 for i in range(n)]
    _check_against_rclpy(cdr.float64_multiarray_bytes(values), Float64MultiArray(data=values))
    ints = [i % 2 for i in range(n)]
    _check_against_rclpy(cdr.uint8_multiarray_bytes(ints), UInt8MultiArray(data=ints))
    batch = cdr.float64_multiarray(np.array([values, values]).reshape(2, n))
    assert batch[0].tobytes() == cdr.float64_multiarray_bytes(values)


def test_cdr_labelled_layout_matches_rclpy_and_rosbags():
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    labels = contract.PLANT_STATE_LABELS
    values = [float(i) for i in range(len(labels))]
    mine = cdr.float64_multiarray_bytes(values, cdr.MultiArrayLayout.labelled(labels))
    msg = Float64MultiArray(data=values)
    msg.layout.dim = [MultiArrayDimension(label=lb, size=1, stride=1) for lb in labels]
    _check_against_rclpy(mine, msg)
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    dim = ts.types["std_msgs/msg/MultiArrayDimension"]
    layout = ts.types["std_msgs/msg/MultiArrayLayout"](
        dim=[dim(label=lb, size=1, stride=1) for lb in labels], data_offset=0)
    _check_against_rosbags(mine, "std_msgs/msg/Float64MultiArray", layout=layout,
                           data=np.array(values))


def test_cdr_rejects_out_of_range_uint8():
    with pytest.raises(ValueError, match="0..255"):
        cdr.uint8_multiarray([[256]])


# -- definitions -------------------------------------------------------------------

def test_message_definition_has_dependencies_like_rosbag2():
    text = bag.message_definition("std_msgs/msg/Float64MultiArray")
    sep = "\n" + "=" * 80 + "\nMSG: "
    parts = text.split(sep)
    assert [p.split("\n", 1)[0] for p in parts[1:]] == ["std_msgs/MultiArrayLayout",
                                                        "std_msgs/MultiArrayDimension"]
    assert re.search(r"^float64\[\]\s+data\b", parts[0], re.M)
    joint = bag.message_definition("sensor_msgs/msg/JointState")
    assert "MSG: std_msgs/Header\n" in joint and "MSG: builtin_interfaces/Time\n" in joint
    assert bag.type_description_hash("std_msgs/msg/Float64").startswith("RIHS01_")
    with pytest.raises(bag.BagError, match="no .msg file"):
        bag.message_definition("nonexistent_msgs/msg/Nothing")


def test_definitions_and_hashes_equal_the_sample_bag():
    """The schemas and type hashes written now are those in the committed sample."""
    from mcap.reader import make_reader
    sample = Path(__file__).resolve().parents[2] / "bags" / "paper_2022_sample"
    meta = bag.read_metadata(sample)
    hashes = {e["topic_metadata"]["type"]: e["topic_metadata"]["type_description_hash"]
              for e in meta["topics_with_message_count"]}
    with open(bag.mcap_path(sample), "rb") as f:
        schemas = make_reader(f).get_summary().schemas.values()
    assert len(schemas) == len(hashes) > 3
    for schema in schemas:
        assert bag.message_definition(schema.name) == schema.data.decode()
        assert bag.type_description_hash(schema.name) == hashes[schema.name]


# -- writing and reading -----------------------------------------------------------------

@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_round_trip_both_readers(tmp_path, compression):
    path = tmp_path / "run"
    exp = _write_sample(path, compression, chunk_size=16 * 1024)
    conns, msgs = _rosbags_read(path)
    n, m = len(exp["t_fast"]), len(exp["t_slow"])
    assert conns == {"/clock": ("rosgraph_msgs/msg/Clock", m),
                     "/ev/phase_currents": ("std_msgs/msg/Float64MultiArray", n),
                     "/ev/hall": ("std_msgs/msg/UInt8MultiArray", n),
                     "/ev/wheel_speed": ("std_msgs/msg/Float64", m),
                     "/ev/plant_state": ("std_msgs/msg/Float64MultiArray", m)}
    times = [t for _, t, _ in msgs]
    assert times == sorted(times)
    got = np.array([x.data for tp, _, x in msgs if tp == "/ev/phase_currents"])
    np.testing.assert_array_equal(got, exp["currents"])
    got = [x.data for tp, _, x in msgs if tp == "/ev/wheel_speed"]
    np.testing.assert_array_equal(got, exp["speed"])

    decoded = list(bag.read_messages(path, ["/ev/hall", "/ev/plant_state"]))
    hall = np.array([list(x.data) for tp, _, _, x in decoded if tp == "/ev/hall"])
    np.testing.assert_array_equal(hall, exp["hall"])
    state = [x for tp, _, _, x in decoded if tp == "/ev/plant_state"]
    assert [d.label for d in state[0].layout.dim] == list(exp["labels"])
    np.testing.assert_array_equal(np.array([x.data for x in state]), exp["state"])

    a = bag.read_arrays(path, "/ev/plant_state")
    assert a.labels == exp["labels"]
    np.testing.assert_array_equal(a.data, exp["state"])
    np.testing.assert_array_equal(a.time_ns, exp["t_slow"])
    np.testing.assert_array_equal(bag.read_arrays(path, "/ev/hall").data, exp["hall"])
    np.testing.assert_array_equal(bag.read_arrays(path, "/ev/phase_currents").data,
                                  exp["currents"])
    np.testing.assert_allclose(bag.read_arrays(path, "/clock").data, exp["t_slow"] * 1e-9)

    info = bag.info(path)
    assert info["message_count"] == 2 * n + 3 * m
    assert info["compression"] == [compression]
    assert info["chunk_count"] > 1
    assert bag.read_scenario(path) == bag.RecordedScenario("hill", "road:\n  slope: 0.05\n")


def test_metadata_yaml_is_rosbag2_v9(tmp_path):
    path = tmp_path / "run"
    w = bag.BagWriter(path, metadata={"k": "v"})
    # Written at open, with zero counts, so a killed writer still leaves one.
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["message_count"] == 0
    assert meta["relative_file_paths"] == ["run_0.mcap"]
    w.add_topic("/x", "std_msgs/msg/Float64")
    w.write("/x", 5, cdr.float64_bytes(1.0))
    w.write("/x", 25, cdr.float64_bytes(2.0))
    w.close()
    text = (path / "metadata.yaml").read_text()
    assert "&id" not in text  # no YAML anchors for yaml-cpp
    meta = yaml.safe_load(text)["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    assert meta["starting_time"] == {"nanoseconds_since_epoch": 5}
    assert meta["duration"] == {"nanoseconds": 20}
    assert meta["custom_data"] == {"k": "v"}
    (topic,) = meta["topics_with_message_count"]
    assert topic["message_count"] == 2
    tm = topic["topic_metadata"]
    assert tm["type"] == "std_msgs/msg/Float64" and tm["serialization_format"] == "cdr"
    assert tm["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert tm["offered_qos_profiles"][0]["history"] == "keep_all"
    assert tm["type_description_hash"].startswith("RIHS01_")
    # MCAP side: ros2 profile, ros2msg schema, cdr channel with QoS metadata.
    from mcap.reader import make_reader
    with open(path / "run_0.mcap", "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
    (schema,) = summary.schemas.values()
    (channel,) = summary.channels.values()
    assert schema.encoding == "ros2msg" and schema.data.decode() == \
        bag.message_definition("std_msgs/msg/Float64")
    assert channel.message_encoding == "cdr"
    assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["history"] == "keep_all"


def test_writer_refuses_non_empty_dir_and_bad_args(tmp_path):
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "f").write_text("x")
    with pytest.raises(bag.BagError, match="already exists"):
        bag.BagWriter(tmp_path / "old")
    with pytest.raises(bag.BagError, match="unknown compression"):
        bag.BagWriter(tmp_path / "new", compression="gzip")
    with bag.BagWriter(tmp_path / "ok") as w, \
            pytest.raises(bag.BagError, match="add_topic first"):
        w.write("/missing", 0, b"")


def test_read_arrays_sorts_overlapping_chunks(tmp_path):
    # Two topics written out of log-time order across chunks.
    with bag.BagWriter(tmp_path / "b", chunk_size=1024) as w:
        w.add_topic("/a", "std_msgs/msg/Float64")
        for t in list(range(100, 200)) + list(range(0, 100)):
            w.write("/a", t, cdr.float64_bytes(float(t)))
    a = bag.read_arrays(tmp_path / "b", "/a")
    np.testing.assert_array_equal(a.time_ns, np.arange(200))
    np.testing.assert_array_equal(a.data, np.arange(200.0))


def _chunk_spans(path):
    from mcap.reader import make_reader
    with open(bag.mcap_path(path), "rb") as f:
        summary = make_reader(f).get_summary()
    return [(ci.message_start_time, ci.message_end_time) for ci in summary.chunk_indexes]


@pytest.mark.parametrize("batch", [False, True])
def test_chunks_span_at_most_the_chunk_interval(tmp_path, batch):
    t = np.arange(2000, dtype=np.int64) * 1_000_000  # 2 s of log time at 1 kHz
    with bag.BagWriter(tmp_path / "b", chunk_size=1 << 30, chunk_interval=0.25) as w:
        w.add_topic("/a", "std_msgs/msg/Float64")
        if batch:
            w.write_batch("/a", t, cdr.float64(t * 1e-9))
        else:
            for ti in t:
                w.write("/a", int(ti), cdr.float64_bytes(ti * 1e-9))
    spans = _chunk_spans(tmp_path / "b")
    assert len(spans) >= 8
    assert all(end - start <= 250_000_000 for start, end in spans)
    np.testing.assert_array_equal(bag.read_arrays(tmp_path / "b", "/a").time_ns, t)


def test_export_csv_sample_and_hold(tmp_path):
    with bag.BagWriter(tmp_path / "b") as w:
        w.add_topic("/fast", "std_msgs/msg/Float64")
        w.add_topic("/slow", "std_msgs/msg/Float64MultiArray")
        for i in range(4):
            w.write("/fast", i * 10, cdr.float64_bytes(float(i)))
        w.write("/slow", 15, cdr.float64_multiarray_bytes([7.0, 8.0]))
    out = tmp_path / "x.csv"
    assert bag.export_csv(tmp_path / "b", ["/fast", "/slow"], out) == 5
    lines = out.read_text().splitlines()
    assert lines[0] == "time,/fast,/slow[0],/slow[1]"
    assert lines[1] == "0.000000000,0.0,,"
    assert lines[3] == "0.000000015,1.0,7.0,8.0"
    assert lines[4] == "0.000000020,2.0,7.0,8.0"


# -- recovery ----------------------------------------------------------------------

def _chunk_messages_before(path, cut):
    """Messages in the chunks that end before byte ``cut`` (from the complete file's index)."""
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    total = 0
    for ci in summary.chunk_indexes:
        if ci.chunk_start_offset + ci.chunk_length <= cut:
            with open(path, "rb") as f:
                for off in ci.message_index_offsets.values():
                    f.seek(off + 11)
                    total += int.from_bytes(f.read(4), "little") // 16
    return total


@pytest.mark.parametrize("fraction", [0.3, 0.77, 0.999])
def test_recover_truncated_file(tmp_path, fraction):
    full = tmp_path / "full"
    _write_sample(full, chunk_size=8 * 1024)
    data = (full / "full_0.mcap").read_bytes()
    cut = int(len(data) * fraction)
    bad = tmp_path / "bad"
    bad.mkdir()
    # As left by a killed writer: the metadata.yaml written at open names the file.
    (bad / "full_0.mcap").write_bytes(data[:cut])
    shutil.copy(full / "metadata.yaml", bad / "metadata.yaml")
    with pytest.raises(bag.BagError, match="recover"):
        bag.info(bad)
    expected = _chunk_messages_before(full / "full_0.mcap", cut)
    result = bag.recover(bad)
    assert result.recovered
    assert result.message_count == expected > 0
    # The original is kept byte for byte.
    assert (bad / "full_0.mcap.truncated").read_bytes() == data[:cut]
    conns, msgs = _rosbags_read(bad)
    assert len(msgs) == expected
    assert sum(1 for _ in bag.read_messages(bad)) == expected
    meta = bag.read_metadata(bad)
    assert meta["message_count"] == expected
    assert meta["custom_data"][bag.SCENARIO_NAME_KEY] == "hill"
    # Recovering again is a no-op, and never overwrites the kept original.
    assert not bag.recover(bad).recovered


def test_unclosed_writer_loses_at_most_the_open_chunk(tmp_path):
    """A copy of the file of a writer still running (as a SIGKILL leaves it) recovers
    every message older than one chunk interval."""
    w = bag.BagWriter(tmp_path / "live", chunk_interval=0.1, metadata={"k": "v"})
    w.add_topic("/a", "std_msgs/msg/Float64")
    t = np.arange(1000, dtype=np.int64) * 1_000_000
    for ti in t:
        w.write("/a", int(ti), cdr.float64_bytes(float(ti)))
    cut = tmp_path / "cut"
    shutil.copytree(tmp_path / "live", cut)
    w.close()
    result = bag.recover(cut)
    assert result.recovered
    got = bag.read_arrays(cut, "/a")
    kept = int(np.count_nonzero(t < t[-1] - 100_000_000))
    assert kept <= len(got.time_ns) < len(t)
    np.testing.assert_array_equal(got.data, t[:len(got.time_ns)].astype(float))
    assert bag.custom_data(cut)["k"] == "v"


def test_recover_without_metadata_yaml_uses_mcap_copy(tmp_path):
    full = tmp_path / "full"
    _write_sample(full, chunk_size=8 * 1024)
    data = (full / "full_0.mcap").read_bytes()
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "bad_0.mcap").write_bytes(data[:len(data) // 2])
    result = bag.recover(bad)
    assert result.recovered and result.message_count > 0
    assert bag.read_scenario(bad).name == "hill"


@pytest.mark.graph
def test_cli_info_recover_export(tmp_path):
    path = tmp_path / "run"
    _write_sample(path, n=200)
    env = dict(os.environ)

    def run(*args):
        return subprocess.run([sys.executable, "-m", "halfev_ros.tools.bag", *map(str, args)],
                              capture_output=True, text=True, env=env, timeout=60)

    r = run("info", path)
    assert r.returncode == 0 and "/ev/phase_currents" in r.stdout and "Count: 200" in r.stdout
    r = run("export", path, "--topics", "/ev/wheel_speed", "--out", tmp_path / "w.csv")
    assert r.returncode == 0 and (tmp_path / "w.csv").read_text().startswith("time,/ev/wheel")
    r = run("info", tmp_path / "missing")
    assert r.returncode == 2 and "does not exist" in r.stderr and "Traceback" not in r.stderr
    data = (path / "run_0.mcap").read_bytes()
    (path / "run_0.mcap").write_bytes(data[:len(data) // 2])
    r = run("info", path)
    assert r.returncode == 2 and "halfev-bag recover" in r.stderr
    r = run("recover", path)
    assert r.returncode == 0 and "recovered" in r.stdout
    assert run("info", path).returncode == 0
