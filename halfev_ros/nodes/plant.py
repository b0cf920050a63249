"""Plant node: inverter + BLDC in-wheel motor + tire + chassis; owns the sim time.

Publishes the sensors (``hall``, ``phase_currents`` every current-loop tick;
``wheel_speed``, ``vehicle_speed``, ``wheel_state``, ``dc_bus``,
``plant_state`` and ``/clock`` every speed-loop tick) and integrates one
current-loop tick under the six switch commands of ``gates``.

``lockstep`` (default): the plant publishes tick k, waits for the ``gates``
message of tick k (the n-th gates message belongs to tick n), then integrates
to k+1. It starts once every topic of the graph has its publishers and
subscribers (plus ``extra_subscribers`` per topic, e.g. a recorder). A
command missing for ``command_timeout`` seconds stops the run with an error
naming the topic and the node that should send it.

``paced``: the run starts once the graph is connected (or after
``start_timeout`` anyway); ticks follow the wall clock times ``rate``; the latest gates are
applied; ticks that start late are counted as overruns. If no gates arrived
for more than two current-loop periods all switches are opened (fail-safe)
until commands resume. The plant measures the round trip from publishing a
speed-loop tick's ``hall`` to the arrival of the ``gates`` answering it (the
n-th gates message answers the n-th hall) and reports it on ``diagnostics``
(``latency_ms``: mean, p99 and max over the last second, max over the run;
halls that were never answered, e.g. sent before the commutation's
subscription matched, are estimated as the fewest ever outstanding and skipped).

Faults (:mod:`halfev_ros.config.faults`): the scenario's ``events`` and the run-time
parameters ``fault_hall``, ``fault_current_*``, ``fault_dc_voltage`` and
``fault_road`` (``ros2 param set /plant fault_road ice``) change the sensors,
the DC bus or the road from the next speed-loop tick on; every start and end
is published on ``faults`` (std_msgs/String, JSON with sim time ``t`` [s] and
position ``x`` [m]). At every speed-loop tick the state is checked (finite,
phase currents within ``divergence_current``, speeds within
``divergence_speed``); a diverged state stops the run with a diagnostic
instead of being published.
"""

import json
import time

import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState, JointState
from std_msgs.msg import Float64, Float64MultiArray, String, UInt8MultiArray

from halfev_ros import contract
from halfev_ros.config.faults import PHASES, FaultSchedule, check_state
from halfev_ros.model.plant.tire import ROADS
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.plant.system import Plant
from halfev_ros.config.params import Spec, loop_ratio
from halfev_ros.config.scenario import Scenario
from halfev_ros.sim.runner import initial_conditions
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from halfev_ros.nodes.common import HalfevNode, TICK_QOS, main_for, mode_spec

# every controller's latched graph_ready sample must fit
LATCHED_READY_QOS = QoSProfile(depth=16, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes import wire
from halfev_ros.io import cdr

PLANT_NODE_PARAMS = {
    "mode": mode_spec(),
    "scenario": Spec(str, "paper_2022", "", "Scenario name in config/scenarios or a YAML path (road, "
                     "slope, wind, initial state)", read_only=True),
    "duration": Spec(float, 0.0, "s", "Sim time to run; 0 means the scenario's duration", min=0.0,
                     read_only=True),
    "rate": Spec(float, 1.0, "", "Paced mode: sim seconds per wall second", positive=True, max=1000.0),
    "extra_subscribers": Spec(int, 0, "", "Lockstep start: subscribers expected on every topic beyond "
                              "the graph's own (1 with a recorder)", min=0, max=16, read_only=True),
    "start_timeout": Spec(float, 60.0, "s", "Longest wait for the graph to connect (lockstep: then fail; "
                          "paced: then start anyway, fail-safe until commands arrive)", positive=True),
    "start_delay": Spec(float, 0.0, "s", "Settle time after the graph is connected", min=0.0,
                        max=60.0),
    "command_timeout": Spec(float, 10.0, "s", "Lockstep: longest wall-time wait for a tick's gates",
                            positive=True),
    "publish_clock": Spec(bool, True, "", "Publish /clock (one plant per graph should)", read_only=True),
    # run-time fault injection (halfev_ros.config.faults); each takes effect at the next speed-loop tick
    "fault_hall": Spec(str, "none", "", "Hall sensor fault: none, stuck (code frozen when set) or invalid "
                       "(reports 000: the commutation opens the switches)", choices=("none", "stuck", "invalid")),
    "fault_current_phase": Spec(str, "a", "", "Phase of the current-sensor fault", choices=tuple(PHASES)),
    "fault_current_offset": Spec(float, 0.0, "A", "Current-sensor offset added to the reported current",
                                 min=-1000.0, max=1000.0),
    "fault_current_gain": Spec(float, 1.0, "", "Current-sensor gain applied to the reported current",
                               min=0.0, max=10.0),
    "fault_dc_voltage": Spec(float, 0.0, "V", "DC bus voltage during a sag; 0 means the nominal dc_voltage",
                             min=0.0, max=2000.0),
    "fault_road": Spec(str, "none", "", "Road surface under the driven wheel instead of the scenario's; "
                       "none: the scenario's", choices=("none",) + tuple(ROADS)),
}
FAULT_PARAMS = tuple(k for k in PLANT_NODE_PARAMS if k.startswith("fault_"))


class PlantNode(HalfevNode):
    node_name = "plant"
    schema_name = "plant"

    def __init__(self, **kwargs):
        super().__init__("plant", PLANT_NODE_PARAMS, **kwargs)
        v = self.values
        self.scenario = Scenario.load(v["scenario"])
        self.plant = Plant(v)
        y0, _, _ = initial_conditions(v, self.scenario)
        self.plant.y[:] = y0
        self.ratio = loop_ratio(v)
        duration = v["duration"] or self.scenario.duration
        self.n_ticks = int(round(duration / (self.ratio * self.plant.dt))) * self.ratio
        self.lockstep = v["mode"] == "lockstep"
        self.guard = InputGuard(self)
        self.guard.extra = self._diagnostics_extra
        self.guard.periodic = self.values["mode"] == "paced"
        self.faults = FaultSchedule(self.scenario.events, v["dc_voltage"])
        self.sensor = None            # faults.SensorFault while a sensor fault is active
        self._fault_params = {}
        self._apply_fault_params(v)
        self.limits = (v["wheel_radius"], v["divergence_current"], v["divergence_speed"])
        self.gates_count = 0          # gates messages received (paced latency pairing)
        self._gates_lag = 1 << 62     # halls never answered (estimated), see on_gates
        self._probe_tick = -1
        self._probe_wall = 0.0
        self._latency = []            # s, round trips since the last diagnostics
        self._latency_max = 0.0
        self._latency_n = 0
        self.tick = 0
        self.gates = np.zeros(6)
        self.gates_in = np.zeros(6)
        self.open_gates = np.zeros(6)
        self.gates_tick = -1          # tick whose command ``gates`` holds (paced)
        self.pending_gates = []       # lockstep: gates received ahead of their tick
        self.overruns = 0
        self.failsafe_ticks = 0
        self.failsafe_entries = 0     # times the paced fail-safe was entered after commands had flowed
        self._failsafe = False
        self.started = False
        self.wall_start = None
        self.declare_parameter(
            "wait_for_ready", ["driver", "speed_pi", "current_pi", "commutation"],
            ParameterDescriptor(description="Lockstep: nodes that must report on graph_ready before the "
                                "first tick (empty list: do not wait for any)", read_only=True))
        self.wait_for_ready = [n for n in self.get_parameter("wait_for_ready").value if n]
        self.ready_nodes = set()
        self.create_subscription(String, "graph_ready", self._on_ready, LATCHED_READY_QOS)
        self._make_publishers()
        self._warm_up()
        self.create_subscription(Float64MultiArray, "gates", self.on_gates, TICK_QOS, raw=True)
        self._connect_timer = self.create_timer(0.02, self._try_start, clock=self.steady_clock)
        self._connect_since = self.now_steady()
        self._connected_at = None

    def _warm_up(self):
        """Compile (or load) the kernel before the run, on a copy of the state."""
        K.advance(self.plant.y.copy(), self.plant.p, self.plant.env, self.open_gates, 0.0, self.plant.dt)
        K.evaluate(self.plant.y.copy(), self.plant.p, self.plant.env, np.zeros_like(self.plant.aux))
        self.plant.hall()

    # ---- publishers and messages ---------------------------------------------------------
    def _make_publishers(self):
        q = TICK_QOS
        self.pub = {
            "hall": self.create_publisher(UInt8MultiArray, "hall", q),
            "phase_currents": self.create_publisher(Float64MultiArray, "phase_currents", q),
            "wheel_speed": self.create_publisher(Float64, "wheel_speed", q),
            "vehicle_speed": self.create_publisher(Float64, "vehicle_speed", q),
            "wheel_state": self.create_publisher(JointState, "wheel_state", q),
            "dc_bus": self.create_publisher(BatteryState, "dc_bus", q),
            "plant_state": self.create_publisher(Float64MultiArray, "plant_state", q),
        }
        if self.values["publish_clock"]:
            self.pub["/clock"] = self.create_publisher(Clock, "/clock", q)
        self.pub_faults = self.create_publisher(String, "faults", q)
        # every per-tick message goes out as bytes of a fixed layout, through the handle
        self.raw = {name: wire.raw_publish(pub) for name, pub in self.pub.items()}
        self._pub_hall = self.raw["hall"]
        self._pub_currents = self.raw["phase_currents"]
        self._joint_layout = cdr.joint_state_layout(self.plant.wheel_names)
        self._bus_layout = cdr.battery_state_layout()
        labels = self.plant.state_labels
        if len(labels) != len(self.plant.aux):
            raise RuntimeError(f"plant_state: {len(labels)} labels for {len(self.plant.aux)} values")
        self._state_prefix = cdr.MultiArrayLayout.labelled(labels).prefix(len(labels), 8)

    def publish_tick(self, code=None):
        """Publish the sensors of the current tick (and the speed-loop topics on its ticks).

        ``code`` is the Hall code at the current state when the caller has it already.
        """
        p = self.plant
        k = self.tick
        if k % self.ratio == 0:
            t = p.time_ns / 1e9
            bad = check_state(p.y, *self.limits)
            if bad is not None:
                self.fail(f"numerical divergence at tick {k} (t = {t:.6f} s, integration_step "
                          f"{self.values['integration_step']:g} s): {bad}; state [ia, ib, ic, theta, w, V, x] = "
                          f"{p.y[:7].tolist()}; nothing published for this tick (try a smaller integration_step)")
                return False
            road, slope, wind, load = self.scenario.environment(t)
            vdc = None
            if not self.faults.idle:
                changes = self.faults.update(t, p.y[K.Y_X], p.hall_code)
                if changes:
                    self._publish_faults(changes)
                road = self.faults.road or road
                vdc = self.faults.vdc
                self.sensor = self.faults.sensor
            p.set_environment(road, slope, wind, load, vdc)
            values = p.state_values()
            if not self.lockstep:
                self._probe_tick = k
                self._probe_wall = time.monotonic()
            t_ns = p.time_ns
            sec, nanosec = divmod(t_ns, 1_000_000_000)
            raw = self.raw
            if "/clock" in raw:
                raw["/clock"](cdr.clock_bytes(t_ns))
            raw["wheel_speed"](cdr.float64_bytes(p.y[K.Y_W]))
            raw["vehicle_speed"](cdr.float64_bytes(p.y[K.Y_V]))
            pos, vel, eff = p.wheel_joint_state()
            raw["wheel_state"](self._joint_layout.encode_one(sec, nanosec, *pos, *vel, *eff))
            raw["dc_bus"](self._bus_layout.encode_one(sec, nanosec, float(p.env[K.ENV_VDC]), float(values[17])))
            raw["plant_state"](self._state_prefix + values.tobytes())
        if self.sensor is None:
            self._pub_hall(wire.HALL_BYTES[p.hall_code() if code is None else code])
            ia, ib, ic = p.y[0:3].tolist()
            self._pub_currents(wire.float64_triple_bytes(ia, ib, ic))
        else:
            self._publish_faulted_sensors()
        return True

    def _publish_faulted_sensors(self):
        """What the faulted sensors report (the same expressions as sim._faulted_current_ticks)."""
        p, s = self.plant, self.sensor
        code = s.code(p.hall_code())
        self.pub["hall"].publish(wire.uint8_triple_bytes((code >> 2) & 1, (code >> 1) & 1, code & 1))
        y = p.y
        self.pub["phase_currents"].publish(wire.float64_array_bytes(s.currents(y[0], y[1], y[2])))

    # ---- faults -------------------------------------------------------------------------
    def _apply_fault_params(self, v):
        """Turn the fault_* parameters into run-time faults of the schedule (changed kinds only)."""
        hall = None
        if v["fault_hall"] == "stuck":
            hall = ("hall_stuck", {})
        elif v["fault_hall"] == "invalid":
            hall = ("hall_invalid", {"code": 0})
        current = None
        if v["fault_current_offset"] != 0.0 or v["fault_current_gain"] != 1.0:
            current = {"phase": v["fault_current_phase"], "offset": v["fault_current_offset"],
                       "gain": v["fault_current_gain"]}
        wanted = {
            "hall_stuck": hall[1] if hall and hall[0] == "hall_stuck" else None,
            "hall_invalid": hall[1] if hall and hall[0] == "hall_invalid" else None,
            "current_sensor": current,
            "dc_sag": {"voltage": v["fault_dc_voltage"]} if v["fault_dc_voltage"] > 0 else None,
            "road": {"road": v["fault_road"]} if v["fault_road"] != "none" else None,
        }
        for kind, settings in wanted.items():
            if self._fault_params.get(kind) != settings:
                self.faults.set_manual(kind, settings)
                self._fault_params[kind] = settings

    def on_values_changed(self, values):
        if self.started and not self.lockstep and values["rate"] != self._pace_rate:
            # a new rate counts from now, so the tick schedule does not jump
            self._pace_wall0 = self.now_steady()
            self._pace_tick0 = self.tick
        self._pace_rate = values["rate"]
        self._apply_fault_params(values)

    def _publish_faults(self, changes):
        self.guard.mark()   # the active faults go out on diagnostics too
        for item in changes:
            self.pub_faults.publish(String(data=json.dumps(item)))
            self.get_logger().warning(f"fault {item['state']}: {item['name']} ({item['kind']}) at t = "
                                      f"{item['t']:.4f} s, x = {item['x']:.2f} m")

    def _diagnostics_extra(self):
        """Plant fields of ``diagnostics``: active faults, paced round-trip latency, overruns."""
        out = {"tick": self.tick, "active_faults": [lv.event.name for lv in self.faults.active()]}
        if not self.lockstep and self.started:
            lat = sorted(self._latency)
            self._latency = []
            out["overrun_ticks"] = self.overruns
            out["failsafe_ticks"] = self.failsafe_ticks
            out["failsafe_entries"] = self.failsafe_entries
            if lat:
                out["latency_ms"] = {
                    "n": len(lat), "mean": 1e3 * sum(lat) / len(lat),
                    "p99": 1e3 * lat[min(len(lat) - 1, int(0.99 * len(lat)))],
                    "max": 1e3 * lat[-1], "run_max": 1e3 * self._latency_max, "run_n": self._latency_n}
        return out

    # ---- start-up -----------------------------------------------------------------------
    def _expected_edges(self):
        """(topic, publishers needed, subscribers needed) of the graph around this plant."""
        extra = self.values["extra_subscribers"]
        edges = []
        for name in contract.PLANT_OUTPUTS:
            if name == "/clock" and "/clock" not in self.pub:
                continue
            edges.append((name, 1, len(contract.CONSUMERS.get(name, ())) + extra))
        for name in ("speed_ref", "current_ref", "duty", "gates"):
            edges.append((name, 1, len(contract.CONSUMERS[name]) + extra))
        return edges

    def missing_edges(self):
        """What the lockstep start still waits for (empty when the graph is complete).

        Own outputs are checked on the writer side (matched readers), the other
        edges from the graph view, and the controllers named in ``wait_for_ready``
        must have reported on ``graph_ready`` (their writers matched their readers).
        """
        ns = self.get_namespace().rstrip("/")
        missing = []
        for name, n_pub, n_sub in self._expected_edges():
            full = name if name.startswith("/") else f"{ns}/{name}"
            pubs = self.count_publishers(full)
            own = self.pub.get(name)
            subs = own.get_subscription_count() if own is not None else self.count_subscribers(full)
            if pubs < n_pub or subs < n_sub:
                source = contract.TOPIC_BY_NAME[name].source
                users = ", ".join(contract.CONSUMERS.get(name, ())) or "-"
                missing.append(f"{full} (publishers {pubs}/{n_pub} from {source}, subscribers "
                               f"{subs}/{n_sub}: {users}{' + extra' if self.values['extra_subscribers'] else ''})")
        waiting = [n for n in self.wait_for_ready if n not in self.ready_nodes]
        if waiting:
            missing.append("graph_ready from " + ", ".join(waiting) + " (a node of your own in their "
                           "place: remove it from the plant's wait_for_ready parameter)")
        return missing

    def foreign_publishers(self):
        """Lockstep needs exactly one producer per command topic: more means a second
        simulation shares this ROS domain and namespace."""
        ns = self.get_namespace().rstrip("/")
        out = []
        for name in ("gates", "duty", "current_ref", "speed_ref"):
            n = self.count_publishers(f"{ns}/{name}")
            if n > 1:
                out.append(f"{ns}/{name} has {n} publishers")
        return out

    def _on_ready(self, msg):
        self.ready_nodes.add(msg.data)

    def _try_start(self):
        now = self.now_steady()
        missing = self.missing_edges()
        if self.lockstep and not missing:
            foreign = self.foreign_publishers()
            if foreign:
                self._connect_timer.cancel()
                self.fail("lockstep start: " + "; ".join(foreign) + " -- another simulation runs in this "
                          "ROS domain and namespace; use another ROS_DOMAIN_ID or --namespace")
                return
        if missing:
            if now - self._connect_since <= self.values["start_timeout"]:
                return
            if self.lockstep:
                self._connect_timer.cancel()
                self.fail("lockstep start: the graph did not connect within "
                          f"{self.values['start_timeout']:g} s; missing: " + "; ".join(missing))
                return
            # paced: run anyway; ticks without commands are fail-safe (switches open)
            self.get_logger().warning(f"paced start without a complete graph after "
                                      f"{self.values['start_timeout']:g} s; missing: " + "; ".join(missing))
        elif self._connected_at is None:
            self._connected_at = now
        if self._connected_at is not None and now - self._connected_at < self.values["start_delay"]:
            return
        self._connect_timer.cancel()
        self.started = True
        self.wall_start = now
        self._pace_wall0 = now     # paced: the wall time of tick _pace_tick0 (rebased on a rate change)
        self._pace_tick0 = 0
        self._pace_rate = self.values["rate"]
        self.get_logger().info(f"starting {self.values['mode']} run: {self.n_ticks} ticks "
                               f"({self.n_ticks * self.plant.dt:.3f} s of sim time), scenario "
                               f"{self.scenario.name}")
        if self.lockstep:
            self._last_gates_wall = now
            self._watch_checked = now
            self._watch_tick = self.tick
            self._watch = self.create_timer(0.25, self._watch_commands, clock=self.steady_clock)
            self.publish_tick()
        else:
            period = self.plant.dt / self.values["rate"]
            self._pace = self.create_timer(period, self._paced_tick, clock=self.steady_clock)

    # ---- lockstep -----------------------------------------------------------------------
    def on_gates(self, data):
        if self.lockstep:
            if self.finished:
                return  # the run ended or was halted: late commands are ignored
            if not self.started:
                self.guard.reject("gates", "received outside a lockstep run")
                return
            # one compiled call checks the duties, advances and reads the Hall sensors; unsafe or
            # differently laid out messages take the checked path (rejected: all switches open)
            duties = wire.float64_six(data)
            code = -3 if duties is None else self.plant.tick_duties(duties)
            if code < 0:
                self.plant.tick(self._checked_gates(data))
                code = None
            self.tick += 1
            if self.tick >= self.n_ticks:
                self._finish()
                return
            self.publish_tick(code)
        else:
            gates = self._checked_gates(data)
            self.gates[:] = gates
            self.gates_tick = self.tick
            n = self.gates_count
            self.gates_count = n + 1
            # gates lost before the commutation matched (start-up) shift the pairing: the smallest
            # number of halls ever left unanswered is that shift
            lag = self.tick - n - 1
            if lag < self._gates_lag:
                self._gates_lag = lag
            if n + self._gates_lag == self._probe_tick:
                lat = time.monotonic() - self._probe_wall
                self._latency.append(lat)
                self._latency_n += 1
                if lat > self._latency_max:
                    self._latency_max = lat

    def _checked_gates(self, data):
        """The tick's six duties, or all switches open (counted, reported) if they are unsafe."""
        d = wire.float64_array_values(data, 6)
        if len(d) != 6:
            self.guard.reject("gates", f"expected 6 duties, got {len(d)}: all switches opened")
            return self.open_gates
        if sum(d) * 0.0 != 0.0 or min(d) < 0.0 or max(d) > 1.0:  # NaN/inf make the sum non-finite
            self.guard.reject("gates", f"duties must be finite and in [0, 1], got {list(d)}: all switches opened")
            return self.open_gates
        if d[0] + d[3] > 1.0 + 1e-12 or d[1] + d[4] > 1.0 + 1e-12 or d[2] + d[5] > 1.0 + 1e-12:
            self.guard.reject("gates", f"shoot-through (upper + lower duty > 1 on a leg) in {list(d)}: "
                              "all switches opened")
            return self.open_gates
        g = self.gates_in
        g[:] = d
        return g

    def _watch_commands(self):
        if self.finished:
            return
        # no per-tick clock reading: a changed tick count since the last check is progress, and a
        # late check (the executor was busy elsewhere) restarts the wait
        now = self.now_steady()
        late = now - self._watch_checked > 1.0
        self._watch_checked = now
        if self.tick != self._watch_tick or late:
            self._watch_tick = self.tick
            self._last_gates_wall = now
            return
        if now - self._last_gates_wall > self.values["command_timeout"]:
            self.fail(f"lockstep: no 'gates' message from node 'commutation' for tick {self.tick} within "
                      f"{self.values['command_timeout']:g} s (upstream: duty from current_pi, "
                      "current_ref from speed_pi, speed_ref from driver)")

    # ---- paced --------------------------------------------------------------------------
    def _paced_tick(self):
        if self.finished:
            return
        elapsed = self.now_steady() - self._pace_wall0
        due = self._pace_tick0 + int(elapsed * self.values["rate"] / self.plant.dt) + 1
        if due - self.tick > 1:
            self.overruns += min(due, self.n_ticks) - self.tick - 1
        batch = 0
        while self.tick < due and self.tick < self.n_ticks and batch < 1000:
            if not self.publish_tick():
                return
            stale = self.tick - self.gates_tick > 2
            if stale:
                self.failsafe_ticks += 1
                if not self._failsafe and self.gates_tick >= 0:
                    # reported at every entry (the first 20), so a real outage after a late
                    # command is not hidden by it
                    self.failsafe_entries += 1
                    if self.failsafe_entries <= 20:
                        self.guard.fault(f"paced: no gates for more than 2 current-loop periods at tick "
                                         f"{self.tick}: all switches opened")
            elif self._failsafe:
                self.guard.mark()
            self._failsafe = stale
            self.plant.tick(self.open_gates if stale else self.gates)
            self.tick += 1
            batch += 1
        if self.tick >= self.n_ticks:
            self._finish()

    def _finish(self):
        wall = self.now_steady() - self.wall_start
        sim = self.tick * self.plant.dt
        extra = ""
        if not self.lockstep:
            extra = f", {self.overruns} overrun ticks, {self.failsafe_ticks} fail-safe ticks"
        self.get_logger().info(f"run complete: {sim:.3f} s of sim time in {wall:.2f} s wall "
                               f"(real-time factor {sim / wall if wall > 0 else float('inf'):.3f}){extra}")
        self.stop(0)

    @property
    def sim_time(self):
        return self.plant.time


def main(args=None):
    return main_for(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
