# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The Foxglove live view: a WebSocket server (``foxglove-sdk``) serving CDR messages with
their ROS 2 schemas, without ROS.

Foxglove (app or web) connects to ``ws://HOST:PORT`` (the SDK's subprotocol
``foxglove.sdk.v1``); every topic is a channel of message encoding ``cdr`` whose schema
is the full ``ros2msg`` definition of its type, so Foxglove decodes the messages as
it decodes a rosbag2 MCAP file. A message's log time is its sim time [ns].

The SDK queues the outgoing messages of each client (``BACKLOG`` messages) and drops the
oldest when a client reads too slowly: :meth:`LiveView.log` never waits for a client,
and a client that goes away is forgotten. The server's threads run at the lowest CPU
priority, so sending never takes the core of the graph that logs. Only loopback
addresses are served (the view has no authentication).
"""

from __future__ import annotations

import ipaddress
import os
import threading
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

from halfev_ros.errors import UserError
from halfev_ros.io.bag.msgdefs import message_definition

if TYPE_CHECKING:   # the SDK is imported when a view starts, not with this module
    from foxglove.websocket import (
        ChannelView,
        Client,
        ClientChannel,
        Parameter,
        PlaybackControlRequest,
        PlaybackState,
    )

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DEFAULT_ADDRESS = f"{DEFAULT_HOST}:{DEFAULT_PORT}"
BACKLOG = 4096              # outgoing messages queued per client before the oldest is dropped
NICE = 19                   # the CPU priority of the server's threads (the lowest)
SUBPROTOCOL = "foxglove.sdk.v1"


class FoxgloveError(UserError):
    """A bad ``--foxglove`` address, or the server cannot start (port in use)."""


def parse_address(text: object, option: str = "--foxglove") -> tuple[str, int]:
    """``(host, port)`` of ``[HOST:]PORT``; :class:`FoxgloveError` unless the host is a
    loopback address (``127.0.0.1``, ``::1``, ``localhost``) and 0 <= port <= 65535
    (0: any free port)."""
    text = str(text).strip()
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = DEFAULT_HOST, text
    host = host.strip("[]") or DEFAULT_HOST
    try:
        number = int(port)
        if not 0 <= number <= 65535:
            raise ValueError
    except ValueError:
        raise FoxgloveError(f"{option} {text!r}: expected [HOST:]PORT with a port 0-65535, "
                            f"e.g. {DEFAULT_ADDRESS}") from None
    if host != "localhost":
        try:
            loopback = ipaddress.ip_address(host).is_loopback
        except ValueError:
            loopback = False
        if not loopback:
            raise FoxgloveError(f"{option} {text!r}: only loopback addresses are served "
                                "(127.0.0.1, ::1, localhost); the view has no authentication, "
                                "use an SSH tunnel to see it from another host")
    return ("127.0.0.1" if host == "localhost" else host), number


class _Listener:
    """The SDK's server listener (``foxglove.websocket.ServerListener``): notes the first
    subscription and the channels subscribed to, ignores the rest."""

    def __init__(self, event: threading.Event, every: threading.Event,
                 channels: int) -> None:
        self.event, self.every, self.channels = event, every, channels
        self._subscribed: set[int] = set()   # channel ids with a subscription

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.event.set()
        self._subscribed.add(channel.id)
        if len(self._subscribed) >= self.channels:
            self.every.set()

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        pass

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        pass

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        pass

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        pass

    def on_get_parameters(self, client: Client, param_names: list[str],
                          request_id: str | None = None) -> list[Parameter]:
        return []

    def on_set_parameters(self, client: Client, parameters: list[Parameter],
                          request_id: str | None = None) -> list[Parameter]:
        return []

    def on_parameters_subscribe(self, param_names: list[str]) -> None:
        pass

    def on_parameters_unsubscribe(self, param_names: list[str]) -> None:
        pass

    def on_connection_graph_subscribe(self) -> None:
        pass

    def on_connection_graph_unsubscribe(self) -> None:
        pass

    def on_playback_control_request(self, playback_control_request: PlaybackControlRequest
                                    ) -> PlaybackState | None:
        return None   # never asked: the server does not offer playback control


class LiveView:
    """A Foxglove WebSocket server with one channel per topic (ros2msg schema, cdr)."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 topics: Iterable[tuple[str, str]] = (), name: str = "halfev_ros",
                 listen: bool = False) -> None:
        """``topics``: ``[(topic, type)]`` advertised from the start (a channel added while
        a client connects can miss that client's subscription: add them all here)."""
        import foxglove
        before = _thread_ids()
        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        for topic, type_name in topics:
            self.add_topic(topic, type_name)
        # with ``listen``: set when a client subscribes to a channel (a replay waits for it
        # before playing). The SDK calls the listener from its own thread under the GIL;
        # a busy live bridge would hold the clients' subscriptions up, so it listens not
        self.subscribed = threading.Event()
        # set once every channel advertised from the start has a subscription: a client
        # subscribes to its channels in one request, which the SDK hands over one by one
        self.all_subscribed = threading.Event()
        listener = _Listener(self.subscribed, self.all_subscribed, len(self._channels))
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port,
                                                context=self._context,
                                                server_listener=listener if listen else None,
                                                message_backlog_size=BACKLOG)
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
            raise FoxgloveError(f"--foxglove {host}:{port}: the server cannot start ({exc})"
                                ) from None
        self.host, self.port = host, self.server.port
        # the threads the server started (named once they run) and the runtime's
        self.background_threads = _lower_priority((_thread_ids() - before) | server_threads())

    @property
    def address(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def add_topic(self, topic: str, type_name: str) -> None:
        """Advertise ``topic`` of ROS type ``pkg/msg/Name`` (once)."""
        if topic in self._channels:
            return
        fg = self._foxglove
        schema = fg.Schema(name=type_name, encoding="ros2msg",
                           data=message_definition(type_name).encode("utf-8"))
        self._channels[topic] = fg.Channel(topic, schema=schema, message_encoding="cdr",
                                           context=self._context)

    def channel_log(self, topic: str) -> Callable[..., None]:
        """The SDK's ``log`` of ``topic``'s channel (called ``(cdr_bytes, log_time=ns)``), for a
        caller that sends many messages of one topic."""
        return self._channels[topic].log

    def log(self, topic: str, cdr_bytes: bytes | bytearray | memoryview, log_time_ns: int) -> None:
        """Send one CDR message of ``topic`` (added first) with its log time [ns]."""
        self._channels[topic].log(bytes(cdr_bytes), log_time=int(log_time_ns))

    def close(self) -> None:
        for ch in self._channels.values():
            ch.close()
        self._channels.clear()
        self.server.stop()


def _thread_ids() -> set[int]:
    """The ids of this process's threads (Linux; empty elsewhere)."""
    try:
        return {int(t) for t in os.listdir("/proc/self/task")}
    except OSError:
        return set()


def server_threads() -> set[int]:
    """The ids of the SDK's runtime threads (named ``tokio-...``; one runtime a process)."""
    found = set()
    for tid in _thread_ids():
        try:
            with open(f"/proc/self/task/{tid}/comm", encoding="utf-8") as f:
                if f.read().startswith("tokio-"):
                    found.add(tid)
        except OSError:   # ended meanwhile
            pass
    return found


def _lower_priority(threads: set[int]) -> int:
    """Give the SDK's server threads the lowest CPU priority (nice 19, per thread on Linux);
    returns how many. Each message logged wakes a sending thread: at normal priority it
    often took the core of the thread that logged (a lockstep run's one thread), and a
    ``log`` call then lasted 100-300 us instead of 3 (measured, 10 % of the calls); at
    nice 19 the senders run on the core the graph leaves idle. Under a full machine the
    client then reads late, or loses the oldest messages (``BACKLOG``), never the graph."""
    lowered = 0
    for tid in threads:
        try:
            os.setpriority(os.PRIO_PROCESS, tid, NICE)
            lowered += 1
        except OSError:   # the thread ended, or no such call here
            pass
    return lowered


class Decimator:
    """Keeps at most ``rate`` messages per second of log time of a topic (the first one, then
    the first at or after each ``1/rate`` s); ``rate`` 0 keeps every message."""

    def __init__(self, rate_hz: float) -> None:
        self.period_ns = int(round(1e9 / rate_hz)) if rate_hz > 0 else 0
        self._next: dict[str, int] = {}

    def keep(self, topic: str, t_ns: int) -> bool:
        if not self.period_ns:
            return True
        due = self._next.get(topic)
        if due is not None and t_ns < due:
            return False
        self._next[topic] = t_ns + self.period_ns
        return True


def current_loop(topic: str) -> bool:
    """True for a current-loop tick topic (``/car1/phase_currents``), served decimated."""
    from halfev_ros.contract import TICK_LOOP
    return TICK_LOOP.get(topic.rsplit("/", 1)[-1]) == "current"


def serve_bag(view: LiveView, path: str | os.PathLike[str], rate: float = 1.0,
              current_rate: float = 0.0, start_offset: float = 0.0,
              should_stop: Callable[[], bool] | None = None,
              clock: Callable[[], float] | None = None) -> int:
    """Send the messages of bag ``path`` to ``view`` (made with the bag's topics,
    ``bag.topic_types(path).items()``) in log-time order, paced at ``rate``
    times the recorded pace (log time stays the recorded sim time); current-loop topics
    at most ``current_rate`` per second of log time (0: all). Returns the messages sent."""
    import time

    from halfev_ros.io import bag
    clock = clock or time.monotonic
    decimate = Decimator(current_rate)
    t0_log: int | None = None
    wall0 = 0.0
    sent = 0
    start_ns = None
    for topic, _, t_ns, data in bag.read_raw(path):
        if should_stop is not None and should_stop():
            break
        if start_ns is None:
            start_ns = t_ns + int(round(start_offset * 1e9))
        if t_ns < start_ns:
            continue
        if current_loop(topic) and not decimate.keep(topic, t_ns):
            continue
        if t0_log is None:
            t0_log, wall0 = t_ns, clock()
        ahead = (t_ns - t0_log) / 1e9 / rate - (clock() - wall0)
        if ahead > 0:
            time.sleep(ahead)
        view.log(topic, data, t_ns)
        sent += 1
    return sent
