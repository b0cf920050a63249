"""``halfev-launch``: start the whole node graph, in one process or one process per node.

    halfev-launch --scenario paper_2022 [--vehicle half_ev] [--mode lockstep|paced]
                  [--rate X] [--processes] [--namespace car1 ...] [--duration S]
                  [--params FILE] [--record DIR]

Default: every node in one process on one EventsExecutor (fastest).
``--processes``: each node its own process started the way ``ros2 run``
starts it (``<prefix>/lib/halfev_ros/<node> --ros-args ...``), so the graph can
spread over cores or hosts. Several ``--namespace`` values run several
vehicles side by side; each has its own topics, the first one's plant
publishes ``/clock``. Unless the user chose a discovery range,
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` keeps DDS on this machine.

Exit status: 0 when every plant completed its run, 1 when a node failed or
died (the message names it), 2 for bad input.
"""

import argparse
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import yaml

from halfev_ros.rosenv import apply_safe_defaults
from halfev_ros.config.params import ConfigError, load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.sim.runner import initial_conditions
from halfev_ros.config.params import parse_set

GRAPH_NODES = ("plant", "driver", "speed_pi", "current_pi", "commutation")


def node_parameters(config, scenario, mode="lockstep", duration=0.0, rate=1.0, record=False,
                    publish_clock=True, start_delay=0.0, command_timeout=10.0, reference_bag="",
                    reference_topic=""):
    """{node: {param: value}} for one vehicle of the graph.

    ``reference_bag``: the driver replays that bag's recorded ``speed_ref``
    (``reference_topic``, default the namespace's own) instead of the scenario's.
    """
    _, i0, u0 = initial_conditions(config["plant"], scenario)
    scen_path = os.path.abspath(scenario.source) if os.path.isfile(scenario.source) else scenario.name
    out = {node: dict(config[node]) for node in GRAPH_NODES}
    out["plant"].update(mode=mode, scenario=scen_path, duration=float(duration or 0.0), rate=float(rate),
                        extra_subscribers=1 if record else 0, publish_clock=bool(publish_clock),
                        start_delay=float(start_delay), command_timeout=float(command_timeout))
    extra = 1 if record else 0
    out["driver"].update(scenario=scen_path, reference_bag=reference_bag, reference_topic=reference_topic,
                         extra_subscribers=extra)
    out["speed_pi"].update(mode=mode, initial_integral=float(i0), extra_subscribers=extra)
    out["current_pi"].update(mode=mode, initial_integral=float(u0), extra_subscribers=extra)
    out["commutation"].update(mode=mode, extra_subscribers=extra)
    # drop keys a node does not declare (the shared ones are declared by all)
    return out


def recorder_parameters(config, scenario, output, compression="zstd"):
    plant = config["plant"]
    return {
        "output": output,
        "compression": compression,
        "current_loop_rate": float(plant["current_loop_rate"]),
        "speed_loop_rate": float(plant["speed_loop_rate"]),
        "scenario_name": scenario.name,
        "scenario_text": scenario.text,
        "custom_data": ["halfev.params_yaml=" + yaml.safe_dump(config.params_file_dict(), sort_keys=False),
                        "halfev.source=halfev-launch"],
    }


def _overrides(values):
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in values.items()]


class InProcessGraph:
    """All nodes of all vehicles in one rclpy context and one EventsExecutor."""

    def __init__(self, vehicles, record_params=None, context=None):
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor
        from halfev_ros.nodes.commutation import CommutationNode
        from halfev_ros.nodes.current_pi import CurrentPINode
        from halfev_ros.nodes.driver import DriverNode
        from halfev_ros.nodes.plant import PlantNode
        from halfev_ros.nodes.speed_pi import SpeedPINode
        classes = {"plant": PlantNode, "driver": DriverNode, "speed_pi": SpeedPINode,
                   "current_pi": CurrentPINode, "commutation": CommutationNode}
        self.rclpy = rclpy
        self.own_context = context is None
        self.stop_requested = False
        if context is None:
            from rclpy.signals import SignalHandlerOptions
            context = Context()
            # the launcher handles SIGINT/SIGTERM itself (see main): a signal only sets a flag,
            # so no callback (e.g. the recorder's bag write) is interrupted half-way
            rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
        self.context = context
        self.executor = EventsExecutor(context=context)
        from rclpy.task import Future
        self.wake = Future()
        self.nodes = []
        self.plants = []
        self.recorders = []
        try:
            for ns, params in vehicles:
                for name in GRAPH_NODES:
                    node = classes[name](namespace=ns, context=context,
                                         parameter_overrides=_overrides(params[name]))
                    self.nodes.append(node)
                    node.done.add_done_callback(self._node_done)
                    if name == "plant":
                        self.plants.append(node)
                    self.executor.add_node(node)
            for ns, rp in (record_params or ()):
                from halfev_ros.nodes.recorder import Recorder
                rec = Recorder(namespace=ns, context=context, parameter_overrides=_overrides(rp))
                self.recorders.append(rec)
                self.executor.add_node(rec)
        except Exception:
            self.shutdown()
            raise

    def failed(self):
        return [n for n in self.nodes if n.exit_code]

    def _node_done(self, _future):
        if (all(p.finished for p in self.plants) or self.failed()) and not self.wake.done():
            self.wake.set_result("done")

    def request_stop(self):
        """Stop the run soon (safe from a signal handler: only sets a flag and wakes the spin)."""
        self.stop_requested = True
        for plant in self.plants:
            plant.stop(0)  # no further tick: the event stream ends and the spin returns
        if not self.wake.done():
            self.wake.set_result("stop")

    def spin(self, progress=None, wall_limit=None, poll=0.5):
        """Run until every plant finished, a node failed or a stop was requested.

        Returns the failed nodes. The EventsExecutor only returns from a spin when
        its future completes (under a steady stream of events the timeout is not
        reached), so every reason to stop completes ``self.wake``: any node's
        ``done``, a signal (:meth:`request_stop`) or the monitor timer below, which
        also prints the progress line and enforces ``wall_limit``.
        """
        import rclpy
        from rclpy.clock import Clock, ClockType
        t0 = time.monotonic()
        timeout = []

        def check():
            if all(p.finished for p in self.plants) or self.failed() or self.stop_requested:
                if not self.wake.done():
                    self.wake.set_result("done")
                return
            now = time.monotonic()
            if progress is not None:
                progress(self.plants, now - t0)
            if wall_limit is not None and now - t0 > wall_limit:
                timeout.append(now - t0)
                self.request_stop()

        monitor = rclpy.create_node("halfev_launch_monitor", context=self.context,
                                    start_parameter_services=False)
        monitor.create_timer(poll, check, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.executor.add_node(monitor)
        try:
            while self.context.ok() and not self.wake.done():
                self.executor.spin_until_future_complete(self.wake, timeout_sec=poll)
                check()
        finally:
            self.executor.remove_node(monitor)
            monitor.destroy_node()
        if timeout:
            raise TimeoutError(f"graph did not finish within {wall_limit} s of wall time")
        self.drain()
        return self.failed()

    def drain(self, quiet=0.1, limit=5.0):
        """Keep spinning until the recorders have taken every message in flight."""
        if not self.recorders:
            return
        from rclpy.task import Future
        t_end = time.monotonic() + limit
        last = None
        while time.monotonic() < t_end and self.context.ok():
            self.executor.spin_until_future_complete(Future(), timeout_sec=quiet)
            counts = [sum(s["received"] for s in r.stats().values()) for r in self.recorders]
            if counts == last:
                return
            last = counts

    def shutdown(self):
        for rec in self.recorders:
            rec.close()
        for node in getattr(self, "nodes", []) + getattr(self, "recorders", []):
            try:
                if self.executor is not None:
                    self.executor.remove_node(node)
            except Exception:  # noqa: BLE001 - already removed
                pass
            node.destroy_node()
        self.nodes = []
        self.recorders = []
        if getattr(self, "executor", None) is not None:
            self.executor.shutdown(timeout_sec=1.0)
            self.executor = None
        if self.own_context:
            self.rclpy.try_shutdown(context=self.context)


def _progress_line(plants, wall):
    parts = []
    for p in plants:
        ns = p.get_namespace()
        t = p.plant.time
        v = p.plant.y[5] * 3.6
        vref = p.scenario.speed_ref(t) * 3.6
        parts.append(f"{ns if ns != '/' else ''} t {t:7.3f} s  v {v:6.2f} km/h (ref {vref:6.2f})")
    rtf = plants[0].plant.time / wall if wall > 0 else 0.0
    sys.stderr.write("\r" + " | ".join(parts) + f"  RTF {rtf:5.3f}x ")
    sys.stderr.flush()


def executable(node):
    """How ``ros2 run halfev_ros <node>`` would start ``node``: the ament index prefix's lib/ entry."""
    try:
        from ament_index_python.packages import get_package_prefix
        path = os.path.join(get_package_prefix("halfev_ros"), "lib", "halfev_ros", node)
        if os.access(path, os.X_OK):
            return [path]
    except Exception:  # noqa: BLE001 - not installed: run from the source tree
        pass
    return [sys.executable, "-m", f"halfev_ros.nodes.{node}"]


def write_params_file(path, ns, params):
    """Params file (``--params-file``) with the node sections of one vehicle under ``ns``."""
    data = {}
    for node, vals in params.items():
        fq = f"{ns.rstrip('/')}/{node}" if ns not in ("", "/") else f"/{node}"
        data[fq] = {"ros__parameters": vals}
    with open(path, "w", encoding="utf-8") as fh:
        yaml.safe_dump(data, fh, sort_keys=False)


def run_processes(vehicles, record_params, tty, wall_limit=None):
    """One process per node. Returns (exit status, message)."""
    tmp = tempfile.mkdtemp(prefix="halfev_launch_")
    procs = []   # (label, Popen)
    try:
        for i, (ns, rp) in enumerate(record_params or ()):
            f = os.path.join(tmp, f"recorder_{i}.yaml")
            write_params_file(f, ns, {"recorder": rp})
            procs.append((f"{ns.rstrip('/')}/recorder", subprocess.Popen(
                executable("recorder") + ["--ros-args", "-r", f"__ns:={ns}", "--params-file", f])))
        for i, (ns, params) in enumerate(vehicles):
            f = os.path.join(tmp, f"vehicle_{i}.yaml")
            write_params_file(f, ns, params)
            for node in GRAPH_NODES[::-1]:  # plant last: its subscribers are up first
                procs.append((f"{ns.rstrip('/')}/{node}", subprocess.Popen(
                    executable(node) + ["--ros-args", "-r", f"__ns:={ns}", "--params-file", f])))
        plants = [(label, p) for label, p in procs if label.endswith("/plant")]
        t0 = time.monotonic()
        while True:
            time.sleep(0.2)
            dead = [(label, p.returncode) for label, p in procs
                    if p.poll() is not None and not label.endswith("/plant")]
            if dead:
                return 1, "node(s) died: " + ", ".join(f"{l} (exit {c})" for l, c in dead)
            bad = [(label, p.returncode) for label, p in plants if p.poll() not in (None, 0)]
            if bad:
                return 1, "plant failed: " + ", ".join(f"{l} (exit {c})" for l, c in bad)
            if all(p.poll() == 0 for _, p in plants):
                if record_params:
                    time.sleep(1.0)  # let the recorders take the last messages in flight
                return 0, "run complete"
            if wall_limit is not None and time.monotonic() - t0 > wall_limit:
                return 1, f"no completion within {wall_limit} s of wall time"
            if tty:
                sys.stderr.write(f"\rrunning {time.monotonic() - t0:6.1f} s wall ")
                sys.stderr.flush()
    except KeyboardInterrupt:
        return 130, "interrupted"
    finally:
        for label, p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for label, p in procs:
            try:
                p.wait(timeout=max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        shutil.rmtree(tmp, ignore_errors=True)


def inputs_from_bag(path, overrides, extra_files):
    """(config, scenario) recorded in a bag: the scenario file and the merged parameters
    stored in its metadata, then ``extra_files`` and ``overrides`` on top (e.g. other gains)."""
    from halfev_ros.io import bag
    from halfev_ros.config.params import ConfigError as _CE
    try:
        custom = bag.custom_data(path)
    except Exception as exc:  # noqa: BLE001 - not a bag / unreadable
        raise _CE(f"--inputs-from {path!r}: not a readable bag ({exc})") from None
    text = custom.get(bag.SCENARIO_TEXT_KEY, "")
    params = custom.get("halfev.params_yaml", "")
    if not text or not params:
        raise _CE(f"--inputs-from {path!r}: the bag holds no scenario or parameters in its metadata "
                  "(record it with halfev-launch --record or halfev-sim)")
    scenario = Scenario(yaml.safe_load(text), f"{path} (recorded scenario)", text)
    tmp = tempfile.NamedTemporaryFile("w", suffix=".yaml", prefix="halfev_params_", delete=False)
    try:
        tmp.write(params)
        tmp.close()
        config = load_config(tmp.name, overrides, extra_files)
    finally:
        os.unlink(tmp.name)
    return config, scenario


def build_vehicles(args, config, scenario):
    names = args.namespace or [""]
    if args.vehicles:
        names = [f"car{i + 1}" for i in range(args.vehicles)]
    vehicles = []
    for i, name in enumerate(names):
        ns = "/" + name.strip("/") if name.strip("/") else "/"
        ref_bag = os.path.abspath(args.inputs_from) if args.inputs_from else ""
        vehicles.append((ns, node_parameters(config, scenario, args.mode, args.duration or 0.0, args.rate,
                                             bool(args.record), publish_clock=(i == 0),
                                             start_delay=1.0 if args.processes else 0.0,
                                             reference_bag=ref_bag)))
    return vehicles


def record_plan(args, config, scenario, vehicles):
    if not args.record:
        return []
    plans = []
    for ns, _ in vehicles:
        sub = ns.strip("/")
        out = args.record if len(vehicles) == 1 else os.path.join(args.record, sub)
        if len(vehicles) > 1:
            os.makedirs(args.record, exist_ok=True)
        if os.path.exists(out) and os.listdir(out):
            raise ConfigError(f"--record {out!r}: exists and is not empty; choose a new directory")
        plans.append((ns, recorder_parameters(config, scenario, out, args.compression)))
    return plans


def main(argv=None):
    ap = argparse.ArgumentParser(prog="halfev-launch", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper_2022")
    ap.add_argument("--vehicle", default=None, help="vehicle name in config/ or a YAML path (default: the scenario's)")
    ap.add_argument("--mode", choices=("lockstep", "paced"), default="lockstep")
    ap.add_argument("--rate", type=float, default=1.0, help="paced mode: sim seconds per wall second")
    ap.add_argument("--processes", action="store_true", help="each node in its own process")
    ap.add_argument("--namespace", action="append", help="vehicle namespace (repeat for several vehicles)")
    ap.add_argument("--vehicles", type=int, default=0, help="N vehicles in namespaces car1..carN")
    ap.add_argument("--duration", type=float, default=None, help="sim time [s] (default: the scenario's)")
    ap.add_argument("--params", action="append", help="extra params file(s) in params-file shape")
    ap.add_argument("--set", action="append", metavar="NODE.KEY=VALUE", help="override one parameter")
    ap.add_argument("--record", default=None, metavar="DIR", help="record an MCAP bag into DIR")
    ap.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    ap.add_argument("--wall-limit", type=float, default=None, help="give up after this many wall seconds")
    ap.add_argument("--inputs-from", default=None, metavar="BAG",
                    help="re-run a recorded drive: the scenario and parameters stored in BAG, the driver "
                         "replaying its recorded speed_ref (combine with --set to try other gains)")
    args = ap.parse_args(argv)
    apply_safe_defaults()
    try:
        if not args.rate > 0 or not math.isfinite(args.rate):
            raise ConfigError(f"--rate must be a positive number, got {args.rate}")
        if args.duration is not None and not args.duration > 0:
            raise ConfigError(f"--duration must be > 0 s, got {args.duration}")
        if args.vehicles < 0:
            raise ConfigError(f"--vehicles must be >= 0, got {args.vehicles}")
        if args.inputs_from:
            config, scenario = inputs_from_bag(args.inputs_from, parse_set(args.set), args.params or ())
        else:
            scenario = Scenario.load(args.scenario)
            config = load_config(args.vehicle or scenario.vehicle, parse_set(args.set), args.params or ())
        vehicles = build_vehicles(args, config, scenario)
        recs = record_plan(args, config, scenario, vehicles)
    except ConfigError as exc:
        print(f"halfev-launch: {exc}", file=sys.stderr)
        return 2
    tty = sys.stderr.isatty()
    if args.processes:
        code, message = run_processes(vehicles, recs, tty, args.wall_limit)
        if tty:
            sys.stderr.write("\n")
        print(f"halfev-launch: {message}", file=sys.stderr if code else sys.stdout)
        return code
    graph = None
    previous = {}

    def request_stop(signum, frame):
        if graph is None:
            raise KeyboardInterrupt
        graph.request_stop()

    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, request_stop)
    try:
        graph = InProcessGraph(vehicles, recs)
        failed = graph.spin(_progress_line if tty else None, args.wall_limit)
        if tty:
            sys.stderr.write("\n")
        if graph.stop_requested:
            print("halfev-launch: interrupted, shutting down (the log is closed)", file=sys.stderr)
            return 130
        if failed:
            for node in failed:
                print(f"halfev-launch: node {node.get_fully_qualified_name()} failed: {node.failure}",
                      file=sys.stderr)
            return 1
        for p in graph.plants:
            print(f"halfev-launch: {p.get_namespace()} plant completed {p.plant.time:.3f} s of sim time")
        return 0
    except KeyboardInterrupt:
        print("\nhalfev-launch: interrupted, shutting down", file=sys.stderr)
        return 130
    except ConfigError as exc:
        print(f"halfev-launch: {exc}", file=sys.stderr)
        return 2
    except TimeoutError as exc:
        print(f"halfev-launch: {exc}", file=sys.stderr)
        return 1
    finally:
        if graph is not None:
            graph.shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
