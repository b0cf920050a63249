# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The report's view of a bag (:class:`Log`): plant state, references, current-loop series."""

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from halfev_ros.io import bag
from halfev_ros.io.cdr.columns import battery_voltage_column
from halfev_ros.io.cdr.message import battery_voltage_from_bytes
from halfev_ros.sim.summary import Span, scenario_spans
from halfev_ros.tools.report import stored
from halfev_ros.tools.report.common import FloatArray, Progress, ReportError, step_of
from halfev_ros.tools.report.faults import fault_windows
from halfev_ros.tools.report.markers import run_marks
from halfev_ros.tools.report.odom import read_odometry
from halfev_ros.tools.report.source import Topics, check_bag

REQUIRED_LABELS = ("vehicle_speed", "wheel_speed", "dc_power")
FAST_TOPICS = ("phase_currents", "duty", "hall")   # current-loop series, when the bag has them


BATTERY_TYPE = "sensor_msgs/msg/BatteryState"
# the scalar topics sampled at the plant_state times
REFERENCES = ("speed_ref", "current_ref", "traction_ref")


class Log:
    """The report's view of a bag: plant state, references and current-loop series.

    Times are s (log time = sim time). ``state[label]`` are the ``plant_state``
    columns at times ``t``; ``speed_ref``, ``current_ref`` and ``traction_ref`` (None
    unless the traction node ran) are sampled at ``t`` (latest value at or before).
    ``fast`` maps ``phase_currents`` and ``duty`` to ``(time, values)`` when the bag has
    them. ``odom`` is the :class:`~halfev_ros.tools.report.odom.Odometry` of the bag's
    ``odom`` topic, or None. ``faults`` lists the fault windows ``(name, kind, start, end)``.
    """

    def __init__(self, path: str | os.PathLike[str], namespace: str | None = None,
                 progress: Progress | None = None, layout: str | None = None) -> None:
        self.path = os.fspath(path)
        step = step_of(progress)
        check_bag(self.path)
        self.custom = bag.custom_data(self.path)
        ns = namespace if namespace is not None else self.custom.get("halfev.namespace")
        self.topics = Topics(bag.topic_types(self.path), ns)
        if namespace is not None:
            self.topics.check_namespace()
        data = self._read_topics()
        self.t, self.state = self._plant_state(data, step)
        self.speed_ref = self._at_state_times("speed_ref", data, step)
        self.current_ref = self._at_state_times("current_ref", data, step)
        # traction control's limited reference (current_pi's input then), None without it
        self.traction_ref = self._at_state_times("traction_ref", data, step)
        self.fast: dict[str, tuple[FloatArray, FloatArray]] = {}
        for name in FAST_TOPICS:
            topic = self.topics.find(name)
            if topic is None:
                continue
            step(f"reading {topic}")
            arr = bag.arrays_of(topic, data[topic])
            if len(arr.time_ns):
                self.fast[name] = (arr.time, arr.data)
        # odom (odom.Odometry), None in bags written before the topic existed
        self.odom = read_odometry(self.path, self.topics, step, data)
        # dc_bus voltage [V] (t, v) at the speed loop, None without the topic
        self.dc_voltage = self._dc_voltage(data, step)
        del data
        # run-time parameter changes and lifecycle transitions (markers.run_marks)
        self.marks = run_marks(self.path)
        self.scenario_name = self.custom.get(bag.SCENARIO_NAME_KEY, "")
        self.warnings: list[str] = []
        self._sections = stored.param_sections(self.custom)
        self.scenario = stored.stored_scenario(self.custom, self.path, self.warnings)
        self.wheel_radius = stored.wheel_radius(self._sections, self.warnings)
        self.duty_limit = (stored.duty_limit(self.custom, self.warnings) if "duty" in self.fast
                           else None)
        self.layout = stored.vehicle_layout(self.state, layout, self._sections, self.warnings)
        self.viscous_friction: float | None = None
        if self.layout == "motor_bench":
            self.viscous_friction = stored.bench_friction(self._sections, self.scenario,
                                                          self.warnings)
        self.faults = fault_windows(self)
        # the motor bench's per-segment figures (motor_bench.bench_segments), once computed
        self.bench_items: list[dict[str, Any]] | None = None

    def _read_topics(self) -> dict[str, bag.Payloads]:
        """The messages of every topic the log decodes, read in one pass over the bag (each
        chunk decompressed once)."""
        names = ("plant_state", *REFERENCES, *FAST_TOPICS, "odom")
        wanted = [t for t in (self.topics.find(n) for n in names) if t is not None]
        dc = self.topics.find("dc_bus")
        if dc is not None and self.topics.types.get(dc) == BATTERY_TYPE:
            wanted.append(dc)
        return bag.read_payloads(self.path, list(dict.fromkeys(wanted)))

    def _plant_state(self, data: dict[str, bag.Payloads], step: Callable[[str], None]
                     ) -> tuple[FloatArray, dict[str, FloatArray]]:
        """``(t, {label: column})`` of the ``plant_state`` topic."""
        ps = self.topics.find("plant_state", required=True)
        step(f"reading {ps}")
        a = bag.arrays_of(ps, data[ps])
        if not len(a.time_ns):
            raise ReportError(f"topic {ps!r} holds no messages; nothing to report")
        labels = a.labels if len(a.labels) == a.data.shape[1] else ()
        missing = [x for x in REQUIRED_LABELS if x not in labels]
        if missing:
            raise ReportError(f"{ps!r} has no {', '.join(missing)} label(s); expected the "
                              f"labels of contract.PLANT_STATE_LABELS, got {list(labels)}")
        return a.time, {label: a.data[:, i] for i, label in enumerate(labels)}

    def _dc_voltage(self, data: dict[str, bag.Payloads], step: Callable[[str], None]
                    ) -> tuple[FloatArray, FloatArray] | None:
        """``(t, voltage)`` of the ``dc_bus`` topic (sensor_msgs/BatteryState), or None."""
        topic = self.topics.find("dc_bus")
        if topic is None or topic not in data:
            return None
        step(f"reading {topic}")
        p = data[topic]
        volts = battery_voltage_column(p.rows) if p.complete and p.rows is not None else None
        if volts is not None:
            return p.time_ns / 1e9, volts
        t: list[int] = []
        v: list[float] = []
        # one message at a time: frame ids of different lengths, another byte order, or
        # messages the indexes do not list
        for t_ns, raw in bag.timed_messages(self.path, topic, p):
            value = battery_voltage_from_bytes(raw)
            if value is not None:
                t.append(t_ns)
                v.append(value)
        if not t:
            return None
        return np.asarray(t, dtype=np.int64) / 1e9, np.asarray(v, dtype=np.float64)

    def _at_state_times(self, name: str, data: dict[str, bag.Payloads],
                        step: Callable[[str], None]) -> FloatArray | None:
        """Scalar topic ``name`` sampled at ``t`` (NaN before its first message), or None."""
        topic = self.topics.find(name)
        if topic is None:
            return None
        step(f"reading {topic}")
        arr = bag.arrays_of(topic, data[topic])
        if not len(arr.time_ns):
            return None
        idx = np.searchsorted(arr.time_ns, np.round(self.t * 1e9).astype(np.int64), side="right")
        out = np.full(self.t.shape, np.nan)
        ok = idx > 0
        out[ok] = np.asarray(arr.data, dtype=np.float64).reshape(-1)[idx[ok] - 1]
        return out

    def node_param(self, node: str, name: str) -> Any:
        """Parameter ``name`` of ``node`` stored in the bag (its section or ``/**``), or None."""
        return stored.plant_param(stored.param_sections(self.custom, node), name)

    def plant_param(self, name: str) -> Any:
        """A plant parameter stored in the bag (``plant`` or ``/**`` section), or ``None``."""
        return stored.plant_param(self._sections, name)

    def load_torque(self) -> FloatArray | None:
        """Load torque [N m] of the scenario segment at each ``t`` (motor bench), or ``None``
        without a stored scenario."""
        if self.scenario is None:
            return None
        segs = self.scenario.segments
        starts = np.array([s.start for s in segs])
        idx = np.clip(np.searchsorted(starts, self.t, side="right") - 1, 0, len(segs) - 1)
        return np.array([s.load_torque for s in segs])[idx]

    def column(self, label: str) -> FloatArray:
        """A ``plant_state`` column by label; :class:`ReportError` if the bag lacks it."""
        try:
            return self.state[label]
        except KeyError:
            raise ReportError(f"plant_state has no {label!r} label; labels: "
                              f"{', '.join(self.state)}") from None

    def segments(self) -> list[Span]:
        """The :class:`~halfev_ros.sim.summary.Span` of every scenario segment, or one span
        of the whole log when the bag stores no scenario."""
        if self.scenario is None:
            return [Span("whole log", float(self.t[0]), float(self.t[-1]) + 1e-9, "log",
                         math.nan, math.nan, 0.0, "", math.nan)]
        return scenario_spans(self.scenario)


def open_log(path: str | os.PathLike[str], namespace: str | None = None,
             progress: Progress | None = None, layout: str | None = None) -> Log:
    """:class:`Log` of ``path``; any failure to decode it becomes a :class:`ReportError`.

    ``layout`` (half_ev, three_wheeler, motor_bench) overrides the layout stored in the bag.
    """
    try:
        return Log(path, namespace, progress, layout)
    except (ReportError, bag.BagError):
        raise
    except Exception as exc:  # noqa: BLE001 - corrupt data can fail in any decoder
        raise ReportError(f"bag {os.fspath(path)!r} cannot be read ({type(exc).__name__}: "
                          f"{exc}); if it comes from a killed recording, try: "
                          f"halfev-bag recover {os.fspath(path)}") from None
