# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``exit_on_run_end``: a graph started node by node (``ros2 run`` style, ``autostart``)
ends on its own when the plant's run ends, the recorder's bag closed and complete."""

import subprocess
import time

import pytest

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.params import (
    graph_nodes,
    node_parameters,
    recorder_parameters,
    write_params_file,
)
from halfev_ros.graph.processes import executable
from halfev_ros.io import bag

pytestmark = pytest.mark.graph  # every test here starts ROS nodes or processes

DURATION = 0.02   # s of sim time: 20 speed-loop ticks


def _start(node, ns, params_file, env, log):
    return subprocess.Popen(executable(node) + ["--ros-args", "-r", f"__ns:={ns}",
                                                "--params-file", params_file],
                            env=env, stdout=log, stderr=subprocess.STDOUT)


@pytest.mark.timeout(600)
def test_hand_started_graph_exits_when_the_plant_run_ends(ros_env, tmp_path):
    ns = "/run_end"
    config, scenario = load_config("half_ev"), Scenario.load("paper_2022")
    params = node_parameters(config, scenario, duration=DURATION, record=True, managed=False,
                             start_delay=1.0)
    for node in graph_nodes(params)[1:]:
        params[node]["exit_on_run_end"] = True
    rec = recorder_parameters(config, scenario, str(tmp_path / "bag"))
    rec["exit_on_run_end"] = True
    path = str(tmp_path / "params.yaml")
    write_params_file(path, ns, dict(params, recorder=rec))
    procs = {}
    with open(tmp_path / "log.txt", "w") as log:
        try:
            for node in ("recorder",) + tuple(graph_nodes(params))[::-1]:
                procs[node] = _start(node, ns, path, ros_env, log)
            end = time.monotonic() + 400
            while time.monotonic() < end and any(p.poll() is None for p in procs.values()):
                time.sleep(0.2)
            codes = {node: p.poll() for node, p in procs.items()}
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
                    p.wait()
    text = (tmp_path / "log.txt").read_text()
    assert codes == {node: 0 for node in procs}, text[-3000:]
    for node in procs:
        if node != "plant":
            assert f"the plant {ns}/plant has ended its run: exiting (exit_on_run_end)" in text
    # the bag is closed (its summary written, no recovery needed) with every speed-loop tick
    counts = {t["name"]: t["count"] for t in bag.info(str(tmp_path / "bag"))["topics"]}
    n = round(DURATION * config["plant"]["speed_loop_rate"])
    assert counts[f"{ns}/wheel_speed"] == n, counts
