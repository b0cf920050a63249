# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""What every part of ``halfev-bench`` shares: names, the environment, process and log helpers."""

import contextlib
import os
import re
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, MutableMapping
from typing import TYPE_CHECKING, Any

import halfev_ros
from halfev_ros import contract
from halfev_ros.errors import UserError
from halfev_ros.rosenv import apply_safe_defaults

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.executors import Executor
    from rclpy.task import Future

    from halfev_ros.config.params import Config
    from halfev_ros.config.scenario import Scenario

PROG = "halfev-bench"
# Loop rates [Hz] of the multi-process runs; GRAPH_RATE also stamps the bare pattern's recorder.
GRAPH_RATE = 10000.0
SPEED_RATE = 1000.0
# Current-loop ticks per speed-loop tick of the bare stand-ins and the multi-process runs.
BARE_RATIO = 10
# Environment variable carrying the namespace prefix of one benchmark run to its children.
NS_ENV = "HALFEV_BENCH_NAMESPACE"
RESULT_TAG = "BENCH-RESULT "
STANDINS = ("plant", "driver", "speed_pi", "current_pi", "commutation")
CURRENT_TOPICS = tuple(t.name for t in contract.TOPICS if contract.TICK_LOOP[t.name] == "current")
SPEED_TOPICS = tuple(t.name for t in contract.TOPICS if contract.TICK_LOOP[t.name] == "speed")
# The plant's end-of-run log line (nodes/plant.py): sim seconds, wall seconds, real-time factor.
RUN_COMPLETE = re.compile(r"run complete: ([0-9.]+) s of sim time in ([0-9.]+) s wall "
                          r"\(real-time factor ([0-9.]+|inf)\)")
# A default ROS_DOMAIN_ID is one of this many, picked from the process id; DDS allows 0..232.
DOMAIN_IDS = 100
MAX_DOMAIN_ID = 232
# Executor spin slice [s]: the EventsExecutor must not spin unbounded.
SPIN_SLICE = 0.1
KIB_PER_MB = 1024.0
# Lines of a failed process's log quoted in an error.
LOG_TAIL = 5
# Exit status of a benchmark stopped by Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130

# The run sizes of measure.settings; a case of graphcases (JSON to a child) and its result.
Settings = dict[str, Any]
Case = dict[str, Any]
Result = dict[str, Any]


class BenchError(UserError, RuntimeError):
    """A measurement could not be taken; the message says which and why."""


def prepare_environment(env: MutableMapping[str, str] = os.environ) -> MutableMapping[str, str]:
    """DDS-safe defaults, a private ROS_HOME, a domain id and an importable package for
    children."""
    apply_safe_defaults(env)
    env.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % DOMAIN_IDS))
    env.setdefault(NS_ENV, f"/halfev_bench_{os.getpid()}")
    domain = env["ROS_DOMAIN_ID"]
    if not domain.isdigit() or int(domain) > MAX_DOMAIN_ID:
        raise ValueError(f"ROS_DOMAIN_ID must be an integer 0..{MAX_DOMAIN_ID}, got {domain!r}")
    # Children run ``python -m halfev_ros...``: make this copy of the package importable for them
    # even when it is used from a source tree through a relative PYTHONPATH.
    root = os.path.dirname(os.path.dirname(os.path.abspath(halfev_ros.__file__)))
    parts = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    if not any(os.path.realpath(p) == os.path.realpath(root) for p in parts):
        env["PYTHONPATH"] = os.pathsep.join([root] + parts)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def bench_ns(name: str) -> str:
    """Namespace of the benchmark's graphs: under a prefix of this benchmark run (set once by the
    parent, inherited by its children), so that other graphs in the same domain cannot mix in."""
    prefix = os.environ.setdefault(NS_ENV, f"/halfev_bench_{os.getpid()}")
    return f"{prefix}/{name}"


def foreign_nodes(context: "Context", wait: float = 1.0) -> list[str]:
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
        return sorted(f"{ns.rstrip('/')}/{name}"
                      for name, ns in probe.get_node_names_and_namespaces()
                      if not ns.startswith(prefix))
    finally:
        executor.remove_node(probe)
        probe.destroy_node()


def vm_hwm_mb(pid: int | str = "self") -> float | None:
    """Peak resident set size (VmHWM) of a process in MB, or None when it is gone."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / KIB_PER_MB
    except OSError:
        return None
    return None


def descendants(root: int) -> list[int]:
    """Process ids of every descendant of ``root`` (from /proc)."""
    children: dict[int, list[int]] = {}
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
    """Samples the VmHWM of every descendant process while a run goes on; ``total_mb`` sums
    the peaks."""

    def __init__(self, period: float = 0.2) -> None:
        self.period = period
        self.peaks: dict[int, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="rss_sampler", daemon=True)

    def _loop(self) -> None:
        me = os.getpid()
        while not self._stop.is_set():
            for pid in descendants(me):
                mb = vm_hwm_mb(pid)
                if mb is not None:
                    self.peaks[pid] = max(mb, self.peaks.get(pid, 0.0))
            self._stop.wait(self.period)

    def __enter__(self) -> "RssSampler":
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    @property
    def total_mb(self) -> float:
        """The sum of the peaks [MB] of every process sampled."""
        return sum(self.peaks.values())


@contextlib.contextmanager
def captured_output(path: str) -> Iterator[None]:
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


def tail(path: str, lines: int = 12) -> str:
    """The last ``lines`` lines of the text file ``path`` ("" when it cannot be read)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return "".join(fh.readlines()[-lines:]).rstrip()
    except OSError:
        return ""


def parse_run_complete(text: str, where: str) -> tuple[float, float]:
    """(sim s, wall s) of the plant's "run complete" log line; wall from the real-time factor
    (three significant digits more than the rounded wall figure)."""
    found = RUN_COMPLETE.findall(text)
    if not found:
        raise BenchError(f"{where}: no 'run complete' line from the plant in its log output")
    sim_text, wall_text, rtf = found[-1]
    sim, wall = float(sim_text), float(wall_text)
    if rtf != "inf" and float(rtf) > 0:
        wall = sim / float(rtf)
    return sim, wall


def expected_messages(n_ticks: int, ratio: int, publish_clock: bool = True,
                      final_row: bool = False) -> int:
    """Messages the graph publishes in ``n_ticks`` current-loop ticks, per the contract's loops;
    ``final_row``: a completed run's plant publishes its end-of-run plant_state row too."""
    n_speed = n_ticks // ratio
    speed = [t for t in SPEED_TOPICS if publish_clock or t != "/clock"]
    return n_ticks * len(CURRENT_TOPICS) + n_speed * len(speed) + (1 if final_row else 0)


def rate_overrides(current_rate: float, speed_rate: float) -> dict[str, dict[str, float]]:
    """Overrides setting both loop rates for every node (each node reads its own keys)."""
    from halfev_ros.config.params import NODE_SPECS
    return {node: {"current_loop_rate": float(current_rate), "speed_loop_rate": float(speed_rate)}
            for node in NODE_SPECS}


def load_inputs(scenario_name: str, vehicle: str | None, current_rate: float = GRAPH_RATE,
                speed_rate: float = SPEED_RATE) -> tuple["Config", "Scenario"]:
    """The config (both loop rates set) and the scenario of a benchmark run."""
    from halfev_ros.config.params import load_config
    from halfev_ros.config.scenario import Scenario
    scenario = Scenario.load(scenario_name)
    config = load_config(vehicle or scenario.vehicle, rate_overrides(current_rate, speed_rate))
    return config, scenario


def bench_command(*args: object) -> list[str]:
    """The command line of a benchmark child: ``python -m halfev_ros.tools.bench ARGS``."""
    return [sys.executable, "-m", "halfev_ros.tools.bench"] + [str(a) for a in args]


def spin_until_done(executor: "Executor", futures: Iterable["Future"], wall_limit: float,
                    failed: Callable[[], str | None] = lambda: None) -> None:
    """Spin (with timeouts: EventsExecutor must not spin unbounded) until every future is done."""
    t_end = time.monotonic() + wall_limit
    for fut in futures:
        while not fut.done():
            problem = failed()
            if problem:
                raise BenchError(problem)
            if time.monotonic() > t_end:
                raise BenchError(f"run did not finish within {wall_limit:g} s of wall time")
            executor.spin_until_future_complete(fut, timeout_sec=SPIN_SLICE)


def progress(text: str) -> None:
    """A progress line on stderr (the report goes to stdout)."""
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)
