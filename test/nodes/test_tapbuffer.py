# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The recorder's batch path for tapped topics writes what the per-message path writes."""

import time

import numpy as np
from mcap.reader import make_reader

from halfev_ros.io import bag
from halfev_ros.nodes.recorder.stamping import TopicStats, tick_callback
from halfev_ros.nodes.recorder.tapbuffer import TapBuffer

TYPE = "std_msgs/msg/Float64"
START_NS = 1_500_000_000   # 1.5 s
RATES = {"/ev/a": 10_000.0, "/ev/b": 1_000.0, "/ev/c": 3.0}   # 1/3 s: rounding in every step


class _Closed:
    closed = False


def _payloads(rng, n, size):
    return [bytes(rng.integers(0, 256, size, dtype=np.uint8)) for _ in range(n)]


def _messages(path):
    """``{topic: [(log_time, publish_time, sequence, bytes)]}`` in the file's order."""
    out = {}
    with open(bag.mcap_path(path), "rb") as f:
        for _, channel, m in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append(
                (m.log_time, m.publish_time, m.sequence, m.data))
    return out


def _record(path, feeds, batched, *, flushes, chunk_size=4096):
    """Write ``feeds`` ({topic: [bytes]}) one topic after another, in ``flushes`` rounds."""
    writer = bag.BagWriter(str(path), chunk_size=chunk_size, chunk_interval=3600.0)
    buffers, callbacks, stats = {}, {}, {}
    for topic, rate in RATES.items():
        s = stats[topic] = TopicStats(topic, TYPE, writer.add_topic(topic, TYPE))
        if batched:
            buffers[topic] = TapBuffer(s, START_NS, rate, writer.fast_batch_writer(),
                                       writer.fast_writer())
            callbacks[topic] = buffers[topic].sink()
        else:
            callbacks[topic] = tick_callback(_Closed(), s, writer.fast_writer(), START_NS, rate)
    for part in range(flushes):
        for topic, msgs in feeds.items():
            k = len(msgs) // flushes
            for data in msgs[part * k:(part + 1) * k if part < flushes - 1 else None]:
                callbacks[topic](data)
        for buffer in buffers.values():
            buffer.flush(time.monotonic())
    for topic, buffer in buffers.items():
        buffer.close()
        callbacks[topic](b"late")   # after close: not taken
        buffer.flush(time.monotonic())
    writer.close()
    return {t: s.received for t, s in stats.items()}


def test_batches_write_the_log_times_sequences_and_bytes_of_single_writes(tmp_path):
    rng = np.random.default_rng(7)
    feeds = {"/ev/a": _payloads(rng, 2500, 12), "/ev/b": _payloads(rng, 700, 28),
             "/ev/c": _payloads(rng, 40, 8)}
    one = _record(tmp_path / "one", feeds, batched=False, flushes=1)
    for flushes in (1, 3, 7):
        got = _record(tmp_path / f"batch{flushes}", feeds, batched=True, flushes=flushes)
        assert got == one == {t: len(m) for t, m in feeds.items()}
        assert _messages(tmp_path / f"batch{flushes}") == _messages(tmp_path / "one")
    # the 1/3 s topic's times: start + round(n / 3 s), independently of both paths
    times = [m[0] for m in _messages(tmp_path / "batch3")["/ev/c"]]
    assert times == [START_NS + int(round(n * 1e9 / 3.0)) for n in range(40)]


def test_messages_of_varying_size_go_one_at_a_time_with_the_same_result(tmp_path):
    rng = np.random.default_rng(8)
    feeds = {topic: [bytes(rng.integers(0, 256, int(rng.integers(1, 40)), dtype=np.uint8))
                     for _ in range(300)] for topic in RATES}
    _record(tmp_path / "one", feeds, batched=False, flushes=1)
    _record(tmp_path / "batch", feeds, batched=True, flushes=4)
    assert _messages(tmp_path / "batch") == _messages(tmp_path / "one")


def test_held_messages_count_as_received_and_the_chunk_age_starts_at_their_arrival(tmp_path):
    writer = bag.BagWriter(str(tmp_path / "b"), chunk_interval=0.5)
    stats = TopicStats("/ev/a", TYPE, writer.add_topic("/ev/a", TYPE))
    buffer = TapBuffer(stats, 0, 1000.0, writer.fast_batch_writer(), writer.fast_writer())
    sink = buffer.sink()
    for _ in range(5):
        sink(b"\x00\x01\x00\x00" + bytes(8))
    assert (buffer.held(), stats.received, writer.counts().get("/ev/a", 0)) == (5, 0, 0)
    # held since a second ago: the chunk they open is already older than chunk_interval
    buffer.flush(time.monotonic() - 1.0)
    assert (buffer.held(), stats.received) == (0, 5)
    writer.flush_if_due()
    assert writer._mcap._chunk.wall_start is None   # closed into the file at once
    writer.close()
    assert bag.read_summary(tmp_path / "b")[0].statistics.message_count == 5


def test_a_batch_older_than_the_open_chunk_makes_it_as_old_as_the_batch(tmp_path):
    # /clock is written as it comes and opens the chunk; the tick topics' batch that joins
    # it arrived earlier: the chunk's age (what a killed recorder can lose) counts from then
    writer = bag.BagWriter(str(tmp_path / "b"), chunk_interval=0.5)
    clock = writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    stats = TopicStats("/ev/a", TYPE, writer.add_topic("/ev/a", TYPE))
    buffer = TapBuffer(stats, 0, 1000.0, writer.fast_batch_writer(), writer.fast_writer())
    sink = buffer.sink()
    for _ in range(3):
        sink(b"\x00\x01\x00\x00" + bytes(8))
    writer.fast_writer()(clock, 2_000_000, b"\x00\x01\x00\x00" + bytes(8))
    writer.flush_if_due()
    assert writer._mcap._chunk.wall_start is not None   # just opened: not due
    buffer.flush(time.monotonic() - 1.0)
    writer.flush_if_due()
    assert writer._mcap._chunk.wall_start is None   # as old as the batch: closed
    writer.close()
    assert bag.read_summary(tmp_path / "b")[0].statistics.message_count == 4
