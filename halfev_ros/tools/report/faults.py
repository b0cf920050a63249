# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The fault windows of a log (:func:`fault_windows`) and their marks on the figures.

A graph run announces every fault start and end on the ``faults`` topic
(diagnostic_msgs/DiagnosticArray, one status per transition with the fields of
:class:`halfev_ros.model.faults.FaultSchedule` as key-values,
:func:`halfev_ros.io.diagnostics.fault_event`; bags of earlier versions carry
them as std_msgs/String JSON, read too); a bag without it (the offline runner
writes none) gets its windows by replaying the stored scenario's ``events:``
over the logged time and position, with the schedule the plant uses. Run-time
(parameter) faults are known from the topic only.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from halfev_ros.io import bag, diagnostics
from halfev_ros.model.faults import FaultSchedule

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from halfev_ros.tools.report.log import Log

Window = tuple[str, str, float, float]      # (name, kind, start_s, end_s)

# the message types of ``faults`` this reader knows
ARRAY_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
STRING_TYPE = "std_msgs/msg/String"

FAULT_COLOR = "tab:red"


def _announcements(log: Log, topic: str, type_name: str) -> Iterator[Any]:
    """The fault transitions on ``topic`` (dicts, or None for a message that is none)."""
    for _, _, _, msg in bag.read_messages(log.path, [topic]):
        if type_name == STRING_TYPE:
            try:
                yield json.loads(msg.data)
            except ValueError:
                yield None
            continue
        for status in msg.status:
            yield diagnostics.fault_event((kv.key, kv.value) for kv in status.values)


def _from_topic(log: Log, topic: str, end: float,
                type_name: str = ARRAY_TYPE) -> list[Window]:
    """Windows from the start/end announcements on ``topic``; a fault still active at the
    end of the log ends there."""
    open_at: dict[tuple[str, str, str], float] = {}
    out: list[Window] = []
    for item in _announcements(log, topic, type_name):
        try:
            key = (item["name"], item["kind"], item.get("source", ""))
            t, state = float(item["t"]), item["state"]
        except (ValueError, KeyError, TypeError, AttributeError):
            log.warnings.append(f"{topic}: a message is not a fault announcement; left out")
            continue
        if state == "start":
            open_at[key] = t
        elif state == "end" and key in open_at:
            out.append((key[0], key[1], open_at.pop(key), t))
    out += [(name, kind, t0, end) for (name, kind, _), t0 in open_at.items()]
    return sorted(out, key=lambda w: w[2])


def _from_scenario(log: Log, end: float) -> list[Window]:
    """Windows of the stored scenario's events, replayed at the ``plant_state`` samples."""
    x = log.state.get("position")
    x = np.zeros(log.t.shape) if x is None else x
    assert log.scenario is not None     # fault_windows replays a stored scenario only
    schedule = FaultSchedule(log.scenario.events)
    open_at: dict[tuple[str, str], float] = {}
    out: list[Window] = []
    for t, xi in zip(log.t.tolist(), x.tolist(), strict=False):
        # the Hall code only matters for what a stuck code reads, not for the window
        for item in schedule.update(t, xi, lambda: 0):
            key = (item["name"], item["kind"])
            if item["state"] == "start":
                open_at[key] = t
            elif key in open_at:
                out.append((*key, open_at.pop(key), t))
    out += [(*key, t0, end) for key, t0 in open_at.items()]
    return sorted(out, key=lambda w: w[2])


def fault_windows(log: Log) -> list[Window]:
    """``[(name, kind, start_s, end_s)]`` of the faults active during the log."""
    end = float(log.t[-1])
    topic = log.topics.find("faults")
    type_name = bag.topic_types(log.path).get(topic) if topic is not None else None
    if topic is not None and type_name in (ARRAY_TYPE, STRING_TYPE):
        return _from_topic(log, topic, end, type_name)
    if log.scenario is None or not log.scenario.events:
        return []
    return _from_scenario(log, end)


def fault_marks(ax: Axes, log: Log, window: tuple[float, float] | None) -> None:
    """Shade every fault window on a time axis and name it along the top of the panel."""
    lo, hi = window if window is not None else (log.t[0], log.t[-1])
    labelled = False
    for name, _, t0, t1 in log.faults:
        a, b = max(t0, lo), min(t1, hi)
        if b < a:
            continue
        ax.axvspan(a, max(b, a + 1e-4 * (hi - lo)), color=FAULT_COLOR, alpha=0.12,
                   linewidth=0, zorder=0, label=None if labelled else "injected fault")
        labelled = True
        ax.text(a, 0.99, f" {name}", transform=ax.get_xaxis_transform(), fontsize=6.5,
                color=FAULT_COLOR, rotation=90, va="top", ha="left", clip_on=True)
