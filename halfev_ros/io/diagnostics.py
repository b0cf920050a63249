# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""What the nodes say on ``/diagnostics`` and ``faults`` (diagnostic_msgs), without ROS.

One status per node: ``name`` ``halfev`` + the node's fully qualified name,
``hardware_id`` the vehicle namespace, the sim time as stamp; ``level`` and ``message``
from :func:`status_level` (the one rule), ``values`` the node's counters flattened by
:func:`key_values` (:func:`unflatten` reads them back). The plant's ``faults`` topic:
one status per fault start or end (:func:`fault_status`, :func:`fault_event`). The
fields in full: docs/robustness.md, "The statuses on the wire".
"""

import math
from collections.abc import Iterable, Mapping
from typing import Any

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = ("OK", "WARN", "ERROR", "STALE")
PREFIX = "halfev"
TOPIC = "/diagnostics"
# counters of inputs a node did not use as sent: each one makes its status WARN
INPUT_KINDS = ("rejected", "foreign", "lost", "repeated", "stale")
_INPUT_WORDS = {"rejected": "rejected", "foreign": "from a foreign publisher",
                "lost": "lost", "repeated": "repeated", "stale": "stale"}


def status_name(node_fqn: str) -> str:
    """``halfev/ev1/plant`` of the node ``/ev1/plant``."""
    return PREFIX + (node_fqn if node_fqn.startswith("/") else "/" + node_fqn)


def node_of(name: str) -> str | None:
    """The node's fully qualified name of a status ``name`` of this package, else None."""
    if not name.startswith(PREFIX + "/"):
        return None
    return name[len(PREFIX):]


def hardware_id(namespace: str) -> str:
    """The vehicle namespace as ``hardware_id``: ``/ev1``, ``/`` for the root."""
    return "/" + namespace.strip("/")


def status_level(payload: Mapping[str, Any], failure: object = None) -> tuple[int, str]:
    """``(level, message)`` of a node whose diagnostics payload is ``payload``.

    ERROR: the node failed (``failure``, its reason: a lockstep partner missing or a
    message lost, a diverged state, too many fail-safe ticks). WARN: it rejected or
    dropped inputs (``rejected``, ``foreign``, ``lost``, ``repeated``, ``stale``; totals
    since the start), ran fail-safe after the start-up (``failsafe_ticks`` beyond
    ``startup_failsafe_ticks``), has active injected faults (``active_faults``), answered
    ticks while inactive (``inactive_ticks``, with ``inactive_output``) or went through
    lifecycle transitions during the run (``transitions``: from outside, the launcher
    makes none then).
    OK otherwise. The message says why.
    """
    if failure:
        return ERROR, str(failure)
    reasons = []
    inputs = [f"{n} '{topic}' {_INPUT_WORDS[kind]}" for kind, topic, n in input_counts(payload)]
    if inputs:
        reasons.append("inputs not used as sent: " + ", ".join(inputs))
    failsafe = payload.get("failsafe_ticks", 0) - payload.get("startup_failsafe_ticks", 0)
    if failsafe > 0:
        reasons.append(f"{failsafe} fail-safe ticks after the start-up (all switches open)")
    active = payload.get("active_faults") or []
    if active:
        reasons.append(f"{len(active)} active fault(s): " + ", ".join(map(str, active)))
    inactive = payload.get("inactive_ticks", 0)
    if inactive:
        reasons.append(f"{inactive} ticks answered inactive ("
                       f"{payload.get('inactive_output', 'safe output')})")
    transitions = payload.get("transitions") or []
    if transitions:
        reasons.append("lifecycle transitions during the run, from outside: "
                       + ", ".join(map(str, transitions)))
    if reasons:
        return WARN, "; ".join(reasons)
    return OK, "ok"


def text(value: object) -> str:
    """A key-value's string: floats exactly (``repr`` reads back to the same float); numpy
    scalars as the Python number they hold."""
    if hasattr(value, "item") and callable(value.item) and not isinstance(value, str):
        value = value.item()   # numpy's repr would say np.float64(...)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if value is None:
        return ""
    return str(value)


def key_values(payload: Mapping[str, Any], prefix: str = "") -> list[tuple[str, str]]:
    """``[(key, string)]`` of a nested mapping: ``a.b`` for mappings, ``a.1`` ... ``a.N``
    for the items of a list (an empty list or mapping gives no key), in mapping order."""
    out = []
    for key, value in payload.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out += key_values(value, name + ".")
        elif isinstance(value, (list, tuple)):
            for i, item in enumerate(value, 1):
                if isinstance(item, dict):
                    out += key_values(item, f"{name}.{i}.")
                else:
                    out.append((f"{name}.{i}", text(item)))
        else:
            out.append((name, text(value)))
    return out


def _number(s):
    """An int or float of ``s`` if it reads as one, else ``s``."""
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return s


def _lists(tree):
    """Mappings whose keys are exactly 1..N become lists (what :func:`key_values` wrote)."""
    if not isinstance(tree, dict):
        return tree
    out = {k: _lists(v) for k, v in tree.items()}
    if out and all(k.isdigit() for k in out) and \
            sorted(int(k) for k in out) == list(range(1, len(out) + 1)):
        return [out[str(i)] for i in range(1, len(out) + 1)]
    return out


def unflatten(pairs: Iterable[tuple[str, str]], numbers: bool = True) -> Any:
    """The nested mapping of ``[(key, string)]`` (:func:`key_values` read back); values
    that read as numbers become int or float when ``numbers``."""
    tree: dict[str, Any] = {}
    for key, value in pairs:
        node = tree
        parts = key.split(".")
        for part in parts[:-1]:
            nxt = node.get(part)
            if not isinstance(nxt, dict):
                nxt = node[part] = {}
            node = nxt
        node[parts[-1]] = _number(value) if numbers else value
    return _lists(tree)


def input_counts(payload: Mapping[str, Any]) -> list[tuple[str, str, int]]:
    """``[(kind, topic, n)]`` of the input counters in ``payload`` (non-zero only)."""
    return [(kind, topic, n) for kind in INPUT_KINDS
            for topic, n in sorted((payload.get(kind) or {}).items()) if n]


# ---- the faults topic ----------------------------------------------------------------------
def fault_status(item: Mapping[str, Any]) -> tuple[int, str, str, list[tuple[str, str]]]:
    """``(level, name suffix, message, [(key, string)])`` of one fault transition ``item``
    (:meth:`halfev_ros.model.faults.FaultSchedule.update`: ``t`` [s], ``x`` [m],
    ``state`` start or end, ``name``, ``kind``, ``source`` and the fault's settings)."""
    start = item.get("state") == "start"
    t, x = float(item.get("t", math.nan)), float(item.get("x", math.nan))
    message = (f"fault {'started' if start else 'ended'}: {item.get('name')} "
               f"({item.get('kind')}) at t = {t:.4f} s, x = {x:.2f} m")
    return WARN if start else OK, f"faults/{item.get('name')}", message, key_values(item)


def fault_event(pairs: Iterable[tuple[str, str]]) -> dict[str, Any] | None:
    """One fault transition from its key-values: the fields as written, ``t`` and ``x``
    (and the other numbers) as numbers; None without ``state``, ``name`` or ``t``."""
    item = dict(pairs)
    if not {"state", "name", "t"} <= item.keys():
        return None
    out = {k: v if k in ("name", "kind", "source", "state", "road", "phase") else _number(v)
           for k, v in item.items()}
    if not isinstance(out["t"], (int, float)):
        return None
    out["t"] = float(out["t"])
    return out
