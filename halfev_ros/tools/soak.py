"""``halfev-soak``: a long paced run, one process per node, with the recorder; a benchmark.

    halfev-soak [--duration 600] [--rate 0.1] [--scenario paper_2022] [--vehicle NAME]
                [--out DIR] [--sample 30] [--keep]

Starts the graph the way ``halfev-launch --processes --mode paced --record``
does, for ``--duration`` seconds of wall time (``rate * duration`` seconds of
sim time; the scenario's last segment is held when the run is longer than the
scenario), and reports:

* the resident memory (VmRSS) of every node process at the start and at the
  end, and its growth;
* the plant's round-trip latency (``hall`` published -> ``gates`` answering
  it arrives, from the plant's ``diagnostics``) over time: mean, p99 and max
  per sample period, plus overrun and fail-safe tick counts;
* whether the bag reads back complete: every tick topic holds exactly one
  message per tick of its loop.

Exit status: 0 when the run completed and the bag is complete, 1 otherwise,
2 for bad input. The soak's own monitor joins the ROS graph only to read
``diagnostics``; DDS stays on loopback unless the user chose a discovery range.
"""

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from halfev_ros.rosenv import apply_safe_defaults


def rss_kib(pid):
    """Resident set size of process ``pid`` [KiB], or None when it has exited."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


class _DiagnosticsMonitor:
    """A small rclpy node that keeps the latest ``diagnostics`` of the plant."""

    def __init__(self, namespace):
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor
        from std_msgs.msg import String
        from halfev_ros.nodes.common import LATCHED_QOS
        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node("soak_monitor", namespace=namespace, context=self.context)
        self.latest = {}
        self.node.create_subscription(String, "diagnostics", self._on_diag, LATCHED_QOS)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_diag(self, msg):
        try:
            data = json.loads(msg.data)
        except ValueError:
            return
        self.latest[data.get("node", "?")] = data

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.1, max(end - time.monotonic(), 0.001)))

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def bag_completeness(path, namespace, n_ticks, ratio):
    """Read every message of the bag back; returns ({tick topic: (in the bag, expected)}, all match)."""
    from halfev_ros.io import bag
    from halfev_ros import contract
    ns = namespace.rstrip("/")
    names = {}
    for t in contract.TOPICS:
        name = t.name if t.name.startswith("/") else f"{ns}/{t.name}"
        names[name] = n_ticks if contract.TICK_LOOP[t.name] == "current" else n_ticks // ratio
    got = dict.fromkeys(names, 0)
    for topic, _, _, _ in bag.read_raw(path, topics=list(names)):
        got[topic] += 1
    counts = {name: (got[name], expected) for name, expected in names.items()}
    return counts, all(g == e for g, e in counts.values())


def main(argv=None):
    ap = argparse.ArgumentParser(prog="halfev-soak", description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=600.0, help="wall time of the run [s]")
    ap.add_argument("--rate", type=float, default=0.1, help="sim seconds per wall second (paced)")
    ap.add_argument("--scenario", default="paper_2022")
    ap.add_argument("--vehicle", default=None)
    ap.add_argument("--out", default=None, help="bag directory (default: a temporary one, removed)")
    ap.add_argument("--sample", type=float, default=30.0, help="report period [s]")
    ap.add_argument("--keep", action="store_true", help="keep the temporary bag")
    args = ap.parse_args(argv)
    apply_safe_defaults()
    # a private DDS domain unless the user chose one: another graph on this host in the same
    # domain would mix its messages into this run's topics
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    from halfev_ros.tools import launch
    from halfev_ros.config.params import ConfigError, load_config, loop_ratio
    from halfev_ros.config.scenario import Scenario
    try:
        for key in ("duration", "rate", "sample"):
            v = getattr(args, key)
            if not (v > 0 and math.isfinite(v)):
                raise ConfigError(f"--{key} must be a positive number, got {v}")
        scenario = Scenario.load(args.scenario)
        config = load_config(args.vehicle or scenario.vehicle)
        if args.out and os.path.exists(args.out) and os.listdir(args.out):
            raise ConfigError(f"--out {args.out!r}: exists and is not empty; choose a new directory")
    except ConfigError as exc:
        print(f"halfev-soak: {exc}", file=sys.stderr)
        return 2
    ratio = loop_ratio(config["plant"])
    speed_dt = ratio / config["plant"]["current_loop_rate"]
    n_speed = int(round(args.rate * args.duration / speed_dt))
    sim_s = n_speed * speed_dt
    n_ticks = n_speed * ratio
    tmp = tempfile.mkdtemp(prefix="halfev_soak_")
    out = args.out or os.path.join(tmp, "bag")
    ns = "/"
    params = launch.node_parameters(config, scenario, mode="paced", duration=sim_s, rate=args.rate,
                                    record=True, start_delay=1.0)
    params["plant"]["start_timeout"] = 60.0
    rec = launch.recorder_parameters(config, scenario, out)
    from halfev_ros import contract
    rec["topics"] = [t.name for t in contract.TOPICS] + ["diagnostics", "faults"]
    rec["rescan_period"] = 0.2
    procs = []
    code = 1
    monitor = None
    try:
        f = os.path.join(tmp, "recorder.yaml")
        launch._write_params(f, ns, {"recorder": rec})
        procs.append(("recorder", subprocess.Popen(launch.executable("recorder") + ["--ros-args", "--params-file", f])))
        f = os.path.join(tmp, "vehicle.yaml")
        launch._write_params(f, ns, params)
        for node in launch.GRAPH_NODES[::-1]:
            procs.append((node, subprocess.Popen(launch.executable(node) + ["--ros-args", "--params-file", f])))
        monitor = _DiagnosticsMonitor(ns)
        print(f"halfev-soak: {args.duration:g} s wall at rate {args.rate:g} = {sim_s:g} s sim "
              f"({n_ticks} current-loop ticks), scenario {scenario.name}, ROS_DOMAIN_ID "
              f"{os.environ['ROS_DOMAIN_ID']}, bag {out}", flush=True)
        plant = dict(procs)["plant"]
        # the start figures: once the plant runs (connected, compiled, first diagnostics out)
        wait_end = time.monotonic() + 120.0
        while plant.poll() is None and time.monotonic() < wait_end and \
                monitor.latest.get("/plant", {}).get("tick", 0) == 0:
            monitor.spin(0.5)
        start_rss = {name: rss_kib(p.pid) for name, p in procs}
        last_rss = dict(start_rss)
        t0 = time.monotonic()
        print(f"{'wall s':>7} {'sim s':>8} {'lat mean':>9} {'p99':>7} {'max':>7} {'overrun':>8} "
              f"{'failsafe':>8}  RSS MiB " + " ".join(n for n, _ in procs), flush=True)
        deadline = t0 + args.duration + 120.0
        while plant.poll() is None and time.monotonic() < deadline:
            monitor.spin(args.sample)
            dead = [(n, p.returncode) for n, p in procs if n != "plant" and p.poll() is not None]
            if dead:
                print(f"halfev-soak: node(s) died: {dead}", file=sys.stderr)
                break
            for n, p in procs:
                r = rss_kib(p.pid)
                if r is not None:
                    last_rss[n] = r
            d = monitor.latest.get("/plant", {})
            lat = d.get("latency_ms", {})
            sim_t = d.get("tick", 0) / config["plant"]["current_loop_rate"]
            print(f"{time.monotonic() - t0:7.0f} {sim_t:8.2f} {lat.get('mean', float('nan')):9.3f} "
                  f"{lat.get('p99', float('nan')):7.2f} {lat.get('max', float('nan')):7.2f} "
                  f"{d.get('overrun_ticks', 0):8d} {d.get('failsafe_ticks', 0):8d}  "
                  + " ".join(f"{last_rss[n] / 1024:.1f}" for n, _ in procs), flush=True)
        plant_ok = plant.poll() == 0
        final = monitor.latest.get("/plant", {})
    except KeyboardInterrupt:
        print("halfev-soak: interrupted", file=sys.stderr)
        plant_ok, final = False, {}
    finally:
        if monitor is not None:
            monitor.close()
        for _, p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for _, p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    try:
        print("RSS (KiB) start -> end:")
        for n, _ in procs:
            s, e = start_rss.get(n), last_rss.get(n)
            if s is not None and e is not None:
                print(f"  {n:<12} {s:8d} -> {e:8d}  ({e - s:+d} KiB)")
        lat = final.get("latency_ms", {})
        print(f"plant: run max latency {lat.get('run_max', float('nan')):.2f} ms over {lat.get('run_n', 0)} "
              f"samples, {final.get('overrun_ticks', '?')} overrun ticks, {final.get('failsafe_ticks', '?')} "
              "fail-safe ticks")
        counts, complete = bag_completeness(out, ns, n_ticks, ratio)
        for name, (got, expected) in counts.items():
            print(f"  {name:<16} {got:9d} / {expected:9d}{'' if got == expected else '  INCOMPLETE'}")
        print(f"bag {'complete' if complete else 'INCOMPLETE'}; plant {'completed' if plant_ok else 'did not complete'}")
        code = 0 if complete and plant_ok else 1
    except Exception as exc:  # noqa: BLE001 - an unreadable bag is a soak failure, reported as such
        print(f"halfev-soak: cannot read the bag back: {exc}", file=sys.stderr)
        code = 1
    finally:
        if not args.out and not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
