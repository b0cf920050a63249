# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The Foxglove live view: ``halfev-replay --foxglove`` and ``halfev-launch --foxglove`` seen
by a real WebSocket client (``websockets``, subprotocol ``foxglove.sdk.v1``), the layout
file, and the address rules."""

import asyncio
import json
import os
import socket
import struct
import subprocess
import time
from pathlib import Path

import pytest

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

from conftest import tool  # noqa: E402

from halfev_ros import contract  # noqa: E402
from halfev_ros.io import bag  # noqa: E402
from halfev_ros.io.foxglove import FoxgloveError, parse_address  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
BIN = Path(tool("halfev-sim")).parent
SUBPROTOCOL = "foxglove.sdk.v1"
SPEED_LOOP = [t.name for t in contract.TOPICS if t.rate == "speed loop" and
              not t.name.startswith("/")]


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _client(url, seconds, out, stop_after=None, slow=0.0, connect_s=60.0):
    """Connect, subscribe to every advertised channel, collect ``(topic, log_time_ns,
    payload)`` for ``seconds`` or until the server closes; returns (serverInfo, channels).
    ``stop_after`` messages: vanish (close abruptly); ``slow``: s of sleep per message."""
    deadline = time.monotonic() + connect_s
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)
    info, chans, subs = None, {}, {}
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            try:
                m = await asyncio.wait_for(ws.recv(), 0.5)
            except TimeoutError:
                continue
            except websockets.ConnectionClosed:
                break
            if isinstance(m, str):
                d = json.loads(m)
                if d["op"] == "serverInfo":
                    info = d
                elif d["op"] == "advertise":
                    new = []
                    for c in d["channels"]:
                        chans[c["topic"]] = c
                        subs[len(subs) + 1] = c["topic"]
                        new.append({"id": len(subs), "channelId": c["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif m[0] == 1:        # messageData: opcode, subscription id u32, log time u64
                sid, t_ns = struct.unpack_from("<IQ", m, 1)
                out.append((subs[sid], t_ns, bytes(m[13:])))
                if stop_after and len(out) >= stop_after:
                    ws.transport.abort()     # gone without a close handshake
                    return info, chans
                if slow:
                    await asyncio.sleep(slow)
    finally:
        if not (stop_after and len(out) >= stop_after):
            await ws.close()
    return info, chans


def test_addresses_are_loopback_only():
    assert parse_address("8765") == ("127.0.0.1", 8765)
    assert parse_address("127.0.0.1:9000") == ("127.0.0.1", 9000)
    assert parse_address("localhost:0") == ("127.0.0.1", 0)
    assert parse_address("[::1]:9001") == ("::1", 9001)
    for bad in ("0.0.0.0:8765", "192.168.1.5:8765", "example.com:80", "127.0.0.1:99999",
                "127.0.0.1:x", ""):
        with pytest.raises(FoxgloveError):
            parse_address(bad)


def test_old_subprotocol_is_refused():
    """foxglove-sdk 0.30 serves foxglove.sdk.v1 only (HTTP 400 for foxglove.websocket.v1)."""
    from halfev_ros.io.foxglove import LiveView
    view = LiveView("127.0.0.1", 0)
    try:
        async def old():
            async with websockets.connect(view.address,
                                          subprotocols=["foxglove.websocket.v1"]):
                pass
        with pytest.raises(websockets.InvalidStatus) as err:
            asyncio.run(old())
        assert err.value.response.status_code == 400
    finally:
        view.close()


def test_server_threads_run_at_the_lowest_priority():
    """The SDK's sending threads must not take the core of the graph that logs: every one
    of them runs at nice 19 once a view started (read back from /proc)."""
    if not os.path.isdir("/proc/self/task"):
        pytest.skip("no /proc/self/task here")
    from halfev_ros.io.foxglove import LiveView, server_threads
    caller = os.nice(0)
    view = LiveView("127.0.0.1", 0, [("/clock", "rosgraph_msgs/msg/Clock")])
    try:
        threads = server_threads()
        assert threads, "no tokio-* thread of the SDK found"
        assert view.background_threads >= len(threads)
        assert {os.getpriority(os.PRIO_PROCESS, t) for t in threads} == {19}
        assert os.nice(0) == caller   # the caller's own priority unchanged
    finally:
        view.close()


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory):
    out = tmp_path_factory.mktemp("fx") / "run"
    subprocess.run([str(BIN / "halfev-sim"), "--scenario", "short_test", "--duration", "0.2",
                    "--out", str(out), "--format", "mcap"], check=True, capture_output=True,
                   timeout=300)
    return out / "bag"


@pytest.mark.graph   # runs the tools as processes
def test_replay_serves_the_bag(small_bag):
    port = _free_port()
    proc = subprocess.Popen([str(BIN / "halfev-replay"), str(small_bag), "--foxglove",
                             f"127.0.0.1:{port}", "--rate", "0.1", "--current-rate", "0",
                             "--wait-for-subscribers", "30"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out = []
    try:
        info, chans = asyncio.run(_client(f"ws://127.0.0.1:{port}", 60.0, out))
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr
    assert info["op"] == "serverInfo"
    types = bag.topic_types(small_bag)
    assert set(chans) == set(types)
    for topic, c in chans.items():
        assert (c["encoding"], c["schemaEncoding"], c["schemaName"]) == \
            ("cdr", "ros2msg", types[topic])
        assert c["schema"] == bag.message_definition(types[topic])
    # every message of the bag, in order, with its log time (the recorded sim time)
    want = [(topic, t, bytes(data)) for topic, _, t, data in bag.read_raw(small_bag)]
    assert sorted(out, key=lambda m: (m[0], m[1])) == sorted(want, key=lambda m: (m[0], m[1]))
    # decoded as Foxglove decodes them: by the advertised schema
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray
    first = next(p for topic, _, p in out if topic == "/plant_state")
    msg = deserialize_message(first, Float64MultiArray)
    assert [d.label for d in msg.layout.dim] == list(contract.PLANT_STATE_LABELS)


@pytest.mark.graph   # runs the tools as processes
@pytest.mark.parametrize("processes", [False, True], ids=["in_process", "processes"])
def test_launch_serves_the_running_graph(tmp_path, processes):
    """A lockstep run with two clients: one reading everything, one reading slowly (10 ms a
    message) and vanishing after 100 messages; the run completes, the bag is whole, and
    what the first client got is what the bag holds, at the bag's sim times. In one
    process the view is fed by the nodes' publish calls, with --processes by the bridge
    process's readers: the same view."""
    port, rate = _free_port(), 100.0
    rec = tmp_path / "rec"
    env = dict(os.environ, ROS_HOME=str(tmp_path / "ros"))
    proc = subprocess.Popen([str(BIN / "halfev-launch"), "--scenario", "short_test",
                             "--duration", "1.0", "--record", str(rec), "--foxglove",
                             f"127.0.0.1:{port}", "--foxglove-current-rate", str(rate)]
                            + (["--processes"] if processes else []),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    full, gone = [], []

    async def clients():
        url = f"ws://127.0.0.1:{port}"
        return await asyncio.gather(_client(url, 90.0, full),
                                    _client(url, 90.0, gone, stop_after=100, slow=0.01))
    try:
        (info, chans), _ = asyncio.run(clients())
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr[-2000:]
    assert f"Foxglove live view at ws://127.0.0.1:{port}" in stdout
    assert len(gone) == 100
    for topic in SPEED_LOOP + ["/diagnostics", "/clock"]:
        name = topic if topic.startswith("/") else "/" + topic
        assert chans[name]["schemaEncoding"] == "ros2msg"
        assert any(m[0] == name for m in full), name
    recorded = {}
    for topic, _, t, data in bag.read_raw(rec):
        recorded.setdefault(topic, []).append((t, bytes(data)))
    # every speed-loop topic at full rate: what the bag holds, byte for byte, in its order, at
    # its log time (the latest /clock: within one speed-loop tick of the recorder's). The
    # bridge reads best effort so that it never holds the graph back: on a loaded machine a
    # few samples may miss it (at most 5 %), none is altered, repeated or reordered.
    for topic in ["/plant_state", "/wheel_state", "/speed_ref"]:
        got = [(t, p) for name, t, p in full if name == topic]
        want = recorded[topic]
        assert 0.95 * len(want) <= len(got) <= len(want), (topic, len(got), len(want))
        at = 0
        for t, p in got:
            while at < len(want) and not (want[at][1] == p and abs(t - want[at][0]) <= 1_000_000):
                at += 1
            assert at < len(want), (topic, t, "a message the bag does not hold at its time, "
                                    "or out of order")
            at += 1
    # current-loop topics: at most `rate` per second of sim time, each one of the bag's
    got = [(t, p) for name, t, p in full if name == "/phase_currents"]
    assert 0 < len(got) <= rate * 1.0 + 1
    payloads = {p for _, p in recorded["/phase_currents"]}
    assert all(p in payloads for _, p in got)
    assert all(0 <= t <= 1_000_000_000 for _, t, _ in full if _ != "/diagnostics")
    # the recorder lost nothing
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in bag.read_metadata(rec)["topics_with_message_count"]}
    # plant_state: every tick's row and the end-of-run row
    assert counts["/plant_state"] == 1001 and counts["/phase_currents"] == 10000


@pytest.mark.graph   # runs the tools and a user's node as processes
def test_in_process_view_serves_a_role_of_yours_too(tmp_path):
    """In one process the view is fed by our nodes' publish calls; a role played by a node
    of yours (its own process here: --external speed_pi) publishes current_ref outside
    them, and the view reads that topic over DDS instead: served every tick."""
    import signal
    import sys
    env = dict(os.environ, ROS_HOME=str(tmp_path / "ros"))
    user = subprocess.Popen([sys.executable, str(REPO / "test" / "tools" / "user_nodes" /
                                                 "speed_controller.py")],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        proc = subprocess.run([str(BIN / "halfev-launch"), "--scenario", "short_test",
                               "--duration", "0.3", "--external", "speed_pi", "--foxglove",
                               f"127.0.0.1:{_free_port()}"], env=env, capture_output=True,
                              text=True, timeout=300)
    finally:
        user.send_signal(signal.SIGINT)
        try:
            user.wait(timeout=20)
        except subprocess.TimeoutExpired:
            user.kill()
            user.wait()
    assert proc.returncode == 0, proc.stderr[-3000:]
    served, = [ln for ln in proc.stderr.splitlines() if "Foxglove served:" in ln]
    counts = dict(item.rsplit(" ", 1) for item in served.split("served: ", 1)[1].split(", "))
    # 0.3 s: 300 speed-loop ticks; our speed_ref from the publish calls, every one; the
    # user's current_ref read best effort (never holding the run up): on a loaded machine a
    # few may miss the reader, as in the bridge process
    assert counts["/speed_ref"] == "300", served
    assert 0.95 * 300 <= int(counts["/current_ref"]) <= 300, served


def test_layout_file_plots_served_topics():
    layout = json.loads((REPO / "config" / "foxglove" / "halfev.json").read_text())
    served = {"/" + t.name.strip("/") for t in contract.TOPICS + contract.OPTIONAL_TOPICS
              + contract.EVENT_TOPICS}
    labels = contract.PLANT_STATE_LABELS
    plots = {k: v for k, v in layout["configById"].items() if k.startswith("Plot!")}
    titles = {v["title"] for v in plots.values()}
    assert {"speed vs reference [m/s]", "currents [A]", "torque [N m]", "slip [1]",
            "DC power [W]"} <= titles
    for cfg in plots.values():
        for path in cfg["paths"]:
            topic = path["value"].split(".", 1)[0]
            assert topic in served, path
            if topic == "/plant_state":
                index = int(path["value"].split("[", 1)[1].split("]", 1)[0])
                assert labels[index] == path["label"].split(" ", 1)[0], path
    diag = [v for k, v in layout["configById"].items() if k.startswith("DiagnosticSummary!")]
    assert diag and diag[0]["topicToRender"] == "/diagnostics"


def test_bad_address_is_one_line_exit_2(capsys):
    from halfev_ros.tools import launch, replay
    assert launch.main(["--scenario", "short_test", "--foxglove", "0.0.0.0:8765"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "only loopback addresses" in err[0]
    sample = REPO / "bags" / "paper_2022_sample"
    assert replay.main([str(sample), "--foxglove", "127.0.0.1:70000"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "port 0-65535" in err[0]
