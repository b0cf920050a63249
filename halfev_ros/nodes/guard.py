# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Input checks, rejection counting and the lockstep watchdog shared by the nodes.

A rejected message is replaced by a documented safe value (so lockstep keeps
its one-message-per-tick pairing), counted per topic, reported with a
throttled warning and summarised on the ``diagnostics`` topic
(std_msgs/String, JSON, latched, at most once per second of wall time)::

    {"node": "/plant", "rejected": {"gates": 3}, "faults": ["..."], ...node fields}

Safe values: ``hall`` malformed -> code 000 (commutation opens every
switch, the current PI sees a zero pair current); a well-formed but invalid
Hall code (000, 111) is counted and passed on, with the same effect;
``phase_currents`` malformed or non-finite -> [0, 0, 0]; ``duty`` outside
[-1, 1] or non-finite -> 0; ``current_ref``, ``wheel_speed``, ``speed_ref``
non-finite -> 0; ``gates`` of wrong length, outside [0, 1], non-finite or with
shoot-through (upper + lower duty > 1 on a leg) -> all switches open. A message
whose bytes do not deserialize at all (malformed CDR) is rejected the same way.

Messages dropped before they reach the node (:mod:`halfev_ros.nodes.pinning`)
are counted by kind: ``foreign`` (another publisher than the pinned producer),
``lost`` (a gap in the producer's sequence numbers), ``repeated`` and ``stale``
(paced: older than its validity); they take no tick. ``held_back`` counts
outputs that waited for a stalled reader (:mod:`halfev_ros.nodes.backpressure`).
"""

import json
import math
import time

from std_msgs.msg import String

from halfev_ros.nodes.common import LATCHED_QOS


LOG_PERIOD = 2.0   # s between two log messages about the same kind of message and topic
# what a count of :meth:`InputGuard.count` means
KINDS = {"foreign": "from a foreign publisher, dropped", "lost": "lost (sequence gap)",
         "repeated": "repeated, dropped", "stale": "older than their validity, dropped",
         "held_back": "held back by a stalled reader, sent late"}


class InputGuard:
    def __init__(self, node):
        self.node = node
        self.rejected = {}
        self.dropped = {}      # kind -> {topic: messages}, see the module docstring
        self.faults = []
        self.pins = None       # the node's ProducerPins, if any
        self._logged = {}      # (kind, topic) -> monotonic time [s] of its last log message
        self._dirty = False
        self.extra = None      # optional callable -> dict of node fields for every diagnostics
        self.periodic = False  # publish every second even when nothing changed (paced plant)
        self.diag_pub = node.create_publisher(String, "diagnostics", LATCHED_QOS)
        self.diag_timer = node.create_timer(1.0, self.publish_diagnostics, clock=node.steady_clock)

    # ---- checks -------------------------------------------------------------------------
    def reject(self, topic, reason):
        self.rejected[topic] = self.rejected.get(topic, 0) + 1
        self._dirty = True
        if self._log_due(("rejected", topic)):
            self.node.get_logger().warning(f"rejected a '{topic}' message: {reason} (safe value "
                                           f"applied; {self.rejected[topic]} so far)")

    def count(self, kind, topic, n=1):
        """``n`` messages of ``topic`` dropped before the node (``kind``: foreign, lost, ...)."""
        per_topic = self.dropped.setdefault(kind, {})
        per_topic[topic] = per_topic.get(topic, 0) + n
        self._dirty = True
        if self._log_due((kind, topic)):
            self.node.get_logger().warning(f"'{topic}': {n} message(s) {KINDS.get(kind, kind)} "
                                           f"({per_topic[topic]} so far)")

    def _log_due(self, key):
        """At most one message per ``key`` every LOG_PERIOD [s] (a flood must not cost a log
        call per message: rclpy's own throttle inspects the caller's frame every time)."""
        now = time.monotonic()
        if now - self._logged.get(key, -math.inf) < LOG_PERIOD:
            return False
        self._logged[key] = now
        return True

    def mark(self):
        """Something worth a fresh diagnostics message happened (e.g. a fault cleared)."""
        self._dirty = True

    def fault(self, text):
        self.faults.append(text)
        self._dirty = True
        self.node.get_logger().error(text)

    def hall_code(self, d):
        """Packed Hall code of [HA, HB, HC]; 0 (invalid: all switches off) if malformed."""
        if d is None:
            self.reject("hall", "malformed message")
            return 0
        if len(d) != 3 or d[0] > 1 or d[1] > 1 or d[2] > 1:
            self.reject("hall", f"expected 3 values of 0 or 1, got {list(d)}")
            return 0
        code = 4 * d[0] + 2 * d[1] + d[2]   # the packing of model.commutation.hall_from_bits
        if code == 0 or code == 7:
            self.reject("hall", f"invalid Hall code {d[0]}{d[1]}{d[2]} (a sensor fault): all "
                        "switches off")
        return code

    def vector(self, d, topic, n, safe):
        """``d`` if it holds ``n`` finite values, else ``safe`` (counted and reported)."""
        if d is None:
            self.reject(topic, "malformed message")
            return safe
        if len(d) != n:
            self.reject(topic, f"expected {n} values, got {len(d)}")
            return safe
        # any NaN or inf makes the sum non-finite, and non-finite * 0 is NaN (one builtin call)
        if sum(d) * 0.0 != 0.0:
            self.reject(topic, f"non-finite value in {d}")
            return safe
        return d

    def scalar(self, x, topic, safe, lo=-math.inf, hi=math.inf):
        """``x`` if finite and within [lo, hi], else ``safe`` (counted and reported)."""
        if x is None:
            self.reject(topic, "malformed message")
            return safe
        if not (lo <= x <= hi) or x != x or x in (math.inf, -math.inf):
            self.reject(topic, f"expected a finite value in [{lo}, {hi}], got {x}")
            return safe
        return x

    # ---- lockstep watchdog ---------------------------------------------------------------
    WATCH_PERIOD = 0.25  # s

    def watch(self, queues, missing, timeout):
        """Stop the node if inputs wait longer than ``timeout`` [s] for their partner.

        Nothing is noted per message: every input either lengthens a queue or
        completes a tick, so the watchdog compares the tick count and queue
        lengths between its checks. A check that comes late (this executor
        was busy elsewhere, e.g. a first-call compile) restarts the wait.
        """
        self._queues = queues
        self._missing = missing
        self._timeout = timeout
        self._seen = None
        self._since = None
        self._checked = None
        self.node.create_timer(self.WATCH_PERIOD, self._check, clock=self.node.steady_clock)

    def _check(self):
        if self.node.finished:
            return
        now = self.node.now_steady()
        seen = (getattr(self.node, "tick", 0), self._queues.lengths())
        late = self._checked is not None and now - self._checked > 4 * self.WATCH_PERIOD
        self._checked = now
        if seen != self._seen or late or not self._queues.pending():
            self._seen = seen
            self._since = now
            return
        if now - self._since > self._timeout:
            topic, producer = self._missing()
            tick = getattr(self.node, "tick", "?")
            self.node.fail(f"lockstep: no '{topic}' message from node '{producer}' for tick "
                           f"{tick} within {self._timeout:g} s (waiting inputs: "
                           f"{self._queues.pending()})")

    def diagnostics(self):
        """The diagnostics payload now (a dict)."""
        out = {"node": self.node.get_fully_qualified_name(), "rejected": dict(self.rejected),
               "faults": self.faults[-20:]}
        out.update({kind: dict(per_topic) for kind, per_topic in self.dropped.items()})
        if self.pins is not None:
            out.update(self.pins.diagnostics())
        if self.extra is not None:
            out.update(self.extra())
        return out

    def publish_diagnostics(self):
        """Publish when something changed, or every second when ``periodic``."""
        if not self._dirty and not self.periodic:
            return
        self._dirty = False
        self.diag_pub.publish(String(data=json.dumps(self.diagnostics())))
