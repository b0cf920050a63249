# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Scenarios as data: a timeline of segments with speed reference, road, slope and wind.

A scenario file (``config/scenarios/<name>.yaml``) names a default vehicle, the
initial speed, per-segment speed forms (``hold``, ``ramp``, ``cycle``), road, slope,
wind and (motor bench) load torque, and optional fault ``events:``
(:mod:`halfev_ros.config.faults`). Plain keys are SI; ``_kmh`` and ``_deg`` suffixes
convert. File shape and keys: docs/modules.md, "config/scenario.py". No ROS imports.
"""

import bisect
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from halfev_ros.config.faults import parse_events
from halfev_ros.config.params import ConfigError, read_yaml, resolve_config_file
from halfev_ros.config.yamlsafe import MAX_BYTES
from halfev_ros.model.plant.roads import ROADS
from halfev_ros.units import MPS_PER_KMH

DEG = math.pi / 180.0     # rad per degree
# Longest scenario [s] accepted (a day; the shipped ones last minutes): a run allocates its
# recording from the duration, so an absurd one is refused here, not by the memory.
MAX_DURATION_S = 86400.0

_SEGMENT_KEYS = {"name", "duration", "hold", "hold_kmh", "ramp", "ramp_kmh", "ramp_time", "cycle",
                 "road", "slope", "slope_deg", "wind", "wind_kmh", "load_torque"}
_TOP_KEYS = {"name", "description", "source", "vehicle", "initial", "road", "slope", "slope_deg",
             "wind", "wind_kmh", "load_torque", "segments", "events"}


@dataclass
class Segment:
    name: str
    start: float          # s
    duration: float       # s
    road: str
    slope: float          # rad, uphill positive
    wind: float           # m/s head wind
    load_torque: float    # N m (motor bench)
    kind: str             # 'hold', 'ramp' or 'cycle'
    v0: float = 0.0       # m/s
    v1: float = 0.0       # m/s
    ramp_time: float = 0.0
    cycle_t: npt.NDArray[np.float64] | None = None   # s, a cycle's time from its start
    cycle_v: npt.NDArray[np.float64] | None = None   # m/s

    def speed(self, t: float) -> float:
        """Reference vehicle speed [m/s] at absolute time ``t`` inside the segment."""
        tau = t - self.start
        if self.kind == "hold":
            return self.v0
        if self.kind == "ramp":
            if tau >= self.ramp_time:
                return self.v1
            return self.v0 + (self.v1 - self.v0) * (tau / self.ramp_time)
        assert self.cycle_t is not None and self.cycle_v is not None   # kind "cycle": both set
        return float(np.interp(tau, self.cycle_t, self.cycle_v))


def _number(seg, key, where, default=None, positive=False, nonneg=False):
    for k, scale in ((key, 1.0), (key + "_kmh", MPS_PER_KMH), (key + "_deg", DEG)):
        if k in seg:
            v = seg[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"{where}: {k} must be a finite number, got {v!r}")
            v = float(v) * scale
            if positive and not v > 0:
                raise ConfigError(f"{where}: {k} must be > 0, got {seg[k]!r}")
            if nonneg and v < 0:
                raise ConfigError(f"{where}: {k} must be >= 0, got {seg[k]!r}")
            return v
    return default


def _pair(seg, key, where):
    for k, scale in ((key, 1.0), (key + "_kmh", MPS_PER_KMH)):
        if k in seg:
            v = seg[k]
            if (not isinstance(v, (list, tuple)) or len(v) != 2
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                               and math.isfinite(x) for x in v)):
                raise ConfigError(f"{where}: {k} must be a list [from, to] of two numbers, "
                                  f"got {v!r}")
            if min(v) < 0:
                raise ConfigError(f"{where}: {k} speeds must be >= 0, got {v!r}")
            return float(v[0]) * scale, float(v[1]) * scale
    return None


def _speed_form(s, seg, sw, duration):
    """Fill the speed reference of segment ``s`` from its mapping ``seg``; returns the
    duration [s] (a cycle's own when ``duration`` is None)."""
    if s.kind == "hold":
        s.v0 = s.v1 = _number(seg, "hold", sw, nonneg=True)
    elif s.kind == "ramp":
        s.v0, s.v1 = _pair(seg, "ramp", sw)
        s.ramp_time = _number(seg, "ramp_time", sw, default=duration, positive=True)
        if s.ramp_time is None:
            raise ConfigError(f"{sw}: ramp needs ramp_time or duration [s]")
    else:
        from halfev_ros.config.cycles import load_cycle
        try:
            s.cycle_t, s.cycle_v = load_cycle(str(seg["cycle"]))
        except (ValueError, OSError) as exc:
            raise ConfigError(f"{sw}: cycle {seg['cycle']!r}: {exc}") from None
        s.cycle_t = s.cycle_t - s.cycle_t[0]
        s.v0, s.v1 = float(s.cycle_v[0]), float(s.cycle_v[-1])
        if duration is None:
            duration = float(s.cycle_t[-1])
    return duration


def _segment(seg, where, i, start, defaults):
    """The :class:`Segment` of mapping ``seg``, number ``i`` (from 0), starting at ``start`` [s].

    :param defaults: the scenario's ``(road, slope, wind, load_torque)``
    """
    sw = f"{where}: segment {i + 1}"
    if not isinstance(seg, dict):
        raise ConfigError(f"{sw}: must be a mapping, got {seg!r}")
    unknown = set(seg) - _SEGMENT_KEYS
    if unknown:
        raise ConfigError(f"{sw}: unknown key(s) {sorted(unknown)}, expected some of "
                          f"{sorted(_SEGMENT_KEYS)}")
    d_road, d_slope, d_wind, d_load = defaults
    road = seg.get("road", d_road)
    if road not in ROADS:
        raise ConfigError(f"{sw}: road must be one of {list(ROADS)}, got {road!r}")
    slope = _number(seg, "slope", sw, default=d_slope)
    if abs(slope) >= math.pi / 4:
        raise ConfigError(f"{sw}: slope must be within +-45 degrees, "
                          f"got {math.degrees(slope):.1f}")
    wind = _number(seg, "wind", sw, default=d_wind)
    load = _number(seg, "load_torque", sw, default=d_load)
    duration = _number(seg, "duration", sw, positive=True)
    forms = [k for k in ("hold", "ramp", "cycle")
             if any(x.startswith(k) and x != "ramp_time" for x in seg)]
    if len(forms) != 1:
        raise ConfigError(f"{sw}: give exactly one speed form of hold/hold_kmh, ramp/ramp_kmh "
                          f"or cycle, got {forms or 'none'}")
    s = Segment(str(seg.get("name", f"segment {i + 1}")), start, 0.0, road, slope, wind, load,
                forms[0])
    duration = _speed_form(s, seg, sw, duration)
    if duration is None:
        raise ConfigError(f"{sw}: duration [s] is required")
    if duration > MAX_DURATION_S:
        what = f"cycle {seg['cycle']!r} spans" if s.kind == "cycle" else "duration"
        raise ConfigError(f"{sw}: {what} {duration:g} s, more than the {MAX_DURATION_S:g} s "
                          "a scenario may last")
    if s.kind == "ramp" and s.ramp_time > duration:
        raise ConfigError(f"{sw}: ramp_time {s.ramp_time:g} s is longer than the segment "
                          f"({duration:g} s): the ramp would not reach its end speed; shorten "
                          "ramp_time or lengthen duration")
    s.duration = duration
    return s


class Scenario:
    """A validated scenario: speed reference and environment as functions of sim time."""

    def __init__(self, data: Any, source: str = "<dict>", text: str | None = None):
        where = source
        if not isinstance(data, dict) or not isinstance(data.get("scenario"), dict):
            raise ConfigError(f"{where}: expected a top-level 'scenario:' mapping")
        sc = data["scenario"]
        unknown = set(sc) - _TOP_KEYS
        if unknown:
            raise ConfigError(f"{where}: scenario: unknown key(s) {sorted(unknown)}, "
                              f"expected some of {sorted(_TOP_KEYS)}")
        self.source = source
        self.text = text if text is not None else yaml.safe_dump(data, sort_keys=False)
        self.name = str(sc.get("name", os.path.splitext(os.path.basename(source))[0]))
        self.description = str(sc.get("description", ""))
        self.vehicle = str(sc.get("vehicle", "half_ev"))
        init = sc.get("initial", {}) or {}
        if not isinstance(init, dict):
            raise ConfigError(f"{where}: scenario.initial must be a mapping, "
                              "e.g. {speed_kmh: 60}")
        self.initial_speed = _number(init, "speed", f"{where}: scenario.initial", default=0.0,
                                     nonneg=True)
        defaults = (sc.get("road", "dry"),
                    _number(sc, "slope", f"{where}: scenario", default=0.0),
                    _number(sc, "wind", f"{where}: scenario", default=0.0),
                    _number(sc, "load_torque", f"{where}: scenario", default=0.0))
        segs = sc.get("segments")
        if not isinstance(segs, list) or not segs:
            raise ConfigError(f"{where}: scenario.segments must be a non-empty list")
        self.segments = []
        t = 0.0
        for i, seg in enumerate(segs):
            s = _segment(seg, where, i, t, defaults)
            self.segments.append(s)
            t += s.duration
        self.duration = t
        if t > MAX_DURATION_S:
            raise ConfigError(f"{where}: scenario.segments last {t:g} s, more than the "
                              f"{MAX_DURATION_S:g} s a scenario may last")
        # scheduled faults (FaultError is a ConfigError naming the event and key)
        self.events = parse_events(sc.get("events"), f"{where}: scenario", ROADS)
        self._starts = [s.start for s in self.segments]
        self._last = 0   # the segment found last: runs ask for the same one many times in a row

    @classmethod
    def load(cls, name_or_path: str) -> "Scenario":
        """Load a scenario by name (config/scenarios) or path; ConfigError on any user error.

        The path is only opened and read, never passed to a shell.
        """
        path = resolve_config_file(name_or_path, "scenario")
        try:
            with open(path, encoding="utf-8") as fh:
                text = fh.read(MAX_BYTES + 1)   # a larger file is refused by read_yaml
        except UnicodeDecodeError:
            raise ConfigError(f"scenario file {path}: not a UTF-8 text file "
                              "(expected YAML)") from None
        except OSError as exc:
            raise ConfigError(f"scenario file {path}: cannot read file ({exc.strerror})") from None
        data = read_yaml(path)
        scenario = cls(data, path, text)
        try:
            resolve_config_file(scenario.vehicle, "vehicle")
        except ConfigError as exc:
            raise ConfigError(f"{path}: scenario.vehicle: {exc}") from None
        return scenario

    def segment_index(self, t: float) -> int:
        """Index of the segment holding sim time ``t`` [s] (clipped to the first and last)."""
        starts = self._starts
        i = self._last
        n = len(starts)
        if starts[i] <= t and (i + 1 == n or t < starts[i + 1]):
            return i
        i = min(max(bisect.bisect_right(starts, t) - 1, 0), n - 1)
        self._last = i
        return i

    def segment_at(self, t: float) -> Segment:
        return self.segments[self.segment_index(t)]

    def speed_ref(self, t: float) -> float:
        """Vehicle speed reference [m/s] at sim time ``t`` [s]."""
        return self.segment_at(t).speed(t)

    def environment(self, t: float) -> tuple[str, float, float, float]:
        """(road, slope [rad], head wind [m/s], load torque [N m]) at sim time ``t``."""
        s = self.segment_at(t)
        return s.road, s.slope, s.wind, s.load_torque

    def initial_environment(self) -> tuple[str, float, float, float]:
        return self.environment(0.0)
