# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""metadata.yaml as rosbag2 (kilted) writes it for MCAP with chunk compression: ros_distro,
no rosbag2 compression fields; rosbags opens the bags and does not decompress twice."""

import shutil
import struct

import pytest
import yaml

from halfev_ros.io import bag

N = 50


def _write(path, compression):
    with bag.BagWriter(path, compression=compression, chunk_size=1024) as w:
        cid = w.add_topic("/x", "std_msgs/msg/Float64")
        for k in range(N):
            w.write(cid, k * 1_000_000, b"\x00\x01\x00\x00" + struct.pack("<d", float(k)))
    return path


def _raw_metadata(path):
    with open(path / "metadata.yaml", encoding="utf-8") as f:
        return yaml.safe_load(f)["rosbag2_bagfile_information"]


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_metadata_fields_and_rosbags_reads_it(tmp_path, monkeypatch, compression):
    from rosbags.rosbag2 import Reader
    monkeypatch.delenv("ROS_DISTRO", raising=False)
    path = _write(tmp_path / "b", compression)
    meta = _raw_metadata(path)
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["ros_distro"] == "kilted"
    # chunk compression lives inside the MCAP file: rosbag2's own fields stay empty
    assert (meta["compression_format"], meta["compression_mode"]) == ("", "")
    assert bag.info(path)["compression"] == [compression]
    with Reader(path) as reader:
        assert not reader.compression_format and not reader.compression_mode
        assert reader.ros_distro == "kilted"
        values = [struct.unpack_from("<d", raw, 4)[0] for _, _, raw in reader.messages()]
    assert values == [float(k) for k in range(N)]


def test_ros_distro_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_DISTRO", "rolling")
    assert _raw_metadata(_write(tmp_path / "b", "zstd"))["ros_distro"] == "rolling"


def test_rosbag2_compression_fields_would_decompress_twice(tmp_path):
    """Why the fields stay empty: with rosbag2's file compression declared over a chunk-
    compressed MCAP file, a rosbag2 reader (here rosbags, which follows rosbag2) decompresses
    the .mcap file itself and fails."""
    from rosbags.rosbag2 import Reader
    path = _write(tmp_path / "b", "zstd")
    wrong = tmp_path / "wrong"
    shutil.copytree(path, wrong)
    info = _raw_metadata(wrong)
    info.update(compression_format="zstd", compression_mode="FILE")
    with open(wrong / "metadata.yaml", "w", encoding="utf-8") as f:
        yaml.safe_dump({"rosbag2_bagfile_information": info}, f)
    with pytest.raises(Exception, match="(?i)zstandard|decompress|frame"), \
            Reader(wrong) as reader:
        list(reader.messages())
