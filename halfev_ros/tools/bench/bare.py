# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Section 1 of ``halfev-bench``: the bare middleware limit, stand-ins with empty callbacks.

rclpy and the stand-ins are imported inside the functions: the benchmark prepares
the environment first, and a stand-in process loads neither the model nor the graph.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, cast

from halfev_ros.tools.bench.common import (
    CURRENT_TOPICS,
    GRAPH_RATE,
    LOG_TAIL,
    PROG,
    RESULT_TAG,
    SPEED_TOPICS,
    STANDINS,
    BenchError,
    bench_command,
    expected_messages,
    spin_until_done,
    tail,
)

if TYPE_CHECKING:
    from rclpy.executors import Executor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from halfev_ros.nodes.recorder import Recorder
    from halfev_ros.tools.bench.standins import BarePlant

# A stand-in process that is not the plant idles in slices of this length [s].
IDLE_SLICE = 0.5
# The plant stand-in process may take this long beyond its wall limit [s] (start-up).
PROCESS_MARGIN = 40.0


def recorder_overrides(output: str, current_rate: float, speed_rate: float) -> list["Parameter"]:
    """The recorder's parameter overrides: its output and the two loop rates [Hz]."""
    from rclpy.parameter import Parameter
    return [Parameter("output", value=output),
            Parameter("current_loop_rate", value=float(current_rate)),
            Parameter("speed_loop_rate", value=float(speed_rate))]


def drain_recorders(executor: "Executor", recorders: Sequence["Recorder"], quiet: float = 0.1,
                    limit: float = 5.0) -> None:
    """Spin until the recorders' received counts stop changing (the last messages in flight)."""
    from rclpy.task import Future
    last: list[int] | None = None
    t_end = time.monotonic() + limit
    while time.monotonic() < t_end:
        executor.spin_until_future_complete(Future(), timeout_sec=quiet)
        counts = [sum(s["received"] for s in r.stats().values()) for r in recorders]
        if counts == last:
            return
        last = counts


def recorded_count(stats: Mapping[str, Mapping[str, Any]]) -> int:
    """Messages written on the tick topics (the event topics, diagnostics and faults, come on
    change and are not counted against the ticks)."""
    ticks = set(CURRENT_TOPICS + SPEED_TOPICS)
    return sum(s["written"] for name, s in stats.items()
               if name in ticks or name.rsplit("/", 1)[-1] in ticks)


def run_bare_in_process(ns: str, ticks: int, warmup: int, ratio: int, record: bool,
                        wall_limit: float) -> tuple[float, int, int | None]:
    """One lockstep run of the stand-ins in one process. Returns (ticks/s, published, recorded)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    context = Context()
    rclpy.init(args=[], context=context)
    tmp = tempfile.mkdtemp(prefix="halfev_bench_bag_")
    nodes: list[Node] = []
    recorder: Recorder | None = None
    executor = EventsExecutor(context=context)
    try:
        from halfev_ros.tools.bench.standins import make_standin
        for name in STANDINS[::-1]:  # plant last, as the launcher does
            nodes.append(make_standin(name, ratio, ticks, warmup, 1 if record else 0,
                                      namespace=ns, context=context))
        plant = cast("BarePlant", nodes[-1])    # STANDINS[::-1] ends with the plant
        if record:
            from halfev_ros.nodes.recorder import Recorder as RecorderNode
            overrides = recorder_overrides(os.path.join(tmp, "bag"), GRAPH_RATE,
                                           GRAPH_RATE / ratio)
            recorder = RecorderNode(namespace=ns, context=context, parameter_overrides=overrides)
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
            if recorder is not None and node is recorder:
                recorder.close()
            executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        shutil.rmtree(tmp, ignore_errors=True)


def role_standin(args: argparse.Namespace) -> int:
    """One stand-in in its own process (``--role standin --node NAME``)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future

    from halfev_ros.tools.bench.standins import BarePlant, make_standin
    rclpy.init(args=[])
    node: Node | None = None
    try:
        node = make_standin(args.node, args.ratio, args.ticks, args.warmup, 0, args.settle,
                            namespace=args.namespace)
        executor = EventsExecutor()
        executor.add_node(node)
        if isinstance(node, BarePlant):
            plant = node
            spin_until_done(executor, [plant.done], args.wall_limit, lambda: plant.failure)
            if plant.failure:
                print(f"{PROG}: {plant.failure}", file=sys.stderr)
                return 1
            print(RESULT_TAG + json.dumps({"ticks_per_s": plant.ticks_per_s()}), flush=True)
            return 0
        while rclpy.ok():
            executor.spin_until_future_complete(Future(), timeout_sec=IDLE_SLICE)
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


def run_bare_processes(ns: str, ticks: int, warmup: int, ratio: int, wall_limit: float) -> float:
    """One lockstep run with every stand-in in its own process. Returns ticks/s."""
    from halfev_ros.graph.processes import PROCESS_START_DELAY, stop_processes
    tmp = tempfile.mkdtemp(prefix="halfev_bench_bare_")
    procs: list[subprocess.Popen[str]] = []
    try:
        # Settle as the launcher does: other processes' writers may match a moment after
        # this one's.
        common = ["--namespace", ns, "--ratio", ratio, "--ticks", ticks, "--warmup", warmup,
                  "--settle", PROCESS_START_DELAY, "--wall-limit", wall_limit]
        logs: dict[str, str] = {}
        for name in STANDINS[::-1]:
            logs[name] = os.path.join(tmp, f"{name}.log")
            with open(logs[name], "w", encoding="utf-8") as err:
                out = subprocess.PIPE if name == "plant" else subprocess.DEVNULL
                cmd = bench_command("--role", "standin", "--node", name, *common)
                procs.append(subprocess.Popen(cmd, stdout=out, stderr=err, text=True))
        plant = procs[-1]
        try:
            stdout, _ = plant.communicate(timeout=wall_limit + PROCESS_MARGIN)
        except subprocess.TimeoutExpired:
            raise BenchError(f"bare per-process run: plant stand-in did not finish within "
                             f"{wall_limit + PROCESS_MARGIN:g} s") from None
        for p, name in zip(procs[:-1], STANDINS[::-1], strict=False):
            if p.poll() is not None:
                raise BenchError(f"bare per-process run: stand-in {name} exited early "
                                 f"(status {p.returncode}): {tail(logs[name], LOG_TAIL)}")
        result = [json.loads(line[len(RESULT_TAG):]) for line in stdout.splitlines()
                  if line.startswith(RESULT_TAG)]
        if plant.returncode != 0 or not result:
            raise BenchError(f"bare per-process run failed (plant stand-in status "
                             f"{plant.returncode}): "
                             f"{tail(logs['plant'], LOG_TAIL)}")
        return result[0]["ticks_per_s"]
    finally:
        stop_processes(procs)
        shutil.rmtree(tmp, ignore_errors=True)

