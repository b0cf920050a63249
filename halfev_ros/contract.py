# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The topic contract shared by every node, the recorder and the replay tool.

Names are relative to the node namespace except ``/clock`` and ``/diagnostics``.
Standard messages only, SI units (REP-103). No ROS imports here: types are given as
``package/msg/Name`` strings so that offline tools can use the contract too;
:func:`msg_class` imports the Python class on demand.

Lockstep pairing rule: on every topic below each producer publishes exactly one
message per tick of the topic's loop, on reliable QoS with KEEP_ALL history, so
a consumer pairs messages of several topics by their order of arrival on each
topic (the n-th ``hall`` belongs with the n-th ``phase_currents``).
"""

import importlib
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

from halfev_ros.model.plant.layout import PLANT_STATE, PLANT_STATE_LABELS  # noqa: F401

# The ``duty`` that opens the bridge: all six switches off, the motor freewheels through the
# diodes. Duty 0 is an active command (both legs at 50 %: the pair shorted to 0 V on average,
# its back-EMF drives a braking current); an inactive current loop sends this instead. A
# commutation node that computes (1 + u)/2 from it gets NaN gates, which the plant refuses
# with every switch open: the bridge opens either way.
OPEN_BRIDGE = float("nan")


@dataclass(frozen=True)
class Topic:
    name: str
    type: str
    source: str
    rate: str
    content: str


TOPICS = (
    Topic("/clock", "rosgraph_msgs/msg/Clock", "plant", "speed loop", "sim time"),
    Topic(
        "hall",
        "std_msgs/msg/UInt8MultiArray",
        "plant",
        "current loop",
        "[HA, HB, HC], each 0 or 1",
    ),
    Topic(
        "phase_currents",
        "std_msgs/msg/Float64MultiArray",
        "plant",
        "current loop",
        "[ia, ib, ic] A",
    ),
    Topic(
        "wheel_speed", "std_msgs/msg/Float64", "plant", "speed loop", "wheel angular speed, rad/s"
    ),
    Topic("vehicle_speed", "std_msgs/msg/Float64", "plant", "speed loop", "vehicle speed, m/s"),
    Topic(
        "wheel_state",
        "sensor_msgs/msg/JointState",
        "plant",
        "speed loop",
        "wheels: position rad, velocity rad/s, effort = motor torque N m; sim-time stamp",
    ),
    Topic(
        "dc_bus",
        "sensor_msgs/msg/BatteryState",
        "plant",
        "speed loop",
        "voltage V; current A, negative while the motor draws power (-dc_current); "
        "status by its sign",
    ),
    Topic(
        "odom",
        "nav_msgs/msg/Odometry",
        "plant",
        "speed loop",
        "REP-105, along the road: position.x m, twist.linear.x m/s; sim-time stamp",
    ),
    Topic(
        "plant_state",
        "std_msgs/msg/Float64MultiArray",
        "plant",
        "speed loop",
        "labelled values: layout.dim[i].label names data[i] (PLANT_STATE_LABELS)",
    ),
    Topic(
        "speed_ref", "std_msgs/msg/Float64", "driver", "speed loop", "vehicle speed reference, m/s"
    ),
    Topic(
        "current_ref",
        "std_msgs/msg/Float64",
        "speed_pi",
        "speed loop",
        "pair current reference, A",
    ),
    Topic("duty", "std_msgs/msg/Float64", "current_pi", "current loop",
          "command u in [-1, 1]; NaN (OPEN_BRIDGE): open the bridge, all six switches off"),
    Topic(
        "gates",
        "std_msgs/msg/Float64MultiArray",
        "commutation",
        "current loop",
        "[S1, S2, S3, S1', S2', S3'] duties in [0, 1] (upper a b c, lower a b c)",
    ),
)

# Tick topics of optional nodes, present only when the node runs (traction.enabled).
OPTIONAL_TOPICS = (
    Topic(
        "traction_ref",
        "std_msgs/msg/Float64",
        "traction",
        "speed loop",
        "pair current reference limited by traction control, A (traction.enabled)",
    ),
)

# Event topics (not one message per tick): the recorder records them too.
EVENT_TOPICS = (
    Topic(
        "/diagnostics",
        "diagnostic_msgs/msg/DiagnosticArray",
        "every node",
        "1 Hz and on change",
        "one status per node: OK / WARN / ERROR with the reason, counts as key-values",
    ),
    Topic(
        "faults",
        "diagnostic_msgs/msg/DiagnosticArray",
        "plant",
        "on change",
        "one status per fault start (WARN) or end (OK), its fields as key-values",
    ),
)

TOPIC_BY_NAME = {t.name: t for t in TOPICS + OPTIONAL_TOPICS + EVENT_TOPICS}

# REP-105 frames of a vehicle: ``odom`` (fixed on the road, where the run starts) and the
# body frame ``base_link``, each behind the vehicle's frame prefix (:func:`frame_id`).
ODOM_FRAME = "odom"
BASE_FRAME = "base_link"


def frame_prefix(namespace: str | None) -> str:
    """Frame-id prefix of the vehicle in ``namespace``: the namespace without its leading
    slash plus ``/`` (``/ev1`` -> ``ev1/``), empty in the root namespace (tf2 frame ids do
    not start with a slash)."""
    ns = (namespace or "/").strip("/")
    return f"{ns}/" if ns else ""


def frame_id(namespace: str | None, frame: str) -> str:
    """The frame id of ``frame`` (``ODOM_FRAME``, ``BASE_FRAME``) of the vehicle in
    ``namespace``: ``ev1/odom`` in ``/ev1``, ``odom`` in ``/``."""
    return frame_prefix(namespace) + frame


def msg_class(type_name: str) -> type:
    """Import and return the message class for ``pkg/msg/Name``."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


# Labels of ``plant_state`` (layout.dim[i].label, data[i]) with their units, PLANT_STATE and
# PLANT_STATE_LABELS, are imported above from the model: the plant kernel fills them in that order.

# Loop of each tick topic: "current" topics carry one message per current-loop
# tick, "speed" topics one per speed-loop tick (lockstep and paced alike).
TICK_LOOP = {
    t.name: ("current" if t.rate == "current loop" else "speed") for t in TOPICS + OPTIONAL_TOPICS
}

# Who consumes each topic inside the graph (the recorder comes on top when recording); with
# the overlap law the commutation node reads phase_currents too (:func:`consumers`).
CONSUMERS = {
    "hall": ("current_pi", "commutation"),
    "phase_currents": ("current_pi",),
    "wheel_speed": ("speed_pi",),
    "vehicle_speed": ("speed_pi",),
    "wheel_state": ("driver",),
    "speed_ref": ("speed_pi",),
    "current_ref": ("current_pi",),  # traction instead, when it runs
    "traction_ref": ("current_pi", "speed_pi"),   # speed_pi: its integrator's anti-windup
    "duty": ("commutation",),
    "gates": ("plant",),
}


def consumers(topic: str, overlap: bool = False) -> tuple[str, ...]:
    """The graph's readers of ``topic``; with ``overlap`` (``commutation.overlap``, the
    overlapping-commutation law) the commutation node reads ``phase_currents`` too."""
    readers = CONSUMERS.get(topic, ())
    if overlap and topic == "phase_currents":
        return readers + ("commutation",)
    return readers


PLANT_OUTPUTS = tuple(t.name for t in TOPICS if t.source == "plant")
WHEEL_NAMES = ("front_wheel",)


# ---- roles: the replaceable nodes and what a node of the user's in their place must do ---
# QoS of every tick topic (in and out): the lockstep pairing relies on both.
TICK_QOS_TEXT = "reliable, KEEP_ALL, volatile"


@dataclass(frozen=True)
class Role:
    """A replaceable node of the graph: the topics it reads and writes, its loop and when
    it answers. ``inputs`` lists every topic the role may read; :func:`needed_inputs` gives
    the ones it reads under given parameters (the start handshake waits for those only)."""

    name: str
    inputs: tuple
    outputs: tuple
    loop: str          # "speed" or "current": one output message per tick of this loop
    answers: str       # the lockstep rule in words
    selects: str       # which parameters select the inputs


ROLES = {
    "driver": Role(
        "driver", ("wheel_state",), ("speed_ref",), "speed",
        "one speed_ref per speed tick, the n-th answering the n-th wheel_state; a driver that "
        "plays a fixed sequence (a replay) needs no input and may publish ahead, the n-th "
        "message is tick n's",
        "wheel_state only for a driver that answers the ticks (an external driver may leave "
        "it out)"),
    "speed_pi": Role(
        "speed_pi", ("wheel_speed", "vehicle_speed", "speed_ref", "traction_ref"),
        ("current_ref",), "speed",
        "one current_ref per speed tick, after that tick's feedback speed and speed_ref",
        "speed_pi.feedback: wheel -> wheel_speed + speed_ref; vehicle -> vehicle_speed + "
        "speed_ref; ours behind traction control also traction_ref (its anti-windup: the "
        "previous tick's limited current; a node of yours may leave it out)"),
    "traction": Role(
        "traction", ("wheel_speed", "vehicle_speed", "current_ref", "plant_state"),
        ("traction_ref",), "speed",
        "one traction_ref per speed tick, after that tick's wheel_speed, vehicle_speed and "
        "current_ref",
        "present only with traction.enabled; ours also reads plant_state (slip, tire force and "
        "load: the estimated target), a node of yours may leave it out"),
    "current_pi": Role(
        "current_pi", ("hall", "phase_currents", "current_ref", "traction_ref"), ("duty",),
        "current",
        "one duty per current tick, after that tick's hall and phase_currents; the speed "
        "loop's reference (one per speed tick) joins the first current tick of its period",
        "traction.enabled: traction_ref instead of current_ref"),
    "commutation": Role(
        "commutation", ("hall", "duty", "phase_currents"), ("gates",), "current",
        "one gates per current tick, after that tick's hall and duty (and phase_currents "
        "with the overlap law)",
        "commutation.overlap: phase_currents too"),
}
ROLE_NAMES = tuple(ROLES)
# The parameters that select the roles' inputs, with their defaults (``settings`` below).
DEFAULT_SETTINGS = {"feedback": "wheel", "overlap": False, "traction": False}


class NodeSections(Protocol):
    """Parameters by node: a ``config.Config`` or a plain ``{node: {name: value}}``."""

    def __getitem__(self, node: str, /) -> Mapping[str, Any]: ...


def role_settings(config: NodeSections) -> dict[str, Any]:
    """The input-selecting settings of a run's parameters (a ``Config`` or its sections)."""
    return {"feedback": config["speed_pi"]["feedback"],
            "overlap": bool(config["commutation"]["overlap"]),
            "traction": bool(config["traction"]["enabled"])}


def graph_roles(settings: Mapping[str, Any] | None = None) -> tuple[str, ...]:
    """The roles of a graph under ``settings`` (traction only when enabled)."""
    s = {**DEFAULT_SETTINGS, **(settings or {})}
    return tuple(r for r in ROLE_NAMES if r != "traction" or s["traction"])


def needed_inputs(role: str, settings: Mapping[str, Any] | None = None,
                  external: bool = False) -> tuple[str, ...]:
    """The topics ``role`` reads under ``settings`` ({feedback, overlap, traction}); an
    ``external`` driver (the user's, e.g. a replay) needs none."""
    s = {**DEFAULT_SETTINGS, **(settings or {})}
    if role == "driver":
        return () if external else ("wheel_state",)
    if role == "speed_pi":
        limiter = ("traction_ref",) if s["traction"] and not external else ()
        return ("vehicle_speed" if s["feedback"] == "vehicle" else "wheel_speed",
                "speed_ref") + limiter
    if role == "traction":
        return ROLES["traction"].inputs[:3] + (() if external else ("plant_state",))
    if role == "current_pi":
        return ("hall", "phase_currents", "traction_ref" if s["traction"] else "current_ref")
    if role == "commutation":
        return ("hall", "duty") + (("phase_currents",) if s["overlap"] else ())
    raise KeyError(f"unknown role {role!r} (roles: {', '.join(ROLE_NAMES)})")


def readers(topic: str, settings: Mapping[str, Any] | None = None,
            external: Collection[str] = ()) -> tuple[str, ...]:
    """The roles (and ``plant``) of the graph that read ``topic`` under ``settings``;
    ``external``: the roles played by the user's nodes."""
    if topic == "gates":
        return ("plant",)
    return tuple(r for r in graph_roles(settings)
                 if topic in needed_inputs(r, settings, r in external))


def producer_role(topic: str) -> str | None:
    """The role whose output ``topic`` is, or None (the plant's sensors, events)."""
    for role in ROLES.values():
        if topic in role.outputs:
            return role.name
    return None


def roles_table() -> str:
    """The markdown table of the roles (docs/roles.md holds it; a test keeps them equal)."""
    lines = ["| role | inputs (all it may read) | needed inputs, by parameter | outputs | "
             "loop | QoS | lockstep rule |", "|---|---|---|---|---|---|---|"]
    for r in ROLES.values():
        ins = ", ".join(f"`{t}` ({TOPIC_BY_NAME[t].type})" for t in r.inputs)
        outs = ", ".join(f"`{t}` ({TOPIC_BY_NAME[t].type})" for t in r.outputs)
        lines.append(f"| `{r.name}` | {ins} | {r.selects} | {outs} | {r.loop} loop | "
                     f"{TICK_QOS_TEXT} | {r.answers} |")
    return "\n".join(lines) + "\n"


# ---- the README's topic table: generated from the contract, between these markers --------
TOPIC_TABLE_BEGIN = "<!-- topic-table: begin -->"
TOPIC_TABLE_END = "<!-- topic-table: end -->"


def topics_table() -> str:
    """The markdown table of every topic (``TOPICS``, ``OPTIONAL_TOPICS``, ``EVENT_TOPICS``)."""
    lines = ["| topic | type | from | rate | content |", "|---|---|---|---|---|"]
    for t in TOPICS + OPTIONAL_TOPICS + EVENT_TOPICS:
        lines.append(f"| `{t.name}` | {t.type} | {t.source} | {t.rate} | {t.content} |")
    return "\n".join(lines) + "\n"


def with_topics_table(text: str) -> str:
    """``text`` (a markdown page) with :func:`topics_table` between the topic-table markers;
    ValueError when the page lacks them."""
    head, sep, rest = text.partition(TOPIC_TABLE_BEGIN + "\n")
    _, sep2, tail = rest.partition(TOPIC_TABLE_END)
    if not (sep and sep2):
        raise ValueError(f"no {TOPIC_TABLE_BEGIN} ... {TOPIC_TABLE_END} lines in the page")
    return head + sep + topics_table() + sep2 + tail


if __name__ == "__main__":   # python -m halfev_ros.contract README.md: rewrite its table
    import os
    import sys

    for page in sys.argv[1:]:
        with open(page, encoding="utf-8") as fh:
            old = fh.read()
        new = with_topics_table(old)
        if new != old:   # a temporary name, then renamed: the page is never half written
            with open(page + ".tmp", "w", encoding="utf-8") as fh:
                fh.write(new)
            os.replace(page + ".tmp", page)
            print(f"{page}: topic table rewritten")
