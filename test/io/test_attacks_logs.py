# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Attacks on the logs and the storage under them, and on parameter ranges.

Each test damages real files (copies of bags/paper_2022_sample, a small
tmpfs, a read-only mount, a file where a directory is expected) or sets real
parameters, then asserts what the tools did (exit code, message) and what
happened to the data. docs/robustness.md ("Logs and storage") says what is
promised.
"""

import contextlib
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from halfev_ros.config.params import ConfigError, load_config
from halfev_ros.io import bag
from halfev_ros.resources import bags_dir

SAMPLE = bags_dir("paper_2022_sample")
FLIP_BYTES = 64
SMALL_FS = 1 << 20          # bytes: a RUN_S run of short_test writes more than this
RUN_S = 1.5                 # s of sim time (the whole scenario)
ENOSPC_OR_EFBIG = ("errno 28", "errno 27")   # full tmpfs, or the RLIMIT_FSIZE fallback


# ---- helpers --------------------------------------------------------------------------------
def _sample_copy(tmp_path, name="copy"):
    dst = tmp_path / name
    shutil.copytree(SAMPLE, dst)
    return dst


def _mcap(bag_dir):
    return bag_dir / f"{os.path.basename(SAMPLE)}_0.mcap"


def _chunks(path):
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        return make_reader(f).get_summary().chunk_indexes


def _flip(path, offset, n):
    data = bytearray(path.read_bytes())
    for i in range(offset, offset + n):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def _cli(module, *args, env=None, preexec_fn=None, timeout=120):
    return subprocess.run([sys.executable, "-m", module, *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=timeout, preexec_fn=preexec_fn)


def _mount(target, options):
    """Mount a tmpfs at ``target``; False where mounting is not allowed (no root).

    ``HALFEV_TEST_NO_MOUNT=1`` forces the fallbacks, to test them where mount works.
    """
    target.mkdir(parents=True, exist_ok=True)
    if os.environ.get("HALFEV_TEST_NO_MOUNT"):
        return False
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(target)],
                       capture_output=True)
    return r.returncode == 0


def _umount(target):
    subprocess.run(["umount", "-l", str(target)], capture_output=True)


@contextlib.contextmanager
def _small_fs(tmp_path):
    """``(directory, limit)`` with room for ``SMALL_FS`` bytes.

    A real size-limited tmpfs where mount works (``limit(n)`` is then ``None``);
    otherwise a plain directory, and ``limit(n)`` a child-process pre-exec hook
    setting RLIMIT_FSIZE to ``n`` bytes (a write then fails with EFBIG, not ENOSPC).
    """
    target = tmp_path / "small"
    if _mount(target, f"size={SMALL_FS}"):
        try:
            yield target, lambda n: None
        finally:
            _umount(target)
        return

    def limit(n):
        def hook():
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # a failed write, not a kill
            resource.setrlimit(resource.RLIMIT_FSIZE, (n, n))
        return hook
    yield target, limit


def _no_traceback(r):
    assert "Traceback" not in r.stdout + r.stderr, r.stderr[-3000:]


# ---- damaged chunks -------------------------------------------------------------------------
@pytest.mark.graph   # runs the command-line tools as processes
def test_64_byte_flip_in_a_chunk_fails_every_reader_with_its_place(tmp_path, ros_env):
    copy = _sample_copy(tmp_path)
    ci = _chunks(_mcap(copy))[1]
    _flip(_mcap(copy), ci.chunk_start_offset + ci.chunk_length // 2, FLIP_BYTES)
    for read in (lambda: bag.info(copy), lambda: bag.read_arrays(copy, "/plant_state"),
                 lambda: list(bag.read_raw(copy, ["/phase_currents"])),
                 lambda: next(bag.read_messages(copy, ["/duty"]))):
        with pytest.raises(bag.BagCorruptError) as err:
            read()
        text = str(err.value)
        assert f"bytes {ci.chunk_start_offset}-" in text
        assert "CRC" in text or "cannot be decompressed" in text
        assert f"{ci.message_start_time / 1e9:.6f}" in text and "/phase_currents" in text
        assert [d.offset for d in err.value.damage] == [ci.chunk_start_offset]
    r = _cli("halfev_ros.tools.bag", "info", copy)
    assert r.returncode == 2 and "corrupt" in r.stderr and "halfev-bag recover" in r.stderr
    _no_traceback(r)
    r = _cli("halfev_ros.tools.bag", "export", copy, "--topics", "/wheel_speed",
             "--out", tmp_path / "w.csv")
    assert r.returncode == 2 and "corrupt" in r.stderr and not (tmp_path / "w.csv").exists()
    r = _cli("halfev_ros.tools.report", copy, "--out", tmp_path / "report", "--no-figures")
    assert r.returncode == 2 and "corrupt" in r.stderr
    _no_traceback(r)
    r = _cli("halfev_ros.tools.replay", copy, env=ros_env)
    assert r.returncode == 2 and "corrupt" in r.stderr and "bytes" in r.stderr
    _no_traceback(r)


def test_one_byte_flip_anywhere_in_the_chunks_is_found(tmp_path):
    copy = _sample_copy(tmp_path)
    pristine = _mcap(copy).read_bytes()
    rng = np.random.default_rng(12)
    for ci in _chunks(_mcap(copy)):
        # past the chunk record's head: the compressed records
        offset = int(rng.integers(ci.chunk_start_offset + 64,
                                  ci.chunk_start_offset + ci.chunk_length))
        _mcap(copy).write_bytes(pristine)
        _flip(_mcap(copy), offset, 1)
        with pytest.raises(bag.BagCorruptError) as err:
            bag.read_arrays(copy, "/wheel_speed")
        assert [d.offset for d in err.value.damage] == [ci.chunk_start_offset], offset
    _mcap(copy).write_bytes(pristine)
    assert bag.info(copy)["message_count"] == bag.info(SAMPLE)["message_count"]


def _chunk_times(path, ci):
    """``{topic: log times}`` of the messages in the chunk of chunk index ``ci``."""
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        channels = make_reader(f).get_summary().channels
        out = {}
        for cid, offset in ci.message_index_offsets.items():
            f.seek(offset + 11)                       # opcode, length, channel id
            n = int.from_bytes(f.read(4), "little")
            pairs = np.frombuffer(f.read(n), dtype="<u8").reshape(-1, 2)
            out[channels[cid].topic] = pairs[:, 0].astype(np.int64)
    return out


@pytest.mark.graph   # runs the command-line tools as processes
def test_recover_drops_only_the_damaged_chunk_and_keeps_the_original(tmp_path):
    copy = _sample_copy(tmp_path)
    ci = _chunks(_mcap(copy))[1]
    lost = _chunk_times(_mcap(copy), ci)
    _flip(_mcap(copy), ci.chunk_start_offset + ci.chunk_length // 2, FLIP_BYTES)
    damaged = _mcap(copy).read_bytes()
    r = _cli("halfev_ros.tools.bag", "recover", copy)
    assert r.returncode == 0 and "dropped chunk" in r.stdout, r.stderr
    assert f"bytes {ci.chunk_start_offset}-" in r.stdout
    kept = copy / (_mcap(copy).name + ".damaged")
    assert kept.read_bytes() == damaged             # the original is kept, unchanged
    # Every message outside the dropped chunk is back, with its value; none of the chunk's.
    types = bag.topic_types(SAMPLE)
    for topic in (t for t, ty in types.items() if ty in bag.ARRAY_TYPES):
        a = bag.read_arrays(SAMPLE, topic)
        inside = np.isin(a.time_ns, lost[topic])
        assert inside.sum() == len(lost[topic]) > 0, topic
        got = bag.read_arrays(copy, topic)
        assert np.array_equal(got.time_ns, a.time_ns[~inside]), topic
        assert np.array_equal(got.data, a.data[~inside]), topic
    total = bag.info(SAMPLE)["message_count"]
    assert bag.info(copy)["message_count"] == total - sum(len(t) for t in lost.values())
    r = _cli("halfev_ros.tools.bag", "recover", copy)   # a second run: nothing left to do
    assert r.returncode == 0 and "already complete" in r.stdout


def test_one_byte_flip_in_a_message_index_is_found_and_repaired(tmp_path):
    # Message indexes lie outside the chunks: the sample bag has no data-section CRC,
    # so each index is compared with its chunk's records.
    copy = _sample_copy(tmp_path)
    ci = _chunks(_mcap(copy))[2]
    index_at = min(ci.message_index_offsets.values())
    _flip(_mcap(copy), index_at + 15 + 3, 1)    # a log time byte of the first entry
    with pytest.raises(bag.BagCorruptError, match="message index") as err:
        bag.read_arrays(copy, "/wheel_speed")
    assert [d.offset for d in err.value.damage] == [ci.chunk_start_offset]
    result = bag.recover(copy)
    assert result.recovered and result.dropped == ()   # the chunk is sound: index rebuilt
    assert result.message_count == bag.info(SAMPLE)["message_count"]
    for topic in ("/plant_state", "/phase_currents"):
        a, b = bag.read_arrays(SAMPLE, topic), bag.read_arrays(copy, topic)
        assert np.array_equal(a.time_ns, b.time_ns) and np.array_equal(a.data, b.data)


def test_new_bags_carry_a_data_section_crc_that_covers_the_indexes(tmp_path):
    from mcap.records import DataEnd
    from mcap.stream_reader import StreamReader

    from halfev_ros.io.cdr.message import float64_bytes, float64_from_bytes
    out = tmp_path / "new"
    with bag.BagWriter(out, chunk_size=4096) as w:
        for k in range(2000):
            w.write(w.add_topic("/x", "std_msgs/msg/Float64") if k == 0 else "/x", k * 1000,
                    float64_bytes(float(k)))
    path = out / "new_0.mcap"
    with open(path, "rb") as f:
        ends = [r for r in StreamReader(f).records if isinstance(r, DataEnd)]
    assert ends[0].data_section_crc != 0
    values = [float64_from_bytes(d) for _, _, _, d in bag.read_raw(out)]
    assert values == [float(k) for k in range(2000)]
    ci = _chunks(path)[3]
    _flip(path, min(ci.message_index_offsets.values()) + 15 + 8, 1)   # an index offset
    with pytest.raises(bag.BagCorruptError, match="message index"):
        bag.read_arrays(out, "/x")


# ---- files that are not what they claim -----------------------------------------------------
GARBAGE_METADATA = [b"\x00\xff\xfe binary", b"rosbag2_bagfile_information: [1, 2",
                    b"- just\n- a list\n", b"rosbag2_bagfile_information: 5\n",
                    b"rosbag2_bagfile_information:\n  relative_file_paths: 3\n",
                    b"rosbag2_bagfile_information:\n  topics_with_message_count: [7]\n"]


@pytest.mark.parametrize("garbage", GARBAGE_METADATA)
def test_garbage_metadata_yaml_is_a_clean_error(tmp_path, garbage):
    copy = _sample_copy(tmp_path)
    (copy / "metadata.yaml").write_bytes(garbage)
    mcap_before = _mcap(copy).read_bytes()
    for call in (bag.info, bag.custom_data, bag.recover, lambda b: bag.read_arrays(b, "/duty")):
        with pytest.raises(bag.BagError, match="metadata.yaml"):
            call(copy)
    assert sorted(os.listdir(copy)) == ["metadata.yaml", _mcap(copy).name]
    assert _mcap(copy).read_bytes() == mcap_before


@pytest.mark.graph   # runs the command-line tools as processes
def test_garbage_metadata_yaml_cli_exit_code(tmp_path):
    copy = _sample_copy(tmp_path)
    (copy / "metadata.yaml").write_bytes(GARBAGE_METADATA[1])
    for cmd in ("info", "recover", "scenario"):
        r = _cli("halfev_ros.tools.bag", cmd, copy)
        assert r.returncode == 2 and "metadata.yaml" in r.stderr, (cmd, r.stderr)
        _no_traceback(r)


@pytest.mark.graph   # runs the command-line tools as processes
def test_a_file_that_is_not_mcap(tmp_path):
    readme = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
        os.path.abspath(__file__)))), "README.md")
    r = _cli("halfev_ros.tools.bag", "info", readme)
    assert r.returncode == 2 and "not an MCAP file" in r.stderr
    assert "recover" not in r.stderr
    _no_traceback(r)
    fake = tmp_path / "fake"
    fake.mkdir()
    shutil.copy(readme, fake / "fake_0.mcap")
    with pytest.raises(bag.NotMcapError):
        bag.recover(fake)
    assert os.listdir(fake) == ["fake_0.mcap"]   # not renamed, nothing added
    r = _cli("halfev_ros.tools.bag", "recover", fake)
    assert r.returncode == 2 and "not an MCAP file" in r.stderr


# ---- storage faults -------------------------------------------------------------------------
def _launch(ros_env, record, duration=1.0, preexec_fn=None):
    return _cli("halfev_ros.tools.launch", "--scenario", "short_test", "--duration", duration,
                "--record", record, env=ros_env, preexec_fn=preexec_fn, timeout=240)


@pytest.mark.graph
def test_recording_into_a_full_file_system_stops_cleanly_and_stays_recoverable(tmp_path,
                                                                                ros_env):
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim import runner
    with _small_fs(tmp_path) as (small, limit):
        out = small / "run"
        r = _launch(ros_env, out, duration=RUN_S, preexec_fn=limit(SMALL_FS))
        assert r.returncode == 2, r.stderr[-3000:]
        _no_traceback(r)
        assert f"{out}/run_0.mcap" in r.stderr and any(e in r.stderr for e in ENOSPC_OR_EFBIG)
        assert "halfev-bag recover" in r.stderr
        with pytest.raises(bag.BagIncompleteError):
            bag.info(out)
        # recover on the full disk: a clean error, the bag as before, and again the same
        before = {n: (out / n).read_bytes() for n in os.listdir(out)}
        for _ in range(2):
            r = _cli("halfev_ros.tools.bag", "recover", out, preexec_fn=limit(SMALL_FS // 3))
            assert r.returncode == 2 and "unchanged" in r.stderr, r.stdout + r.stderr
            assert any(e in r.stderr for e in ENOSPC_OR_EFBIG)
            assert {n: (out / n).read_bytes() for n in os.listdir(out)} == before
        shutil.copytree(out, tmp_path / "moved")
    moved = tmp_path / "moved"
    result = bag.recover(moved)
    assert result.recovered and result.message_count > 1000
    # What was written is the lockstep run itself: a prefix of the offline run.
    sc = Scenario.load("short_test")
    ref = runner.run(load_config(sc.vehicle), sc, RUN_S)
    got = bag.read_arrays(moved, "/plant_state").data
    assert 0 < got.shape[0] < ref.state.shape[0]
    assert np.array_equal(got, ref.state[:got.shape[0]])


@contextlib.contextmanager
def _read_only_dir(tmp_path):
    target = tmp_path / "ro"
    if not _mount(target, "ro,size=1m"):
        pytest.skip("mount not allowed here: no read-only file system to write to")
    try:
        yield target
    finally:
        _umount(target)


@pytest.mark.graph
def test_read_only_directory_and_a_file_in_the_way(tmp_path, ros_env):
    a_file = tmp_path / "a_file"
    a_file.write_text("not a directory")
    cases = [(a_file / "run", "errno 20"), (a_file, "exists")]
    with contextlib.ExitStack() as stack:
        with contextlib.suppress(pytest.skip.Exception):
            cases.append((stack.enter_context(_read_only_dir(tmp_path)) / "run", "errno 30"))
        for out, words in cases:
            r = _launch(ros_env, out, duration=0.05)
            assert r.returncode == 2 and str(out) in r.stderr and words in r.stderr, r.stderr
            _no_traceback(r)
    assert a_file.read_text() == "not a directory"


@pytest.mark.graph
def test_recorder_process_on_a_path_under_a_file_exits_2(tmp_path, ros_env):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    r = _cli("halfev_ros.nodes.recorder", "--ros-args", "-p", f"output:={a_file}/run",
             env=dict(ros_env, ROS_HOME=tempfile.mkdtemp(dir=tmp_path)))
    assert r.returncode == 2 and f"{a_file}/run" in r.stdout + r.stderr
    assert "errno 20" in r.stdout + r.stderr
    _no_traceback(r)


@pytest.mark.graph
def test_recorder_process_stops_by_itself_when_the_disk_is_full(tmp_path, ros_env,
                                                                rclpy_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray

    from halfev_ros.nodes.recorder.node import LOCKSTEP_QOS
    ns = f"/full_{os.getpid()}"
    with _small_fs(tmp_path) as (small, limit):
        out = small / "rec"
        proc = subprocess.Popen(
            [sys.executable, "-m", "halfev_ros.nodes.recorder", "--ros-args", "-r",
             f"__ns:={ns}", "-p", f"output:={out}", "-p", "topics:=[phase_currents]"],
            env=dict(ros_env, ROS_HOME=tempfile.mkdtemp(dir=tmp_path)), text=True,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, preexec_fn=limit(SMALL_FS))
        node = rclpy.create_node("filler", namespace=ns, context=rclpy_context)
        pub = node.create_publisher(Float64MultiArray, "phase_currents", LOCKSTEP_QOS)
        ex = SingleThreadedExecutor(context=rclpy_context)
        ex.add_node(node)
        noise = np.random.default_rng(3).standard_normal(10_000)   # 80 kB, incompressible
        try:
            deadline = time.monotonic() + 60
            while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
            for k in range(2000):           # 160 MB at most: far beyond the 3 MB
                if proc.poll() is not None:
                    break
                pub.publish(Float64MultiArray(data=(noise + k).tolist()))
                ex.spin_once(timeout_sec=0.005)
            text, _ = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
            ex.shutdown()
            node.destroy_node()
        assert proc.returncode == 2, text[-3000:]
        assert "Traceback" not in text and f"{out}/rec_0.mcap" in text
        assert any(e in text for e in ENOSPC_OR_EFBIG)
        shutil.copytree(out, tmp_path / "moved")
    result = bag.recover(tmp_path / "moved")
    got = bag.read_arrays(tmp_path / "moved", f"{ns}/phase_currents").data
    assert result.recovered and got.shape[0] > 0
    # every message up to the cut, in order, exactly as published
    assert np.array_equal(got, noise + np.arange(got.shape[0])[:, None])


# ---- parameter ranges -----------------------------------------------------------------------
@pytest.mark.parametrize("node, key, value, words", [
    ("speed_pi", "kp", 1e12, ["kp", "<= 10000.0", "A s/rad"]),
    ("current_pi", "ki", 1e300, ["ki", "<= 100000.0"]),
    ("speed_pi", "current_limit", 1e9, ["current_limit", "<="]),
    ("current_pi", "back_calculation_gain", 1e30, ["back_calculation_gain", "<="]),
])
def test_gain_ranges_in_the_schema(node, key, value, words):
    with pytest.raises(ConfigError) as err:
        load_config("half_ev", {node: {key: value}})
    for w in words:
        assert w in str(err.value)


@pytest.mark.graph
def test_gains_and_timeouts_refused_at_start_and_at_run_time(rclpy_context):
    from rclpy.parameter import Parameter

    from halfev_ros.nodes.current_pi import CurrentPINode
    from halfev_ros.nodes.plant import PlantNode
    from halfev_ros.nodes.speed_pi import SpeedPINode
    ns = "/attack_params"
    with pytest.raises(ConfigError, match="kp must be <= 10000.0"):
        SpeedPINode(context=rclpy_context, namespace=ns,
                    parameter_overrides=[Parameter("kp", value=1e12)])
    with pytest.raises(ConfigError, match="command_timeout must be >= 0.001"):
        PlantNode(context=rclpy_context, namespace=ns,
                  parameter_overrides=[Parameter("command_timeout", value=1e-300)])
    spi = SpeedPINode(context=rclpy_context, namespace=ns)
    cpi = CurrentPINode(context=rclpy_context, namespace=ns)
    for node in (spi, cpi):
        node.trigger_configure()   # the controllers exist from configure on
    try:
        for node, key, value in ((spi, "kp", 1e12), (cpi, "ki", 1e300),
                                 (cpi, "input_timeout", 1e-300), (spi, "ki", -1.0)):
            before = node.get_parameter(key).value
            res = node.set_parameters([Parameter(key, value=value)])[0]
            assert not res.successful and key in res.reason, (key, res.reason)
            assert "Max: " in res.reason or "must be" in res.reason, res.reason  # the range
            assert node.get_parameter(key).value == before and node.values[key] == before
        assert spi.set_parameters([Parameter("kp", value=80.0)])[0].successful
        assert spi.values["kp"] == 80.0
    finally:
        spi.destroy_node()
        cpi.destroy_node()
