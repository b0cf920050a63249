# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Run-time events on the report's time axes: parameter changes and lifecycle transitions.

A parameter change is a ``changed_parameters`` entry of the bag's
``/parameter_events`` (:func:`halfev_ros.io.bag.parameter_changes`), drawn with the
node, the parameter and its new value (``speed_pi.kp = 60``). A lifecycle transition
is what the bag holds of one: a ``lifecycle_msgs/msg/TransitionEvent`` on a node's
``transition_event`` topic (``/speed_pi/transition_event``, where rclpy's managed
nodes announce every transition), or a change of the ``lifecycle_state`` key-value of
a node's ``/diagnostics`` status. The offline runner's bags hold neither (no nodes
run there). Times are log time = sim time [s].
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from halfev_ros.io import bag

if TYPE_CHECKING:
    from matplotlib.axes import Axes

Mark = tuple[float, str]            # (t [s], text)
Path = str | os.PathLike[str]

TRANSITION_TYPE = "lifecycle_msgs/msg/TransitionEvent"
DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
PARAM_COLOR = "tab:purple"
LIFECYCLE_COLOR = "tab:olive"


def _short_node(node: str) -> str:
    """``speed_pi`` of ``/ev1/speed_pi``."""
    return node.rstrip("/").rsplit("/", 1)[-1] or node


def _value_text(value: object) -> str:
    return f"{value:g}" if isinstance(value, float) else repr(value) if isinstance(
        value, str) else str(value)


def parameter_marks(path: Path) -> list[Mark]:
    """``[(t, text)]`` of the bag's run-time parameter changes (``speed_pi.kp = 60``)."""
    return [(r["t"], f"{_short_node(r['node'])}.{r['name']} = {_value_text(r['value'])}")
            for r in bag.parameter_changes(path)]


def _transition_topics(types: Mapping[str, str]) -> list[str]:
    return sorted(t for t, ty in types.items()
                  if ty == TRANSITION_TYPE and t.endswith("/transition_event"))


def lifecycle_marks(path: Path, types: Mapping[str, str] | None = None) -> list[Mark]:
    """``[(t, text)]`` of the lifecycle transitions the bag holds (``speed_pi: active ->
    inactive``), in time order."""
    types = bag.topic_types(path) if types is None else types
    out: list[Mark] = []
    topics = _transition_topics(types)
    if topics:
        for topic, _, t_ns, msg in bag.read_messages(path, topics):
            node = _short_node(topic[:-len("/transition_event")])
            out.append((t_ns / 1e9, f"{node}: {msg.start_state.label} -> "
                                    f"{msg.goal_state.label}"))
    elif types.get("/diagnostics") == DIAGNOSTICS_TYPE:
        last: dict[str, str] = {}
        for _, _, t_ns, msg in bag.read_messages(path, ["/diagnostics"]):
            for st in msg.status:
                state = next((kv.value for kv in st.values if kv.key == "lifecycle_state"),
                             None)
                if state is None:
                    continue
                node = _short_node(st.name)
                if node in last and last[node] != state:
                    out.append((t_ns / 1e9, f"{node}: {last[node]} -> {state}"))
                last[node] = state
    return sorted(out)


def run_marks(path: Path) -> dict[str, list[Mark]]:
    """``{"parameters": [(t, text)], "lifecycle": [(t, text)]}`` of the bag at ``path``."""
    return {"parameters": parameter_marks(path), "lifecycle": lifecycle_marks(path)}


def draw_marks(ax: Axes, marks: Mapping[str, Sequence[Mark]], window: tuple[float, float] | None,
               lo: float, hi: float, label: bool = True, color: str | None = None,
               prefix: str = "") -> None:
    """A vertical line per mark of ``marks`` (:func:`run_marks`) inside ``window`` (or
    ``lo..hi`` s), named along the bottom of the panel."""
    window = window if window is not None else (lo, hi)
    for kind, style, default in (("parameters", "--", PARAM_COLOR),
                                 ("lifecycle", ":", LIFECYCLE_COLOR)):
        first = True
        for t, text in marks.get(kind, ()):
            if not window[0] <= t <= window[1]:
                continue
            c = color or default
            what = "parameter change" if kind == "parameters" else "lifecycle transition"
            ax.axvline(t, color=c, linestyle=style, linewidth=1.0, zorder=1,
                       label=what if first and label else None)
            first = False
            ax.text(t, 0.02, f" {prefix}{text}", transform=ax.get_xaxis_transform(),
                    fontsize=6.5, color=c, rotation=90, va="bottom", ha="right",
                    clip_on=True)
