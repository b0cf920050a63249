# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A launch refused at its start leaves no bag that opens as a run.

The recorders start first, so when the bring-up is refused (a node name taken twice: the
same namespace in another graph of this ROS domain) or the plant's start handshake refuses
(a second producer on a tick topic), the bag holds only the other graph's traffic, never
a run of this launch. :func:`discard_refused_bags` removes each such bag directory (this
launch created it, new or empty: ``record_plan`` checks that) once its recorder is closed,
and returns the lines that say so. A directory holding anything a recorder does not write
is left alone and named.

Before that, :func:`refuse_a_taken_namespace` looks at the ROS graph before anything
starts: a node of a name this launch would start (another graph in the same domain and
namespace) refuses the launch at once, with nothing started and nothing recorded.
"""

import os
import shutil
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from halfev_ros.errors import UserError

# What a recorder writes into its bag directory: the MCAP file(s) and metadata.yaml.
BAG_FILES = (".mcap", "metadata.yaml")


def discard_refused_bags(recs: Iterable[tuple[str, Mapping[str, Any]]] | None,
                         why: object) -> list[str]:
    """Remove the bag directories of ``recs`` ([(namespace, recorder parameters)]) of a
    launch refused at its start (``why``: the refusal); returns one line per bag."""
    lines = []
    for _, params in recs or ():
        path = params["output"]
        if not os.path.isdir(path):
            continue
        names = os.listdir(path)
        if any(not n.endswith(BAG_FILES) for n in names):
            lines.append(f"{path}: kept (it holds files a recorder does not write), but it is "
                         f"no run of this launch: {why}")
            continue
        shutil.rmtree(path, ignore_errors=True)
        lines.append(f"{path}: removed, the launch was refused at its start (the bag held no "
                     f"run of this launch)")
    return lines


def refused_start(statuses: Iterable[tuple[str, str, str]]) -> str | None:
    """The failure of a plant that refused its start, from the nodes' last statuses
    ([(node, level, text)]): a second producer of its tick topics (another graph in this
    namespace, seen only then) or a graph that never connected. It ran no tick."""
    from halfev_ros.nodes.plant.start import START_REFUSAL
    for node, level, text in statuses:
        if level == "ERROR" and node.rsplit("/", 1)[-1] == "plant" \
                and text.startswith(START_REFUSAL):
            return text
    return None


# The pre-start look at the ROS graph (:func:`refuse_a_taken_namespace`). A participant
# that is there is found once the discovery of our look's participant reaches it: at once on
# an idle machine, seconds on a loaded one (measured: a twin missed after a 0.5 s look while a
# suite ran), so the look lasts LOOK_MIN at least and until the node list held still LOOK_SETTLE.
LOOK_POLL = 0.05     # s between two looks
LOOK_MIN = 2.0       # s the look lasts at least
LOOK_SETTLE = 1.0    # s the node list must hold still before the namespaces count as free
LOOK_LIMIT = 10.0    # s at most for the list to settle


class NamespaceTaken(UserError):
    """Another graph runs in a namespace of this launch (exit status 1, nothing started)."""

    exit_code = 1


def taken_names(seen: Iterable[tuple[str, str]], wanted: Iterable[str]) -> list[str]:
    """The fully qualified names of ``wanted`` that the graph's node list ``seen``
    ([(name, namespace)]) holds."""
    have = {f"{ns.rstrip('/')}/{name}" for name, ns in seen}
    return sorted(f for f in wanted if f in have)


def refuse_a_taken_namespace(wanted: Iterable[str], should_stop: Callable[[], bool] | None = None,
                             grace: float | None = None) -> None:
    """Before any node of the launch exists: raise NamespaceTaken when the ROS graph holds a
    node of a name the launch will start (``wanted``: fully qualified names), i.e. another
    graph runs in this ROS domain and namespace. Its readers would stall that graph's
    writers while this one starts, and its start would be refused later anyway.

    The look lasts LOOK_MIN at least and until the node list has held still for LOOK_SETTLE
    (discovery of the graph that is there), at most LOOK_LIMIT; a name seen waits up to
    ``grace`` [s] (default graph.lifecycle.TWIN_GRACE) to go away (a process killed a
    moment ago stays in the graph until its DDS lease ends). ``should_stop()`` True:
    KeyboardInterrupt."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from halfev_ros.graph.lifecycle import TWIN_GRACE
    grace = TWIN_GRACE if grace is None else grace
    context = Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node("halfev_launch_look", context=context,
                                 start_parameter_services=False)
        try:
            taken = _look(node, set(wanted), should_stop, grace)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    if taken:
        raise NamespaceTaken(
            f"node(s) {', '.join(taken)} run already in ROS domain "
            f"{os.environ.get('ROS_DOMAIN_ID', '0')}: another simulation runs in this ROS "
            "domain and namespace; use another ROS_DOMAIN_ID or --namespace (nothing started, "
            "nothing recorded)")


def _look(node, wanted, should_stop, grace):
    import time
    start = time.monotonic()
    last, still_since, taken_since = None, start, None
    while True:
        if should_stop is not None and should_stop():
            raise KeyboardInterrupt
        now = time.monotonic()
        seen = sorted(node.get_node_names_and_namespaces())
        if seen != last:
            last, still_since = seen, now
        taken = taken_names(seen, wanted)
        if not taken:
            taken_since = None
            if (now - still_since >= LOOK_SETTLE and now - start >= LOOK_MIN) \
                    or now - start > LOOK_LIMIT:
                return []
        else:
            taken_since = taken_since or now
            if now - taken_since > grace:
                return taken
        time.sleep(LOOK_POLL)
