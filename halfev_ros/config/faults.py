# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A scenario's fault events checked and parsed into :class:`halfev_ros.model.faults.Event`.

One mapping per fault, e.g. ``{fault: dc_sag, at: 1.0, duration: 0.3, voltage: 150.0}``;
the kinds (:data:`KINDS`), their settings and timing: docs/robustness.md, "Fault
injection". A bad event is a :class:`FaultError` naming the event and the key. The
run-time side (which faults are active, what the sensors report) is
:mod:`halfev_ros.model.faults`. No ROS imports here.
"""

import math
from collections.abc import Collection
from typing import Any

from halfev_ros.config.params import ConfigError
from halfev_ros.model.faults import PHASES, Event

KINDS = ("hall_stuck", "hall_invalid", "current_sensor", "dc_sag", "road")
_TIMING_KEYS = {"fault", "name", "at", "at_x", "duration", "length"}
_KIND_KEYS = {
    "hall_stuck": {"code"},
    "hall_invalid": {"code"},
    "current_sensor": {"phase", "offset", "gain"},
    "dc_sag": {"voltage", "fraction"},
    "road": {"road"},
}


class FaultError(ConfigError):
    """An invalid fault description; the message names the event and the key."""


def _num(ev, key, where, default=None, lo=None, hi=None, positive=False):
    if key not in ev:
        return default
    v = ev[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise FaultError(f"{where}: {key} must be a finite number, got {v!r}")
    v = float(v)
    if positive and not v > 0:
        raise FaultError(f"{where}: {key} must be > 0, got {v!r}")
    if lo is not None and v < lo:
        raise FaultError(f"{where}: {key} must be >= {lo}, got {v!r}")
    if hi is not None and v > hi:
        raise FaultError(f"{where}: {key} must be <= {hi}, got {v!r}")
    return v


def parse_event(ev: Any, where: str, roads: Collection[str]) -> Event:
    """Validate one event mapping; returns an :class:`Event`.

    :param roads: the road surface names accepted by the ``road`` kind
    """
    if not isinstance(ev, dict):
        raise FaultError(f"{where}: must be a mapping like "
                         f"{{fault: dc_sag, at: 1.0, voltage: 150}}, got {ev!r}")
    kind = ev.get("fault")
    if kind not in KINDS:
        raise FaultError(f"{where}: fault must be one of {list(KINDS)}, got {kind!r}")
    unknown = set(ev) - _TIMING_KEYS - _KIND_KEYS[kind]
    if unknown:
        raise FaultError(f"{where}: unknown key(s) {sorted(unknown)} for fault {kind}, "
                         f"expected some of {sorted(_TIMING_KEYS | _KIND_KEYS[kind])}")
    e = Event(kind, str(ev.get("name", kind)))
    e.at = _num(ev, "at", where, lo=0.0)
    e.at_x = _num(ev, "at_x", where)
    if (e.at is None) == (e.at_x is None):
        raise FaultError(f"{where}: give exactly one start, at [s] or at_x [m]")
    e.duration = _num(ev, "duration", where, positive=True)
    e.length = _num(ev, "length", where, positive=True)
    if e.length is not None and e.at_x is None:
        raise FaultError(f"{where}: length [m] needs a position start at_x [m]")
    if e.length is not None and e.duration is not None:
        raise FaultError(f"{where}: give duration [s] or length [m], not both")
    s = e.settings
    if kind == "hall_stuck":
        if "code" in ev:
            s["code"] = _code(ev["code"], where, valid=True)
    elif kind == "hall_invalid":
        s["code"] = _code(ev.get("code", 0), where, valid=False)
    elif kind == "current_sensor":
        phase = ev.get("phase", "a")
        if phase not in PHASES:
            raise FaultError(f"{where}: phase must be one of {list(PHASES)}, got {phase!r}")
        s["phase"] = phase
        s["offset"] = _num(ev, "offset", where, default=0.0)
        s["gain"] = _num(ev, "gain", where, default=1.0, lo=0.0, hi=10.0)
    elif kind == "dc_sag":
        if ("voltage" in ev) == ("fraction" in ev):
            raise FaultError(f"{where}: dc_sag needs exactly one of voltage [V] or fraction "
                             "(of the nominal bus)")
        if "voltage" in ev:
            s["voltage"] = _num(ev, "voltage", where, positive=True, hi=2000.0)
        else:
            s["fraction"] = _num(ev, "fraction", where, positive=True, hi=1.0)
    elif kind == "road":
        road = ev.get("road")
        if road not in roads:
            raise FaultError(f"{where}: road must be one of {list(roads)}, got {road!r}")
        s["road"] = road
    return e


def _code(v, where, valid):
    if isinstance(v, bool) or not isinstance(v, int):
        raise FaultError(f"{where}: code must be an integer (packed HA HB HC), got {v!r}")
    if valid and not 1 <= v <= 6:
        raise FaultError(f"{where}: code of hall_stuck must be a valid Hall code 1..6, got {v}")
    if not valid and v not in (0, 7):
        raise FaultError(f"{where}: code of hall_invalid must be 0 (000) or 7 (111), got {v}")
    return v


def parse_events(items: Any, where: str, roads: Collection[str]) -> tuple[Event, ...]:
    """Validate a scenario's ``events:`` list; returns a tuple of :class:`Event`."""
    if items is None:
        return ()
    if not isinstance(items, list):
        raise FaultError(f"{where}: events must be a list of fault mappings")
    return tuple(parse_event(ev, f"{where}: event {i + 1}", roads) for i, ev in enumerate(items))
