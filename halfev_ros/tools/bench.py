"""``halfev-bench``: throughput of the node graph measured against the bare middleware limit.

    halfev-bench [--quick] [--repeats N] [--scenario NAME] [--vehicle NAME]
                 [--sim-time S] [--process-time S] [--bare-ticks N] [--offline-time S]
                 [--rates HZ ...] [--vehicles N ...] [--wall-limit S]
    halfev-bench --write-params FILE [--namespace /car1] [--scenario NAME] [--record]

All figures come from one run on one machine, medians over ``--repeats``:

1. bare middleware limit: stand-in nodes with empty callbacks exchange the
   graph's messages (same topics, types, QoS, subscribers, executor) in
   lockstep: one process, one process plus the real recorder, one process per
   stand-in;
2. the full node graph in lockstep in one process (10 kHz / 1 kHz, recorder
   off and on; 5 kHz / 1 kHz with the recorder);
3. the full graph with one process per node (``halfev-launch --processes``)
   and a two-process split (plant alone, all controllers together);
4. the offline runner ``halfev-sim``;
5. peak memory and recorded versus published message counts;
6. scaling with the current-loop rate and the number of vehicles.

The output is human-readable sections followed by one ``name: value`` line per
figure and PASS/MISS against the performance targets. ``docs/performance.md``
explains every figure. Exit status: 0 when every measurement ran (targets
missed or not), 1 when a measurement failed, 2 for bad input.

Every process started here keeps DDS on this host unless the user chose a
discovery range, logs to a temporary ``ROS_HOME`` and uses ``ROS_DOMAIN_ID``
from the environment or one derived from the process id.
"""

import argparse
import contextlib
import json
import math
import os
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time

from halfev_ros.errors import UserError
from halfev_ros import contract
from halfev_ros.rosenv import apply_safe_defaults

PROG = "halfev-bench"
# Current-loop rate [Hz] of the multi-process runs and the bare pattern's recorder stamps.
GRAPH_RATE = 10000.0
# Plant settle time [s] after the graph is connected, as ``halfev-launch --processes`` uses.
PROCESS_START_DELAY = 1.0
# Environment variable carrying the namespace prefix of one benchmark run to its children.
NS_ENV = "HALFEV_BENCH_NAMESPACE"
RESULT_TAG = "BENCH-RESULT "
STANDINS = ("plant", "driver", "speed_pi", "current_pi", "commutation")
CURRENT_TOPICS = tuple(t.name for t in contract.TOPICS if contract.TICK_LOOP[t.name] == "current")
SPEED_TOPICS = tuple(t.name for t in contract.TOPICS if contract.TICK_LOOP[t.name] == "speed")
# The plant's end-of-run log line (nodes/plant.py): sim seconds, wall seconds, real-time factor.
RUN_COMPLETE = re.compile(r"run complete: ([0-9.]+) s of sim time in ([0-9.]+) s wall "
                          r"\(real-time factor ([0-9.]+|inf)\)")

# Targets: (figure, comparison, threshold, text).
TARGETS = (
    ("graph_lockstep_recorder_on_ratio_to_bare", ">=", 0.70,
     "lockstep, one process, recorder on, 10k/1k: >= 70 % of the bare-with-recorder limit"),
    ("graph_lockstep_5k_recorder_on_rtf", ">=", 1.0,
     "lockstep, one process, recorder on, 5k/1k: >= 1.0x real time"),
    ("graph_lockstep_recorder_off_ratio_to_bare", ">=", 0.70,
     "lockstep, one process, recorder off, 10k/1k: >= 70 % of the bare one-process limit"),
    ("graph_processes_recorder_off_ratio_to_bare", ">=", 0.70,
     "lockstep, one process per node, recorder off: >= 70 % of the bare per-process limit"),
    ("offline_rtf", ">=", 20.0, "offline runner (no current-loop signals): >= 20x real time"),
    ("offline_rtf_record_current", ">=", 20.0, "offline runner (with current-loop signals): >= 20x real time"),
    ("peak_rss_mb", "<", 400.0, "peak RSS of the in-process graph < 400 MB"),
    ("recorder_dropped", "==", 0, "the recorder drops nothing"),
)


class BenchError(UserError, RuntimeError):
    """A measurement could not be taken; the message says which and why."""


# ---------------------------------------------------------------------------------------------
# environment and small helpers
# ---------------------------------------------------------------------------------------------

def prepare_environment(env=os.environ):
    """DDS-safe defaults, a private ROS_HOME, a domain id and an importable package for children."""
    apply_safe_defaults(env)
    env.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    env.setdefault(NS_ENV, f"/halfev_bench_{os.getpid()}")
    domain = env["ROS_DOMAIN_ID"]
    if not domain.isdigit() or int(domain) > 232:
        raise ValueError(f"ROS_DOMAIN_ID must be an integer 0..232, got {domain!r}")
    # Children run ``python -m halfev_ros...``: make this copy of the package importable for them
    # even when it is used from a source tree through a relative PYTHONPATH.
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    parts = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    if not any(os.path.realpath(p) == os.path.realpath(root) for p in parts):
        env["PYTHONPATH"] = os.pathsep.join([root] + parts)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def bench_ns(name):
    """Namespace of the benchmark's graphs: under a prefix of this benchmark run (set once by the
    parent, inherited by its children), so that other graphs in the same domain cannot mix in."""
    prefix = os.environ.setdefault(NS_ENV, f"/halfev_bench_{os.getpid()}")
    return f"{prefix}/{name}"


def foreign_nodes(context, wait=1.0):
    """Nodes of other programs in this ROS domain (outside the benchmark's namespace prefix)."""
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.task import Future
    probe = Node("probe", namespace=bench_ns("probe"), context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(probe)
    try:
        executor.spin_until_future_complete(Future(), timeout_sec=wait)  # let discovery run
        prefix = os.environ[NS_ENV]
        return sorted(f"{ns.rstrip('/')}/{name}" for name, ns in probe.get_node_names_and_namespaces()
                      if not ns.startswith(prefix))
    finally:
        executor.remove_node(probe)
        probe.destroy_node()


def vm_hwm_mb(pid="self"):
    """Peak resident set size (VmHWM) of a process in MB, or None when it is gone."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def descendants(root):
    """Process ids of every descendant of ``root`` (from /proc)."""
    children = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="ascii", errors="replace") as fh:
                stat = fh.read()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    out, stack = [], [root]
    while stack:
        for child in children.get(stack.pop(), ()):
            out.append(child)
            stack.append(child)
    return out


class RssSampler:
    """Samples the VmHWM of every descendant process while a run goes on; ``total_mb`` sums the peaks."""

    def __init__(self, period=0.2):
        self.period = period
        self.peaks = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="rss_sampler", daemon=True)

    def _loop(self):
        me = os.getpid()
        while not self._stop.is_set():
            for pid in descendants(me):
                mb = vm_hwm_mb(pid)
                if mb is not None:
                    self.peaks[pid] = max(mb, self.peaks.get(pid, 0.0))
            self._stop.wait(self.period)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()

    @property
    def total_mb(self):
        return sum(self.peaks.values())


@contextlib.contextmanager
def captured_output(path):
    """Send this process's stdout/stderr (and so its children's) to ``path`` for the block."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for f in (fd,) + saved:
            os.close(f)


def tail(path, lines=12):
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return "".join(fh.readlines()[-lines:]).rstrip()
    except OSError:
        return ""


def parse_run_complete(text, where):
    """(sim s, wall s) of the plant's "run complete" log line; wall from the real-time factor
    (three significant digits more than the rounded wall figure)."""
    found = RUN_COMPLETE.findall(text)
    if not found:
        raise BenchError(f"{where}: no 'run complete' line from the plant in its log output")
    sim, wall, rtf = found[-1]
    sim, wall = float(sim), float(wall)
    if rtf != "inf" and float(rtf) > 0:
        wall = sim / float(rtf)
    return sim, wall


def expected_messages(n_ticks, ratio, publish_clock=True):
    """Messages the graph publishes in ``n_ticks`` current-loop ticks, per the contract's loops."""
    n_speed = n_ticks // ratio
    speed = [t for t in SPEED_TOPICS if publish_clock or t != "/clock"]
    return n_ticks * len(CURRENT_TOPICS) + n_speed * len(speed)


def rate_overrides(current_rate, speed_rate):
    """Overrides setting both loop rates for every node (each node reads its own keys)."""
    from halfev_ros.config.params import NODE_SPECS
    return {node: {"current_loop_rate": float(current_rate), "speed_loop_rate": float(speed_rate)}
            for node in NODE_SPECS}


def load_inputs(scenario_name, vehicle, current_rate=10000.0, speed_rate=1000.0):
    from halfev_ros.config.params import load_config
    from halfev_ros.config.scenario import Scenario
    scenario = Scenario.load(scenario_name)
    config = load_config(vehicle or scenario.vehicle, rate_overrides(current_rate, speed_rate))
    return config, scenario


# ---------------------------------------------------------------------------------------------
# bare stand-ins: the graph's message pattern with empty callbacks
# ---------------------------------------------------------------------------------------------

def standin_classes():
    """Node classes that exchange the graph's messages per tick and compute nothing.

    Subscriptions are raw (no deserialization) and every message is serialized once up front, so
    a tick costs only the middleware's own work: the limit of any node graph with this pattern.
    """
    import rclpy.task
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import BatteryState, JointState
    from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, UInt8MultiArray
    from halfev_ros.nodes.common import TICK_QOS

    class BarePlant(Node):
        """Publishes tick k's sensors, waits for tick k's gates, repeats (the plant's lockstep).

        The measured interval runs from the gates of tick ``warmup`` to the last gates.
        """

        def __init__(self, ratio, ticks, warmup=0, extra_subscribers=0, settle=0.0, publish_clock=True,
                     **kwargs):
            super().__init__("plant", **kwargs)
            self.ratio, self.total, self.warmup = ratio, warmup + ticks, warmup
            self.extra, self.settle = extra_subscribers, settle
            self.tick = 0
            self.t_start = self.t_end = None
            self.failure = None
            self.done = rclpy.task.Future()
            q = TICK_QOS
            hall = UInt8MultiArray(data=[1, 0, 1])
            cur = Float64MultiArray(data=[12.5, -12.5, 0.0])
            joint = JointState(name=list(contract.WHEEL_NAMES), position=[0.0], velocity=[0.0],
                               effort=[0.0])
            bus = BatteryState(voltage=300.0, current=10.0)
            state = Float64MultiArray(data=[0.0] * len(contract.PLANT_STATE_LABELS))
            state.layout.dim = [MultiArrayDimension(label=label, size=1, stride=1)
                                for label in contract.PLANT_STATE_LABELS]
            speed = [("wheel_speed", Float64, Float64(data=59.5)), ("vehicle_speed", Float64, Float64(data=16.7)),
                     ("wheel_state", JointState, joint), ("dc_bus", BatteryState, bus),
                     ("plant_state", Float64MultiArray, state)]
            if publish_clock:
                speed.insert(0, ("/clock", Clock, Clock()))
            self.topics = [name for name, _, _ in speed] + ["hall", "phase_currents"]
            self.speed_out = [(self.create_publisher(cls, name, q), serialize_message(msg))
                              for name, cls, msg in speed]
            self.p_hall = self.create_publisher(UInt8MultiArray, "hall", q)
            self.p_cur = self.create_publisher(Float64MultiArray, "phase_currents", q)
            self.m_hall, self.m_cur = serialize_message(hall), serialize_message(cur)
            self.create_subscription(Float64MultiArray, "gates", self.on_gates, q, raw=True)
            self._since = time.monotonic()
            self._connected = None
            self._last_gates = None
            self._timer = self.create_timer(0.02, self._try_start)

        def _missing(self):
            # The graph view of this process may be ahead of the writers' matching: require both.
            ns = self.get_namespace().rstrip("/")
            missing = [f"{pub.topic_name} (matched subscribers {pub.get_subscription_count()}/{need})"
                       for pub, need in self._own_needs() if pub.get_subscription_count() < need]
            for name in self.topics + ["speed_ref", "current_ref", "duty", "gates"]:
                full = name if name.startswith("/") else f"{ns}/{name}"
                need = len(contract.CONSUMERS.get(name, ())) + self.extra
                if self.count_publishers(full) < 1 or self.count_subscribers(full) < need:
                    missing.append(f"{full} (publishers {self.count_publishers(full)}/1, subscribers "
                                   f"{self.count_subscribers(full)}/{need})")
            return missing

        def _own_needs(self):
            pubs = [p for p, _ in self.speed_out] + [self.p_hall, self.p_cur]
            return [(p, len(contract.CONSUMERS.get(name, ())) + self.extra) for p, name in zip(pubs, self.topics)]

        def _try_start(self):
            now = time.monotonic()
            if self._last_gates is not None:   # running: watch for a stalled tick
                if now - self._last_gates > 10.0:
                    self._fail(f"bare stand-ins: no gates for tick {self.tick} within 10 s")
                return
            missing = self._missing()
            if missing:
                if now - self._since > 30.0:
                    self._fail("bare stand-ins did not connect within 30 s; missing: " + "; ".join(missing))
                return
            self._connected = self._connected or now
            if now - self._connected < self.settle:
                return
            self._last_gates = now
            if self.warmup == 0:
                self.t_start = time.monotonic()
            self.publish_tick()

        def _fail(self, text):
            self.failure = text
            self._timer.cancel()
            if not self.done.done():
                self.done.set_result(False)

        def publish_tick(self):
            if self.tick % self.ratio == 0:
                for pub, msg in self.speed_out:
                    pub.publish(msg)
            self.p_hall.publish(self.m_hall)
            self.p_cur.publish(self.m_cur)

        def on_gates(self, _msg):
            self.tick += 1
            if self.tick == self.warmup:
                self.t_start = time.monotonic()
            if self.tick >= self.total:
                self.t_end = time.monotonic()
                self._timer.cancel()
                if not self.done.done():
                    self.done.set_result(True)
                return
            self._last_gates = time.monotonic()
            self.publish_tick()

        def ticks_per_s(self):
            return (self.total - self.warmup) / (self.t_end - self.t_start)

    class BareCurrentPI(Node):
        """Answers ``duty`` once it has tick n's hall and phase currents (and current_ref on speed ticks)."""

        def __init__(self, ratio, **kwargs):
            super().__init__("current_pi", **kwargs)
            self.ratio = ratio
            self.n_hall = self.n_cur = self.n_ref = self.sent = 0
            self.msg = serialize_message(Float64(data=0.1))
            self.pub = self.create_publisher(Float64, "duty", TICK_QOS)
            self.create_subscription(UInt8MultiArray, "hall", self.on_hall, TICK_QOS, raw=True)
            self.create_subscription(Float64MultiArray, "phase_currents", self.on_cur, TICK_QOS, raw=True)
            self.create_subscription(Float64, "current_ref", self.on_ref, TICK_QOS, raw=True)

        def on_hall(self, _msg):
            self.n_hall += 1
            self.answer()

        def on_cur(self, _msg):
            self.n_cur += 1
            self.answer()

        def on_ref(self, _msg):
            self.n_ref += 1
            self.answer()

        def answer(self):
            while self.n_hall > self.sent and self.n_cur > self.sent:
                if self.sent % self.ratio == 0 and self.n_ref <= self.sent // self.ratio:
                    return
                self.pub.publish(self.msg)
                self.sent += 1

    class BareCommutation(Node):
        """Answers ``gates`` once it has tick n's hall and duty."""

        def __init__(self, **kwargs):
            super().__init__("commutation", **kwargs)
            self.n_hall = self.n_duty = self.sent = 0
            self.msg = serialize_message(Float64MultiArray(data=[0.55, 0.0, 0.0, 0.0, 0.45, 0.0]))
            self.pub = self.create_publisher(Float64MultiArray, "gates", TICK_QOS)
            self.create_subscription(UInt8MultiArray, "hall", self.on_hall, TICK_QOS, raw=True)
            self.create_subscription(Float64, "duty", self.on_duty, TICK_QOS, raw=True)

        def on_hall(self, _msg):
            self.n_hall += 1
            self.answer()

        def on_duty(self, _msg):
            self.n_duty += 1
            self.answer()

        def answer(self):
            while self.n_hall > self.sent and self.n_duty > self.sent:
                self.pub.publish(self.msg)
                self.sent += 1

    class BareSpeedPI(Node):
        """Answers ``current_ref`` once it has tick n's wheel speed and speed reference."""

        def __init__(self, **kwargs):
            super().__init__("speed_pi", **kwargs)
            self.n_w = self.n_ref = self.sent = 0
            self.msg = serialize_message(Float64(data=20.0))
            self.pub = self.create_publisher(Float64, "current_ref", TICK_QOS)
            self.create_subscription(Float64, "wheel_speed", self.on_w, TICK_QOS, raw=True)
            self.create_subscription(Float64, "speed_ref", self.on_ref, TICK_QOS, raw=True)

        def on_w(self, _msg):
            self.n_w += 1
            self.answer()

        def on_ref(self, _msg):
            self.n_ref += 1
            self.answer()

        def answer(self):
            while self.n_w > self.sent and self.n_ref > self.sent:
                self.pub.publish(self.msg)
                self.sent += 1

    class BareDriver(Node):
        """Answers every ``wheel_state`` with a ``speed_ref``."""

        def __init__(self, **kwargs):
            super().__init__("driver", **kwargs)
            self.msg = serialize_message(Float64(data=16.7))
            self.pub = self.create_publisher(Float64, "speed_ref", TICK_QOS)
            self.create_subscription(JointState, "wheel_state", self.on_state, TICK_QOS, raw=True)

        def on_state(self, _msg):
            self.pub.publish(self.msg)

    return {"plant": BarePlant, "current_pi": BareCurrentPI, "commutation": BareCommutation,
            "speed_pi": BareSpeedPI, "driver": BareDriver}


def make_standin(name, ratio, ticks=0, warmup=0, extra_subscribers=0, settle=0.0, **node_kwargs):
    cls = standin_classes()[name]
    if name == "plant":
        return cls(ratio, ticks, warmup, extra_subscribers, settle, **node_kwargs)
    if name == "current_pi":
        return cls(ratio, **node_kwargs)
    return cls(**node_kwargs)


def recorder_overrides(output, current_rate, speed_rate):
    from rclpy.parameter import Parameter
    return [Parameter("output", value=output), Parameter("current_loop_rate", value=float(current_rate)),
            Parameter("speed_loop_rate", value=float(speed_rate))]


def spin_until_done(executor, futures, wall_limit, failed=lambda: None):
    """Spin (with timeouts: EventsExecutor must not spin unbounded) until every future is done."""
    t_end = time.monotonic() + wall_limit
    for fut in futures:
        while not fut.done():
            problem = failed()
            if problem:
                raise BenchError(problem)
            if time.monotonic() > t_end:
                raise BenchError(f"run did not finish within {wall_limit:g} s of wall time")
            executor.spin_until_future_complete(fut, timeout_sec=0.1)


def drain_recorders(executor, recorders, quiet=0.1, limit=5.0):
    """Spin until the recorders' received counts stop changing (the last messages in flight)."""
    from rclpy.task import Future
    last = None
    t_end = time.monotonic() + limit
    while time.monotonic() < t_end:
        executor.spin_until_future_complete(Future(), timeout_sec=quiet)
        counts = [sum(s["received"] for s in r.stats().values()) for r in recorders]
        if counts == last:
            return
        last = counts


def recorded_count(stats):
    return sum(s["written"] for s in stats.values())


def run_bare_in_process(ns, ticks, warmup, ratio, record, wall_limit):
    """One lockstep run of the stand-ins in one process. Returns (ticks/s, published, recorded)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    context = Context()
    rclpy.init(args=[], context=context)
    tmp = tempfile.mkdtemp(prefix="halfev_bench_bag_")
    nodes, recorder = [], None
    executor = EventsExecutor(context=context)
    try:
        for name in STANDINS[::-1]:  # plant last, as the launcher does
            nodes.append(make_standin(name, ratio, ticks, warmup, 1 if record else 0,
                                      namespace=ns, context=context))
        plant = nodes[-1]
        if record:
            from halfev_ros.nodes.recorder import Recorder
            recorder = Recorder(namespace=ns, context=context, parameter_overrides=recorder_overrides(
                os.path.join(tmp, "bag"), GRAPH_RATE, GRAPH_RATE / ratio))
            nodes.append(recorder)
        for node in nodes:
            executor.add_node(node)
        spin_until_done(executor, [plant.done], wall_limit, lambda: plant.failure)
        if plant.failure:
            raise BenchError(plant.failure)
        recorded = None
        if recorder is not None:
            drain_recorders(executor, [recorder])
            recorder.close()
            recorded = recorded_count(recorder.stats())
        return plant.ticks_per_s(), expected_messages(plant.total, ratio), recorded
    finally:
        for node in nodes:
            if recorder is node:
                node.close()
            executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        shutil.rmtree(tmp, ignore_errors=True)


def role_standin(args):
    """One stand-in in its own process (``--role standin --node NAME``)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future
    rclpy.init(args=[])
    node = None
    try:
        node = make_standin(args.node, args.ratio, args.ticks, args.warmup, 0, args.settle,
                            namespace=args.namespace)
        executor = EventsExecutor()
        executor.add_node(node)
        if args.node == "plant":
            spin_until_done(executor, [node.done], args.wall_limit, lambda: node.failure)
            if node.failure:
                print(f"{PROG}: {node.failure}", file=sys.stderr)
                return 1
            print(RESULT_TAG + json.dumps({"ticks_per_s": node.ticks_per_s()}), flush=True)
            return 0
        while rclpy.ok():
            executor.spin_until_future_complete(Future(), timeout_sec=0.5)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except BenchError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def stop_processes(procs, grace=10.0):
    """SIGINT (a clean ROS shutdown) to every live process, then wait; kill what does not exit."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace
    for p in procs:
        try:
            p.wait(timeout=max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def bench_command(*args):
    return [sys.executable, "-m", "halfev_ros.tools.bench"] + [str(a) for a in args]


def run_bare_processes(ns, ticks, warmup, ratio, wall_limit):
    """One lockstep run with every stand-in in its own process. Returns ticks/s."""
    tmp = tempfile.mkdtemp(prefix="halfev_bench_bare_")
    procs = []
    try:
        # Settle as the launcher does: other processes' writers may match a moment after this one's.
        common = ["--namespace", ns, "--ratio", ratio, "--ticks", ticks, "--warmup", warmup,
                  "--settle", PROCESS_START_DELAY, "--wall-limit", wall_limit]
        logs = {}
        for name in STANDINS[::-1]:
            logs[name] = os.path.join(tmp, f"{name}.log")
            with open(logs[name], "w", encoding="utf-8") as err:
                out = subprocess.PIPE if name == "plant" else subprocess.DEVNULL
                procs.append(subprocess.Popen(bench_command("--role", "standin", "--node", name, *common),
                                              stdout=out, stderr=err, text=True))
        plant = procs[-1]
        try:
            stdout, _ = plant.communicate(timeout=wall_limit + 40.0)
        except subprocess.TimeoutExpired:
            raise BenchError(f"bare per-process run: plant stand-in did not finish within "
                             f"{wall_limit + 40.0:g} s") from None
        for p, name in zip(procs[:-1], STANDINS[::-1]):
            if p.poll() is not None:
                raise BenchError(f"bare per-process run: stand-in {name} exited early "
                                 f"(status {p.returncode}): {tail(logs[name], 5)}")
        result = [json.loads(line[len(RESULT_TAG):]) for line in stdout.splitlines()
                  if line.startswith(RESULT_TAG)]
        if plant.returncode != 0 or not result:
            raise BenchError(f"bare per-process run failed (plant stand-in status {plant.returncode}): "
                             f"{tail(logs['plant'], 5)}")
        return result[0]["ticks_per_s"]
    finally:
        stop_processes(procs)
        shutil.rmtree(tmp, ignore_errors=True)


# ---------------------------------------------------------------------------------------------
# the full graph in one process
# ---------------------------------------------------------------------------------------------

def run_graph_in_process(scenario_name, vehicle, current_rate, speed_rate, vehicles, duration, record,
                         wall_limit):
    """One lockstep run of the real graph (``launch.InProcessGraph``).

    Returns a dict: ticks/s per vehicle, real-time factor, published and recorded message counts.
    Wall time runs from the earliest plant start (graph connected) to the last plant's finish.
    """
    from halfev_ros.tools.launch import InProcessGraph, node_parameters, recorder_parameters
    config, scenario = load_inputs(scenario_name, vehicle, current_rate, speed_rate)
    tmp = tempfile.mkdtemp(prefix="halfev_bench_graph_")
    names = [bench_ns(f"car{i + 1}") for i in range(vehicles)]
    plan = [(ns, node_parameters(config, scenario, "lockstep", duration, record=record,
                                 publish_clock=(i == 0))) for i, ns in enumerate(names)]
    recs = [(ns, recorder_parameters(config, scenario, os.path.join(tmp, ns.strip("/"))))
            for ns in names] if record else []
    graph = InProcessGraph(plan, recs)
    recorders = list(graph.recorders)
    try:
        def failed():
            bad = graph.failed()
            return "; ".join(f"{n.get_fully_qualified_name()}: {n.failure}" for n in bad) if bad else None
        spin_until_done(graph.executor, [p.done for p in graph.plants], wall_limit, failed)
        problem = failed()
        if problem:
            raise BenchError(problem)
        t_end = graph.plants[0].now_steady()
        t_start = min(p.wall_start for p in graph.plants)
        graph.drain()
        wall = t_end - t_start
        plant = graph.plants[0]
        out = {"ticks_per_s": plant.tick / wall, "rtf": plant.tick * plant.plant.dt / wall}
    finally:
        graph.shutdown()   # closes the recorders: their counts are final afterwards
        shutil.rmtree(tmp, ignore_errors=True)
    if record:
        out["published"] = sum(expected_messages(p.tick, p.ratio, publish_clock=True) for p in graph.plants[:1])
        out["recorded"] = recorded_count(recorders[0].stats())
    return out


def _run_case_once(case):
    """One run of an in-process case: {"ticks_per_s", "rtf", "published", "recorded"}."""
    if case["kind"] == "bare":
        tps, pub, rec = run_bare_in_process(bench_ns("bare"), case["ticks"], case["warmup"], case["ratio"],
                                            case["record"], case["wall_limit"])
        return {"ticks_per_s": tps, "rtf": None, "published": pub, "recorded": rec}
    return run_graph_in_process(case["scenario"], case["vehicle"], case["current_rate"], case["speed_rate"],
                                case["vehicles"], case["duration"], case["record"], case["wall_limit"])


def role_inproc(args):
    """Run the in-process cases of ``--spec`` (JSON ``{"rounds", "cases"}``), one run of every case per
    round so that slow drifts of the machine's load hit all cases alike; print one result line per case."""
    spec = json.loads(args.spec)
    cases = spec["cases"]
    if spec.get("check_domain"):
        import rclpy
        from rclpy.context import Context
        context = Context()
        rclpy.init(args=[], context=context)
        try:
            print(RESULT_TAG + json.dumps({"label": "_domain", "foreign": foreign_nodes(context)}), flush=True)
        finally:
            rclpy.try_shutdown(context=context)
    results = {c["label"]: {"label": c["label"], "ticks_per_s": [], "rtf": [], "published": 0, "recorded": 0}
               for c in cases}
    # Load compiled code and warm DDS once per kind, untimed.
    warm = {"bare": lambda c: run_bare_in_process(bench_ns("bare"), 10 * c["ratio"], 0, c["ratio"], False, 60.0),
            "graph": lambda c: run_graph_in_process(c["scenario"], c["vehicle"], 10000.0, 1000.0, 1, 0.02,
                                                    False, 120.0)}
    for kind in sorted({c["kind"] for c in cases}):
        first = next(c for c in cases if c["kind"] == kind)
        try:
            warm[kind](first)
        except Exception as exc:  # noqa: BLE001 - the timed runs below report it per case
            print(f"{PROG}: warm-up of the {kind} runs failed: {exc}", file=sys.stderr)
    for _ in range(spec["rounds"]):
        for case in cases:
            res = results[case["label"]]
            if "error" in res:
                continue
            try:
                r = _run_case_once(case)
            except Exception as exc:  # noqa: BLE001 - reported to the parent, which prints it
                res["error"] = str(exc) if isinstance(exc, BenchError) else f"{type(exc).__name__}: {exc}"
                continue
            res["ticks_per_s"].append(r["ticks_per_s"])
            res["rtf"].append(r["rtf"])
            if case["record"]:
                res["published"] += r["published"]
                res["recorded"] += r["recorded"]
    hwm = vm_hwm_mb()
    for case in cases:
        results[case["label"]]["vmhwm_mb"] = hwm
        print(RESULT_TAG + json.dumps(results[case["label"]]), flush=True)
    return 0


def run_inproc_child(cases, rounds, wall_limit, check_domain=False):
    """Run in-process cases in a fresh child process, ``rounds`` interleaved rounds.

    A child of its own keeps the measured process free of earlier runs: its peak RSS is that of
    the graph (and the stand-ins) alone, and every child starts DDS afresh.
    """
    with tempfile.NamedTemporaryFile("w+", prefix="halfev_bench_child_", suffix=".log", delete=False) as err:
        path = err.name
    try:
        with open(path, "w", encoding="utf-8") as err:
            try:
                spec = json.dumps({"rounds": rounds, "cases": cases, "check_domain": check_domain})
                proc = subprocess.run(bench_command("--role", "inproc", "--spec", spec),
                                      stdout=subprocess.PIPE, stderr=err, text=True,
                                      timeout=wall_limit * (2 + rounds * len(cases)) + 60)
            except subprocess.TimeoutExpired:
                raise BenchError(f"in-process benchmark child did not finish: {tail(path)}") from None
        results = {}
        for line in proc.stdout.splitlines():
            if line.startswith(RESULT_TAG):
                r = json.loads(line[len(RESULT_TAG):])
                results[r["label"]] = r
        missing = [c["label"] for c in cases if c["label"] not in results]
        if missing:
            raise BenchError(f"in-process benchmark child (status {proc.returncode}) gave no result for "
                             f"{', '.join(missing)}: {tail(path)}")
        return results
    finally:
        os.unlink(path)


# ---------------------------------------------------------------------------------------------
# the full graph with processes
# ---------------------------------------------------------------------------------------------

def run_graph_processes(scenario_name, vehicle, duration, record, wall_limit):
    """One ``launch.run_processes`` run. Returns (sim s, wall s from the plant's log, published,
    recorded, summed peak RSS MB of the children, a note on missing recorded messages)."""
    from halfev_ros.tools.launch import node_parameters, recorder_parameters, run_processes
    config, scenario = load_inputs(scenario_name, vehicle)
    tmp = tempfile.mkdtemp(prefix="halfev_bench_proc_")
    ns = bench_ns("car1")
    out_dir = os.path.join(tmp, "bag")
    try:
        plan = [(ns, node_parameters(config, scenario, "lockstep", duration, record=record,
                                     start_delay=PROCESS_START_DELAY))]
        recs = [(ns, recorder_parameters(config, scenario, out_dir))] if record else []
        log = os.path.join(tmp, "run.log")
        with RssSampler() as rss, captured_output(log):
            code, message = run_processes(plan, recs, False, wall_limit)
        with open(log, encoding="utf-8", errors="replace") as fh:
            text = fh.read()
        if code != 0:
            raise BenchError(f"halfev-launch --processes ({'recorder on' if record else 'recorder off'}, "
                             f"{duration:g} s): {message}; last output:\n{tail(log)}")
        sim, wall = parse_run_complete(text, "halfev-launch --processes")
        published = recorded = None
        note = ""
        if record:
            from halfev_ros.io.bag import read_metadata
            meta = read_metadata(out_dir)
            if not meta:
                raise BenchError(f"recorder of the --processes run left no metadata.yaml in {out_dir}")
            ratio = int(round(config["plant"]["current_loop_rate"] / config["plant"]["speed_loop_rate"]))
            n_ticks = int(round(sim * config["plant"]["current_loop_rate"]))
            published = expected_messages(n_ticks, ratio)
            counts = {t["topic_metadata"]["name"]: int(t["message_count"])
                      for t in meta.get("topics_with_message_count", ())}
            recorded = sum(counts.values())
            if recorded != published:
                note = records_note(counts, ns, n_ticks, ratio, text, duration)
        return sim, wall, published, recorded, rss.total_mb, note
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def records_note(counts, ns, n_ticks, ratio, log_text, duration):
    """Which topics of a recorded multi-process run came short, with the recorder's own summary."""
    short = []
    for name in CURRENT_TOPICS + SPEED_TOPICS:
        full = name if name.startswith("/") else f"{ns}/{name}"
        want = n_ticks if name in CURRENT_TOPICS else n_ticks // ratio
        if counts.get(full, 0) != want:
            short.append(f"{full} {counts.get(full, 0)}/{want}")
    summary = [line.split("]: ", 1)[-1] for line in log_text.splitlines()
               if "recorder" in line and ("lost" in line or "closed:" in line or "behind" in line)]
    return (f"{duration:g} s run: recorded/published " + ", ".join(short)
            + ("; recorder: " + " | ".join(summary) if summary else ""))


def slope(short, long, what):
    """Real-time factor from a short and a long run: their difference removes the first-tick costs
    (lazy loading of compiled code, first deliveries) that both runs share."""
    (sim1, wall1), (sim2, wall2) = short, long
    if not (sim2 > sim1 and wall2 > wall1):
        raise BenchError(f"{what}: the long run ({sim2:g} s sim in {wall2:.3f} s) was not longer than the "
                         f"short one ({sim1:g} s sim in {wall1:.3f} s); use a longer --process-time")
    return (sim2 - sim1) / (wall2 - wall1)


def role_controllers(args, ros_args):
    """Driver, speed PI, current PI and commutation nodes in one process on one EventsExecutor.

    Node parameters and namespace come from ``--ros-args`` like any node's.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future
    from halfev_ros.nodes.commutation import CommutationNode
    from halfev_ros.nodes.current_pi import CurrentPINode
    from halfev_ros.nodes.driver import DriverNode
    from halfev_ros.nodes.speed_pi import SpeedPINode
    from halfev_ros.config.params import ConfigError
    rclpy.init(args=[sys.argv[0]] + ros_args)
    nodes = []
    try:
        for cls in (DriverNode, SpeedPINode, CurrentPINode, CommutationNode):
            nodes.append(cls())
        executor = EventsExecutor()
        for node in nodes:
            executor.add_node(node)
        while rclpy.ok():
            failed = [n for n in nodes if n.exit_code]
            if failed:
                for n in failed:
                    print(f"{PROG}: node {n.get_fully_qualified_name()} failed: {n.failure}", file=sys.stderr)
                return 1
            executor.spin_until_future_complete(Future(), timeout_sec=0.5)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


def run_two_process_split(scenario_name, vehicle, duration, wall_limit):
    """Plant alone in one process (its installed executable), all controllers in another.

    Returns (sim s, wall s from the plant's log, summed peak RSS MB).
    """
    from halfev_ros.tools.launch import executable, node_parameters, write_params_file
    config, scenario = load_inputs(scenario_name, vehicle)
    tmp = tempfile.mkdtemp(prefix="halfev_bench_split_")
    ns = bench_ns("car1")
    procs = []
    try:
        params = os.path.join(tmp, "car1.yaml")
        write_params_file(params, ns, node_parameters(config, scenario, "lockstep", duration,
                                                      start_delay=PROCESS_START_DELAY))
        ros_args = ["--ros-args", "-r", f"__ns:={ns}", "--params-file", params]
        clog, plog = os.path.join(tmp, "controllers.log"), os.path.join(tmp, "plant.log")
        with RssSampler() as rss:
            with open(clog, "w", encoding="utf-8") as cerr, open(plog, "w", encoding="utf-8") as perr:
                procs.append(subprocess.Popen(bench_command("--role", "controllers", *ros_args),
                                              stdout=cerr, stderr=cerr))
                procs.append(subprocess.Popen(executable("plant") + ros_args, stdout=perr, stderr=perr))
                try:
                    code = procs[1].wait(timeout=wall_limit + 60.0)
                except subprocess.TimeoutExpired:
                    raise BenchError(f"two-process split: the plant did not finish within {wall_limit + 60:g} s"
                                     ) from None
                if procs[0].poll() is not None:
                    raise BenchError(f"two-process split: the controllers process exited early "
                                     f"(status {procs[0].returncode}): {tail(clog, 5)}")
                if code != 0:
                    raise BenchError(f"two-process split: the plant failed (status {code}): {tail(plog, 5)}")
        with open(plog, encoding="utf-8", errors="replace") as fh:
            sim, wall = parse_run_complete(fh.read(), "two-process split")
        return sim, wall, rss.total_mb
    finally:
        stop_processes(procs)
        shutil.rmtree(tmp, ignore_errors=True)


# ---------------------------------------------------------------------------------------------
# the benchmark
# ---------------------------------------------------------------------------------------------

def median(values):
    values = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.median(values) if values else float("nan")


def paired_ratio(numerators, denominators):
    """Median over rounds of numerator/denominator measured in the same round."""
    return median([ratio(a, b) for a, b in zip(numerators, denominators)])


def ratio(a, b):
    ok = a is not None and b is not None and math.isfinite(a) and math.isfinite(b) and b > 0
    return a / b if ok else float("nan")


def fmt(value):
    """A figure as text: integers as they are, floats to a sensible precision, missing as nan."""
    if isinstance(value, bool) or value is None:
        return "nan"
    if isinstance(value, int):
        return str(value)
    if not math.isfinite(value):
        return "nan"
    if abs(value) >= 1000:
        return f"{value:.0f}"
    if abs(value) >= 10:
        return f"{value:.1f}"
    return f"{value:.3f}"


def runs_text(values):
    return "runs: " + ", ".join(fmt(v) for v in values) if values else "no runs"


class Report:
    """Figures (printed as ``name: value`` at the end), report lines and failures."""

    def __init__(self):
        self.figures = {}
        self.errors = []
        self.published = 0
        self.recorded = 0

    @staticmethod
    def section(title):
        print(f"\n== {title} ==", flush=True)

    @staticmethod
    def line(text):
        print("  " + text, flush=True)

    def set(self, name, value):
        self.figures[name] = value
        return value

    def error(self, what, exc):
        """Note a failed measurement (listed at the end of the report; progress on stderr now)."""
        text = str(exc) or repr(exc)
        self.errors.append(f"{what}: {text}")
        progress(f"FAILED {what}: {text.splitlines()[0]}")

    def count(self, label, published, recorded):
        """Recorder check of one kind of run: messages published by the graph vs written to the bag."""
        self.set(f"{label}_published", published)
        self.set(f"{label}_recorded", recorded)
        self.published += published
        self.recorded += recorded
        self.line(f"  messages published {published}, recorded {recorded}"
                  + ("" if published == recorded else f"  ({published - recorded} missing)"))


def progress(text):
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def settings(args):
    """Run sizes of ``--quick`` and of the full benchmark; explicit options win."""
    quick = args.quick
    s = {
        "repeats": args.repeats if args.repeats is not None else (1 if quick else 3),
        "sim_time": args.sim_time if args.sim_time is not None else (0.2 if quick else 2.0),
        "process_time": args.process_time if args.process_time is not None else (0.4 if quick else 1.5),
        "process_method": args.process_method or ("single" if quick else "diff"),
        "bare_ticks": args.bare_ticks if args.bare_ticks is not None else (3000 if quick else 30000),
        "offline_time": args.offline_time if args.offline_time is not None else (5.0 if quick else None),
        "rates": args.rates or ([5000.0, 10000.0] if quick else [2000.0, 5000.0, 10000.0, 20000.0]),
        "vehicles": args.vehicles or ([1, 2] if quick else [1, 2, 4]),
        "scale_ticks": args.scale_ticks if args.scale_ticks is not None else (2000 if quick else 10000),
    }
    s["short_time"] = min(0.05, s["process_time"] / 4)
    s["bare_warmup"] = max(10, s["bare_ticks"] // 10) // 10 * 10
    return s


def _graph_case(label, scen, veh, current_rate, record, duration, limit, vehicles=1):
    return dict(label=label, kind="graph", scenario=scen, vehicle=veh, current_rate=float(current_rate),
                speed_rate=1000.0, vehicles=vehicles, duration=duration, record=record, wall_limit=limit)


def _child_results(rep, what, cases, rounds, limit, check_domain=False):
    try:
        res = run_inproc_child(cases, rounds, limit, check_domain)
    except BenchError as exc:
        rep.error(what, exc)
        res = {}
    for case in cases:
        r = res.setdefault(case["label"], {"ticks_per_s": [], "rtf": [], "published": 0, "recorded": 0,
                                           "vmhwm_mb": None, "error": "no result" if not res else None})
        if r.get("error"):
            rep.error(case["label"], r["error"])
    return res


def _process_rtf(label, method, run, s):
    """RTF of one multi-process measurement by ``method``; returns (rtf, the runs' outputs)."""
    if method == "single":
        out = run(s["process_time"])
        if not out[1] > 0:
            raise BenchError(f"{label}: the plant reported {out[1]} s of wall time")
        return out[0] / out[1], [out]
    short, long = run(s["short_time"]), run(s["process_time"])
    return slope(short[:2], long[:2], label), [short, long]


def measure_processes(rep, s, scen, veh, limit):
    """Rounds of: bare stand-ins per process, graph per process (recorder off, on), two-process split."""
    R = s["repeats"]
    out = {k: [] for k in ("bare", "off", "on", "split")}
    counts = {"published": 0, "recorded": 0, "notes": []}
    rss = {"processes": 0.0, "split": 0.0}
    failed = set()
    for i in range(R):
        progress(f"multi-process runs, round {i + 1} of {R}")
        if "bare" not in failed:
            try:
                out["bare"].append(run_bare_processes(bench_ns("bare"), max(s["bare_ticks"] // 2, 100),
                                                      s["bare_warmup"], 10, limit))
            except BenchError as exc:
                rep.error("bare_processes", exc)
                failed.add("bare")
        for key, record in (("off", False), ("on", True)):
            if key in failed:
                continue
            label = f"graph_processes_recorder_{key}"
            try:
                rtf, runs = _process_rtf(label, s["process_method"],
                                         lambda d: run_graph_processes(scen, veh, d, record, limit), s)
            except BenchError as exc:
                rep.error(label, exc)
                failed.add(key)
                continue
            out[key].append(rtf)
            for r in runs:
                rss["processes"] = max(rss["processes"], r[4])
                if record:
                    counts["published"] += r[2]
                    counts["recorded"] += r[3]
                    if r[5]:
                        counts["notes"].append(r[5])
        if "split" not in failed:
            try:
                rtf, runs = _process_rtf("two_process_split", s["process_method"],
                                         lambda d: run_two_process_split(scen, veh, d, limit), s)
                out["split"].append(rtf)
                rss["split"] = max([rss["split"]] + [r[2] for r in runs])
            except BenchError as exc:
                rep.error("two_process_split", exc)
                failed.add("split")
    return out, counts, rss


def bench(args):
    s = settings(args)
    rep = Report()
    t_begin = time.monotonic()
    limit = args.wall_limit
    scen, veh = args.scenario, args.vehicle
    _, scenario = load_inputs(scen, veh)  # bad names fail here, before anything runs
    R = s["repeats"]
    ratio_rounds = "median over rounds of the ratio measured in the same round"

    # ---- measurements (progress on stderr) ---------------------------------------------------
    main_cases = [
        dict(label="bare_one_process", kind="bare", ticks=s["bare_ticks"], warmup=s["bare_warmup"], ratio=10,
             record=False, wall_limit=limit),
        _graph_case("graph_lockstep_recorder_off", scen, veh, 10000, False, s["sim_time"], limit),
        dict(label="bare_with_recorder", kind="bare", ticks=s["bare_ticks"], warmup=s["bare_warmup"], ratio=10,
             record=True, wall_limit=limit),
        _graph_case("graph_lockstep_recorder_on", scen, veh, 10000, True, s["sim_time"], limit),
        _graph_case("graph_lockstep_5k_recorder_on", scen, veh, 5000, True, s["sim_time"], limit),
    ]
    progress(f"in-process runs: {len(main_cases)} cases x {R} round(s)")
    main = _child_results(rep, "in-process runs", main_cases, R, limit, check_domain=True)
    foreign = main.get("_domain", {}).get("foreign", [])
    proc, proc_counts, proc_rss = measure_processes(rep, s, scen, veh, limit)

    progress("offline runner")
    offline = {}
    try:
        from halfev_ros.sim import runner as sim
        config, _ = load_inputs(scen, veh)
        sim.run(config, scenario, 0.01, record_current=True)  # load compiled code; not timed
        for _ in range(R):
            for record in (False, True):
                res = sim.run(config, scenario, s["offline_time"], record_current=record)
                offline.setdefault(record, []).append(res.duration / res.wall_time)
    except Exception as exc:  # noqa: BLE001 - a failing runner is reported; the rest goes on
        rep.error("offline runner", exc)

    scale_cases = [_graph_case(f"scale_rate_{fc / 1000:g}k", scen, veh, fc, False, s["scale_ticks"] / fc, limit)
                   for fc in s["rates"]]
    scale_cases += [_graph_case(f"scale_vehicles_{n}", scen, veh, 10000, False, s["scale_ticks"] / 10000.0,
                                limit, vehicles=n) for n in s["vehicles"]]
    progress(f"scaling runs: {len(scale_cases)} cases x {R} round(s)")
    scale = _child_results(rep, "scaling runs", scale_cases, R, limit)

    # ---- report -------------------------------------------------------------------------------
    print(f"{PROG}: {R} round(s), ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}, discovery range "
          f"{os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') or '(ROS_LOCALHOST_ONLY)'}, {os.cpu_count()} CPUs, "
          f"scenario {scenario.name}; figures are medians over the rounds, ratios the {ratio_rounds}")

    if foreign:
        print(f"WARNING: ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']} is also used by {len(foreign)} other node(s) "
              f"(e.g. {', '.join(foreign[:3])}); their traffic (/clock at least) and CPU load can disturb the "
              "figures: set ROS_DOMAIN_ID to a free domain")
    rep.section("1. bare middleware limit (stand-ins with empty callbacks; 10 current ticks per speed tick)")
    for label, text in (("bare_one_process", "one process"),
                        ("bare_with_recorder", "one process + recorder (real Recorder, MCAP zstd)")):
        r = main[label]
        tps = rep.set(f"{label}_ticks_per_s", median(r["ticks_per_s"]))
        rep.line(f"{text}: {fmt(tps)} ticks/s  ({runs_text(r['ticks_per_s'])}; {s['bare_ticks']} ticks each)")
        if label == "bare_with_recorder" and r["ticks_per_s"]:
            rep.count(label, r["published"], r["recorded"])
    tps = rep.set("bare_processes_ticks_per_s", median(proc["bare"]))
    rep.line(f"every stand-in its own process: {fmt(tps)} ticks/s  ({runs_text(proc['bare'])})")

    rep.section("2. full graph, lockstep, one process (launch.InProcessGraph, reference fidelity)")
    bare_of = {"graph_lockstep_recorder_on": "bare_with_recorder", "graph_lockstep_recorder_off": "bare_one_process"}
    for case in main_cases[1:]:
        if case["kind"] != "graph":
            continue
        label = case["label"]
        r = main[label]
        tps = rep.set(f"{label}_ticks_per_s", median(r["ticks_per_s"]))
        rtf = rep.set(f"{label}_rtf", median(r["rtf"]))
        text = (f"{case['current_rate'] / 1000:g} kHz / 1 kHz, recorder {'on' if case['record'] else 'off'}: "
                f"{fmt(tps)} ticks/s, RTF {fmt(rtf)}")
        if label in bare_of:
            q = rep.set(f"{label}_ratio_to_bare", paired_ratio(r["ticks_per_s"], main[bare_of[label]]["ticks_per_s"]))
            text += f", {fmt(q)} of {bare_of[label]}"
        rep.line(text + f"  ({runs_text(r['ticks_per_s'])}; {case['duration']:g} s sim each)")
        if case["record"] and r["ticks_per_s"]:
            rep.count(label, r["published"], r["recorded"])

    rep.section("3. full graph, lockstep, one process per node (launch.run_processes)")
    if s["process_method"] == "diff":
        rep.line(f"timing: the plant's 'run complete' wall time (from its start, once the graph is connected) "
                 f"of a {s['process_time']:g} s run minus that of a {s['short_time']:g} s run: process start-up, "
                 "loading of compiled code and first deliveries cancel out")
    else:
        rep.line(f"timing: the plant's 'run complete' wall time (from its start, once the graph is connected) "
                 f"of one {s['process_time']:g} s run; start-up is excluded, first-tick costs are not")
    for key in ("off", "on"):
        label = f"graph_processes_recorder_{key}"
        rtf = rep.set(f"{label}_rtf", median(proc[key]))
        tps = rep.set(f"{label}_ticks_per_s", rtf * GRAPH_RATE)
        q = rep.set(f"{label}_ratio_to_bare", paired_ratio([x * GRAPH_RATE for x in proc[key]], proc["bare"]))
        rep.line(f"10 kHz / 1 kHz, recorder {key}: {fmt(tps)} ticks/s, RTF {fmt(rtf)}, {fmt(q)} of "
                 f"bare_processes  (RTF {runs_text(proc[key])})")
    if proc["on"]:
        rep.count("graph_processes_recorder_on", proc_counts["published"], proc_counts["recorded"])
        for note in proc_counts["notes"]:
            rep.line(f"    {note}")

    rep.section("two-process split (plant in one process, driver + speed_pi + current_pi + commutation in another)")
    rtf = rep.set("two_process_split_rtf", median(proc["split"]))
    tps = rep.set("two_process_split_ticks_per_s", rtf * GRAPH_RATE)
    q = rep.set("two_process_split_ratio_to_bare", paired_ratio([x * GRAPH_RATE for x in proc["split"]],
                                                                proc["bare"]))
    rep.line(f"10 kHz / 1 kHz: {fmt(tps)} ticks/s, RTF {fmt(rtf)}, {fmt(q)} of bare_processes "
             f"(five stand-in processes)  (RTF {runs_text(proc['split'])}; timing as in section 3)")

    rep.section("4. offline runner (sim.run, no middleware)")
    duration = s["offline_time"] if s["offline_time"] is not None else scenario.duration
    for record, label in ((False, "offline_rtf"), (True, "offline_rtf_record_current")):
        vals = offline.get(record, [])
        v = rep.set(label, median(vals))
        rep.line(f"record_current={record}: RTF {fmt(v)}  ({runs_text(vals)}; {duration:g} s of {scenario.name})")

    rep.section("5. peak memory and recorder counts")
    rss = rep.set("peak_rss_mb", main["graph_lockstep_recorder_on"].get("vmhwm_mb") or float("nan"))
    rep.line(f"in-process graph (VmHWM of the process running sections 1-2): {fmt(rss)} MB")
    v = rep.set("peak_rss_processes_mb", proc_rss["processes"] or float("nan"))
    rep.line(f"one process per node (sum of the children's VmHWM, recorder on): {fmt(v)} MB")
    v = rep.set("peak_rss_two_process_split_mb", proc_rss["split"] or float("nan"))
    rep.line(f"two-process split (sum of both): {fmt(v)} MB")
    rep.set("recorder_published", rep.published)
    rep.set("recorder_recorded", rep.recorded)
    rep.set("recorder_dropped", rep.published - rep.recorded)
    rep.line(f"all recorded runs (published = ticks x topics per tick of the contract; recorded = written to "
             f"the bag): published {rep.published}, recorded {rep.recorded}, dropped {rep.published - rep.recorded}")

    rep.section(f"6. scaling (lockstep, one process, recorder off, {s['scale_ticks']} ticks per run)")
    for case in scale_cases:
        label = case["label"]
        r = scale[label]
        tps = rep.set(f"{label}_ticks_per_s", median(r["ticks_per_s"]))
        rtf = rep.set(f"{label}_rtf", median(r["rtf"]))
        if case["vehicles"] == 1 and label.startswith("scale_rate"):
            us = 1e6 / tps if tps > 0 else float("nan")
            rep.line(f"current loop {case['current_rate'] / 1000:g} kHz / speed loop 1 kHz: {fmt(tps)} ticks/s, "
                     f"{fmt(us)} us per tick, RTF {fmt(rtf)}")
        else:
            n = case["vehicles"]
            total = rep.set(f"{label}_total_ticks_per_s", tps * n)
            rep.line(f"{n} vehicle(s), 10 kHz / 1 kHz: {fmt(tps)} ticks/s per vehicle ({fmt(total)} in all), "
                     f"RTF {fmt(rtf)}")
    hwm = next((scale[c["label"]].get("vmhwm_mb") for c in scale_cases if scale[c["label"]].get("vmhwm_mb")), None)
    if hwm:
        rep.line(f"peak RSS of the scaling process ({max(s['vehicles'])} vehicles at most): {fmt(hwm)} MB")

    rep.section("targets (ratios measured in this run)")
    missed = 0
    for name, op, threshold, text in TARGETS:
        value = rep.figures.get(name, float("nan"))
        ok = (isinstance(value, (int, float)) and math.isfinite(value)
              and {">=": value >= threshold, "<": value < threshold, "==": value == threshold}[op])
        missed += not ok
        rep.line(f"{'PASS' if ok else 'MISS'}  {text}: {fmt(value)}")
    rep.set("targets_missed", missed)
    rep.set("bench_wall_s", time.monotonic() - t_begin)
    if rep.errors:
        rep.section("failed measurements")
        for e in rep.errors:
            rep.line(e.replace("\n", "\n    "))
    rep.section("figures")
    for name, value in rep.figures.items():
        print(f"{name}: {fmt(value)}")
    sys.stdout.flush()
    return 1 if rep.errors else 0


def write_params(args):
    """``--write-params FILE``: the params file of one vehicle's graph, for node-by-node starts."""
    from halfev_ros.tools.launch import node_parameters, write_params_file
    config, scenario = load_inputs(args.scenario, args.vehicle)
    ns = "/" + args.namespace.strip("/") if args.namespace.strip("/") else "/"
    params = node_parameters(config, scenario, "lockstep", args.duration or 0.0, record=args.record,
                             start_delay=PROCESS_START_DELAY)
    write_params_file(args.write_params, ns, params)
    print(f"{PROG}: wrote {args.write_params} for namespace {ns}")
    return 0


def _positive(kind):
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {kind.__name__}, got {text!r}") from None
        if not value > 0 or (kind is float and not math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
        return value
    return parse


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = []
    if "--ros-args" in argv:  # the controllers role takes node arguments like any ROS executable
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Figures and targets are explained in docs/performance.md.")
    ap.add_argument("--quick", action="store_true", help="short runs, 1 repeat, fewer scale points (< 1 min)")
    ap.add_argument("--repeats", type=_positive(int), default=None, help="runs per figure, median reported "
                    "(default 3, --quick 1)")
    ap.add_argument("--scenario", default="paper_2022", help="scenario of the graph and offline runs")
    ap.add_argument("--vehicle", default=None, help="vehicle name or YAML path (default: the scenario's)")
    ap.add_argument("--sim-time", type=_positive(float), default=None,
                    help="sim seconds per in-process graph run (default 2.0, --quick 0.2)")
    ap.add_argument("--process-time", type=_positive(float), default=None,
                    help="sim seconds of a multi-process run (default 1.5, --quick 0.4)")
    ap.add_argument("--process-method", choices=("single", "diff"), default=None,
                    help="multi-process timing: one run's plant wall time, or a long minus a short run "
                         "(default diff, --quick single)")
    ap.add_argument("--bare-ticks", type=_positive(int), default=None,
                    help="ticks per bare in-process run (default 30000, --quick 3000; half of it per process)")
    ap.add_argument("--offline-time", type=_positive(float), default=None,
                    help="sim seconds per offline run (default: the whole scenario, --quick 5)")
    ap.add_argument("--rates", type=_positive(float), nargs="+", default=None, metavar="HZ",
                    help="current-loop rates of the scaling section (default 2000 5000 10000 20000)")
    ap.add_argument("--vehicles", type=_positive(int), nargs="+", default=None, metavar="N",
                    help="vehicle counts of the scaling section (default 1 2 4)")
    ap.add_argument("--scale-ticks", type=_positive(int), default=None,
                    help="ticks per scaling run (default 10000, --quick 2000)")
    ap.add_argument("--wall-limit", type=_positive(float), default=300.0,
                    help="give up on one run after this many wall seconds")
    ap.add_argument("--write-params", metavar="FILE", default=None,
                    help="write the params file of one vehicle's graph (for ros2 run style starts) and exit")
    ap.add_argument("--namespace", default="/car1", help="with --write-params: the vehicle namespace")
    ap.add_argument("--duration", type=_positive(float), default=None,
                    help="with --write-params: sim seconds (default: the scenario's)")
    ap.add_argument("--record", action="store_true",
                    help="with --write-params: the plant waits for a recorder on every topic")
    ap.add_argument("--role", choices=("inproc", "standin", "controllers"),
                    help="run one part of the benchmark; 'controllers' runs driver, speed_pi, current_pi and "
                         "commutation in one process, node arguments after --ros-args (the others are internal)")
    # internal: arguments of the benchmark's child processes
    ap.add_argument("--spec", help=argparse.SUPPRESS)
    ap.add_argument("--node", choices=STANDINS, help=argparse.SUPPRESS)
    ap.add_argument("--ticks", type=int, default=1000, help=argparse.SUPPRESS)
    ap.add_argument("--warmup", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--ratio", type=int, default=10, help=argparse.SUPPRESS)
    ap.add_argument("--settle", type=float, default=0.0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if ros_args and args.role != "controllers":
        ap.error("--ros-args is only taken by the controllers role")
    try:
        prepare_environment()
    except ValueError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    if args.role == "inproc":
        return role_inproc(args)
    if args.role == "standin":
        return role_standin(args)
    if args.role == "controllers":
        return role_controllers(args, ros_args)
    from halfev_ros.config.params import ConfigError
    try:
        if args.write_params:
            return write_params(args)
        return bench(args)
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\n{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
