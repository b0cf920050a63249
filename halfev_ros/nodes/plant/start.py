# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The plant's start: wait until the graph around it is connected, then begin the run.

Runs from the plant's first ``activate`` transition. Lockstep starts once every
topic of the graph has its publishers and the readers its roles need under the
run's parameters (:func:`halfev_ros.contract.readers`: speed_pi with ``feedback:
vehicle`` reads vehicle_speed and speed_ref only, so a node of the user's that
subscribes to exactly its role's inputs starts), plus ``extra_subscribers`` per
topic (e.g. a recorder), and the managed nodes named in
``wait_for_ready`` report the lifecycle state ``active`` on their ``get_state``
service (a controller goes active only once its outputs reach their readers,
:mod:`halfev_ros.nodes.ready`); a second producer of a command topic (another
simulation in the same domain and namespace) is refused. Paced mode starts once
connected, or after ``start_timeout`` anyway. Details: docs/nodes.md.
"""

from collections.abc import Callable, Iterable
from typing import Any

from lifecycle_msgs.srv import GetState
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from halfev_ros import contract
from halfev_ros.nodes import tap
from halfev_ros.nodes.qos import reliable_subscription_count

CONTROLLERS = ("driver", "speed_pi", "current_pi", "commutation")
COMMAND_TOPICS = ("speed_ref", "current_ref", "duty", "gates")
POLL = 0.02   # s between two looks at the graph
# How a refused start's failure begins (the run never began: no tick, nothing of it recorded)
START_REFUSAL = "lockstep start: "


def declare_external_roles(node: Node) -> list[str]:
    """Declare the plant's ``external_roles`` parameter; returns the roles it names."""
    node.declare_parameter(
        "external_roles", [""],
        ParameterDescriptor(description="Lockstep start: the roles played by nodes of the "
                            "user's (halfev-launch --external); an external driver need not "
                            "read wheel_state (a replay), but every reader of it the graph "
                            "shows is waited for", read_only=True))
    roles = [n for n in node.get_parameter("external_roles").value if n]
    unknown = [r for r in roles if r not in contract.ROLES]
    if unknown:
        raise ValueError(f"parameter external_roles: unknown role(s) {', '.join(unknown)} "
                         f"(roles: {', '.join(contract.ROLE_NAMES)})")
    return roles


def declare_wait_for_ready(node: Node) -> list[str]:
    """Declare the plant's ``wait_for_ready`` parameter; returns the names it holds."""
    node.declare_parameter(
        "wait_for_ready", list(CONTROLLERS),
        ParameterDescriptor(description="Lockstep: managed nodes (in the plant's namespace) "
                            "whose lifecycle state must be active before the first tick "
                            "(empty list: wait for none, e.g. when a launcher activates "
                            "them first)", read_only=True))
    return [n for n in node.get_parameter("wait_for_ready").value if n]


class ActiveStates:
    """The lifecycle state of the managed nodes ``names`` of ``node``'s namespace, asked on
    their ``get_state`` services (one request in flight per node) until each is active."""

    def __init__(self, node: Node, names: Iterable[str]) -> None:
        ns = node.get_namespace().rstrip("/")
        self.clients: dict[str, Any] = {n: node.create_client(GetState, f"{ns}/{n}/get_state")
                                        for n in names}
        self.pending: dict[str, Any] = {}   # name -> the get_state request in flight
        self.active: set[str] = set()

    def poll(self) -> list[str]:
        """Ask again; returns the names not (yet) known to be active."""
        for name, client in self.clients.items():
            if name in self.active:
                continue
            future = self.pending.get(name)
            if future is not None and future.done():
                del self.pending[name]
                result = future.result()
                if result is not None and result.current_state.label == "active":
                    self.active.add(name)
                    continue
            if name not in self.pending and client.service_is_ready():
                self.pending[name] = client.call_async(GetState.Request())
        return [n for n in self.clients if n not in self.active]


class StartHandshake:
    """Polls the graph every 20 ms until the plant ``node`` may start, then calls ``begin(now)``.

    ``node.pub`` holds the plant's own publishers by topic (their matched readers are
    counted on the writer side); ``now`` is the node's steady time [s].
    """

    def __init__(self, node: Any, begin: Callable[[float], None]) -> None:
        self.node = node
        self.begin = begin
        values = node.values
        self.lockstep = values["mode"] == "lockstep"
        self.extra = values["extra_subscribers"]
        # the inputs the roles read: speed_pi's feedback, the overlap law's phase_currents,
        # traction's speeds
        self.settings = {"feedback": values["steady_start"],
                         "overlap": values["commutation_overlap"],
                         "traction": values["traction"]}
        self.external = tuple(node.external_roles)
        self.wait_for_ready = node.wait_for_ready
        self.states = ActiveStates(node, self.wait_for_ready)
        self._since = node.now_steady()
        self._connected_at = None
        self._timer = node.create_timer(POLL, self._try_start, clock=node.steady_clock)

    def cancel(self) -> None:
        """Stop waiting (the plant was deactivated before its run began)."""
        self._timer.cancel()

    def readers(self, name: str) -> tuple[str, ...]:
        """The roles that read ``name`` in this run (the ones the start waits for)."""
        return contract.readers(name, self.settings, self.external)

    def expected_edges(self) -> list[Any]:
        """(topic, publishers needed, subscribers needed) of the graph around this plant."""
        edges = []
        for name in contract.PLANT_OUTPUTS:
            if name == "/clock" and "/clock" not in self.node.pub:
                continue
            edges.append((name, 1, len(self.readers(name)) + self.extra))
        for name in COMMAND_TOPICS + (("traction_ref",) if self.settings["traction"] else ()):
            edges.append((name, 1, len(self.readers(name)) + self.extra))
        return edges

    def missing_edges(self) -> list[Any]:
        """What the lockstep start still waits for (empty when the graph is complete).

        Own outputs are checked on the writer side (matched readers), the commands
        read here on the reader side too (matched writers: the graph view can show a
        user's node's writer before its messages would reach this node), the other
        edges from the graph view, and the managed nodes named in ``wait_for_ready``
        must be active (their writers matched their readers).
        """
        node = self.node
        ns = node.get_namespace().rstrip("/")
        missing = []
        for name, n_pub, n_sub in self.expected_edges():
            full = name if name.startswith("/") else f"{ns}/{name}"
            pubs = node.count_publishers(full)
            reading = getattr(node, "sub", {}).get(name)
            if reading is not None:
                pubs = min(pubs, reading.get_publisher_count())
            own = node.pub.get(name)
            if own is not None:   # /clock: only reliable readers (not use_sim_time's)
                subs = (reliable_subscription_count(node, own, full) if name == "/clock"
                        else own.get_subscription_count())
            else:
                subs = node.count_subscribers(full)
            subs += tap.readers(full)   # a recorder of this process on the publish calls
            if own is not None and name == "wheel_state" and "driver" in self.external:
                # an external driver may read the ticks or not: every reader shown is waited for
                n_sub = max(n_sub, node.count_subscribers(full))
            if pubs < n_pub or subs < n_sub:
                source = contract.TOPIC_BY_NAME[name].source
                users = ", ".join(self.readers(name)) or "-"
                missing.append(f"{full} (publishers {pubs}/{n_pub} from {source}, subscribers "
                               f"{subs}/{n_sub}: {users}{' + extra' if self.extra else ''})")
        waiting = self.states.poll()
        if waiting:
            missing.append("lifecycle state active of " + ", ".join(waiting) + " (a node of "
                           "your own in their place: remove it from the plant's "
                           "wait_for_ready parameter)")
        return missing

    def foreign_publishers(self) -> list[str]:
        """Lockstep needs exactly one producer per tick topic (the commands and this plant's
        own sensors): more means a second simulation, or a foreign node, shares this ROS
        domain and namespace."""
        ns = self.node.get_namespace().rstrip("/")
        out = []
        own = [name for name in contract.PLANT_OUTPUTS if not name.startswith("/")]
        traction = ("traction_ref",) if self.settings["traction"] else ()
        for name in COMMAND_TOPICS + traction + tuple(own):
            n = self.node.count_publishers(f"{ns}/{name}")
            if n > 1:
                out.append(f"{ns}/{name} has {n} publishers")
        return out

    def _refuse(self, message):
        self._timer.cancel()
        self.node.fail(message)

    def _try_start(self):
        now = self.node.now_steady()
        start_timeout = self.node.values["start_timeout"]   # may change at run time
        missing = self.missing_edges()
        if self.lockstep and not missing:
            foreign = self.foreign_publishers()
            if foreign:
                self._refuse(START_REFUSAL + "; ".join(foreign) + " -- another simulation "
                             "runs in this ROS domain and namespace; use another ROS_DOMAIN_ID "
                             "or --namespace")
                return
        if missing:
            if now - self._since <= start_timeout:
                return
            if self.lockstep:
                self._refuse(f"{START_REFUSAL}the graph did not connect within "
                             f"{start_timeout:g} s; missing: " + "; ".join(missing))
                return
            # paced: run anyway; ticks without commands are fail-safe (switches open)
            self.node.get_logger().warning(
                f"paced start without a complete graph after {start_timeout:g} s; "
                "missing: " + "; ".join(missing))
        elif self._connected_at is None:
            self._connected_at = now
        delay = self.node.values["start_delay"]
        if self._connected_at is not None and now - self._connected_at < delay:
            return
        self._timer.cancel()
        self.begin(now)
