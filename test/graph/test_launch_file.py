# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The shipped ROS launch file ``share/halfev_ros/launch/graph.launch.py``: installed with
its arguments, and (where ``launch_ros`` can be imported) run through ROS 2 launch's own
LaunchService as ``ros2 launch`` runs it: the graph comes up in halfev-launch's lifecycle
order, the plant completes, every node is shut down, the bag is closed with every tick."""

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from halfev_ros.io import bag

ARGUMENTS = {"scenario", "vehicle", "namespace", "record", "mode", "duration", "rate",
             "autostart"}
DURATION = 0.05   # s of sim time
# Runs the launch file like ``ros2 launch halfev_ros graph.launch.py ARG:=VALUE ...``.
RUNNER = """
import sys
from launch import LaunchDescription, LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
path, args = sys.argv[1], dict(a.split(":=", 1) for a in sys.argv[2:])
service = LaunchService()
service.include_launch_description(LaunchDescription([IncludeLaunchDescription(
    PythonLaunchDescriptionSource(path), launch_arguments=args.items())]))
sys.exit(service.run())
"""


def _launch_file():
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory("halfev_ros")) / "launch" / "graph.launch.py"


def test_launch_file_is_installed_with_its_arguments():
    path = _launch_file()
    assert path.is_file(), f"{path} is not installed"
    tree = ast.parse(path.read_text(encoding="utf-8"))
    declared = next(ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
                    and getattr(n.targets[0], "id", "") == "ARGUMENTS")
    assert {name for name, _, _ in declared} == ARGUMENTS


@pytest.mark.graph
@pytest.mark.timeout(600)
def test_ros2_launch_runs_the_graph_and_shuts_it_down_at_the_run_end(ros_env, tmp_path):
    if importlib.util.find_spec("launch_ros") is None:
        pytest.skip("launch_ros is not importable here (ROS 2 launch has no PyPI wheels): "
                    "the launch file is run where it is installed (ros2 launch)")
    ns = "lf_test"
    out = tmp_path / "bag"
    proc = subprocess.run(
        [sys.executable, "-c", RUNNER, str(_launch_file()), "scenario:=paper_2022",
         f"namespace:={ns}", f"record:={out}", "mode:=lockstep", f"duration:={DURATION}"],
        env=ros_env, capture_output=True, text=True, timeout=540, cwd=tmp_path)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text[-4000:]
    assert "Traceback" not in text, text[-4000:]
    assert "halfev_ros: the plant's run ended: shutting the graph down" in text, text[-4000:]
    assert "run complete" in text
    # the bring-up in halfev-launch's order, by its own process
    assert "Transitioning successful: configured" in text and \
        f"activated /{ns}/commutation, /{ns}/current_pi, /{ns}/speed_pi, /{ns}/driver, " \
        f"/{ns}/plant" in text, text[-4000:]
    # every process ended (launch returns only then), each one cleanly: the recorder, five
    # nodes and the bring-up
    started = text.count("process started with pid")
    assert started == 7 and text.count("process has finished cleanly") == started, text[-4000:]
    counts = {t["name"]: t["count"] for t in bag.info(str(out))["topics"]}
    from halfev_ros.config.params import load_config
    n = round(DURATION * load_config("half_ev")["plant"]["speed_loop_rate"])
    assert counts[f"/{ns}/wheel_speed"] == n, counts
    # the bag says what recorded it
    assert bag.custom_data(str(out))["halfev.source"] == "graph.launch.py"
