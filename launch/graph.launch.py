# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""ROS 2 launch file of one vehicle's node graph, for ``ros2 launch`` and your own launch files.

    ros2 launch halfev_ros graph.launch.py scenario:=paper_2022 [vehicle:=half_ev]
        [namespace:=car1] [record:=DIR] [mode:=lockstep|paced] [duration:=S] [rate:=X]

Or from a launch file of your own (``IncludeLaunchDescription`` of
``PythonLaunchDescriptionSource(<share>/halfev_ros/launch/graph.launch.py)`` with
``launch_arguments``), e.g. beside your own nodes. The node parameters are the
ones ``halfev-launch --processes`` writes (the vehicle's params file, the
scenario's initial conditions and feed-forward gain), in a params file keyed by
each node's fully qualified name. The nodes start unconfigured and one more
process, ``halfev-ctl lifecycle up``, brings them up in ``halfev-launch``'s
order through their lifecycle services: configure all, activate the
controllers downstream first, the plant last (its first tick starts the run).
With ``autostart:=true`` each node configures and activates itself instead, and
the plant's first tick waits until every controller is active. When the plant's
run ends (its process exits), the launch shuts every node down (the recorder
closes the bag); a node or the bring-up failing ends the launch too.
"""

import os
import shutil
import sys
import tempfile

from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    ExecuteProcess,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
    TimerAction,
)
from launch.event_handlers import OnProcessExit, OnShutdown
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

ARGUMENTS = (
    ("scenario", "paper_2022", "scenario name in config/scenarios or a YAML path"),
    ("vehicle", "", "vehicle name in config/ or a YAML path (empty: the scenario's)"),
    ("namespace", "", "the vehicle's ROS namespace (empty: the root namespace)"),
    ("record", "", "bag directory to record into (empty: no recorder)"),
    ("mode", "lockstep", "lockstep (deterministic, as fast as it goes) or paced (wall clock)"),
    ("duration", "", "sim time [s] (empty: the scenario's)"),
    ("rate", "1.0", "paced mode: sim seconds per wall second"),
    ("autostart", "false", "true: each node brings itself up (no lifecycle manager process)"),
)


# the bag's halfev.source: recorded from the graph this file brings up
LAUNCH_SOURCE = "graph.launch.py"
# Wall time [s] a node gets after SIGINT before launch sends SIGTERM.
SIGTERM_AFTER = 20.0


def _graph(context):
    """The node actions of the graph, from the launch arguments' values."""
    from halfev_ros.graph.params import (
        graph_nodes,
        node_fqn,
        node_parameters,
        recorder_parameters,
        write_params_file,
    )
    from halfev_ros.graph.processes import PROCESS_START_DELAY, RECORDER_DRAIN
    from halfev_ros.tools.runargs import load_run_inputs

    arg = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    if arg["mode"] not in ("lockstep", "paced"):
        raise ValueError(f"launch argument mode:={arg['mode']!r}: expected lockstep or paced")
    config, scenario = load_run_inputs(arg["scenario"], arg["vehicle"] or None)
    ns = "/" + arg["namespace"].strip("/")
    record = arg["record"]
    if record and os.path.exists(record) and (not os.path.isdir(record) or os.listdir(record)):
        raise ValueError(f"launch argument record:={record!r}: exists and is not empty; "
                         "choose a new directory")
    if arg["autostart"] not in ("true", "false"):
        raise ValueError(f"launch argument autostart:={arg['autostart']!r}: expected true or "
                         "false")
    managed = arg["autostart"] == "false"
    params = node_parameters(config, scenario, arg["mode"], float(arg["duration"] or 0.0),
                             rate=float(arg["rate"]), record=bool(record), publish_clock=True,
                             start_delay=PROCESS_START_DELAY, managed=managed)
    if record:
        params["recorder"] = recorder_parameters(config, scenario, os.path.abspath(record),
                                                 mode=arg["mode"], rate=float(arg["rate"]),
                                                 source=LAUNCH_SOURCE)
    tmp = tempfile.mkdtemp(prefix="halfev_ros_launch_")
    params_file = os.path.join(tmp, "graph_params.yaml")
    write_params_file(params_file, ns, params)
    names = (["recorder"] if record else []) + list(graph_nodes(params))[::-1]
    # a node flushes its publishers and closes before it exits: on a loaded machine that
    # takes longer than launch's default 5 s between SIGINT and SIGTERM
    nodes = {name: Node(package="halfev_ros", executable=name, name=name, namespace=ns,
                        parameters=[params_file], output="screen",
                        sigterm_timeout=str(SIGTERM_AFTER))
             for name in names}
    managers = []
    if managed:   # the recorder is a plain node, subscribed from its start
        fqns = [node_fqn(ns, name) for name in graph_nodes(params)]
        managers.append(ExecuteProcess(
            cmd=[sys.executable, "-m", "halfev_ros.tools.ctl", "lifecycle", "up"] + fqns,
            name="lifecycle_up", output="screen"))

    def on_exit(event, _context):
        code = event.returncode
        if event.action is nodes["plant"]:
            why = "the plant's run ended" if code == 0 else f"the plant exited with status {code}"
        elif code != 0:
            who = getattr(event.action, "node_name", None) or "the lifecycle bring-up"
            why = f"{who} exited with status {code}"
        else:
            return None
        # the recorder gets RECORDER_DRAIN for the last messages in flight, as halfev-launch
        return [LogInfo(msg=f"halfev_ros: {why}: shutting the graph down"),
                TimerAction(period=RECORDER_DRAIN if record else 0.0,
                            actions=[EmitEvent(event=Shutdown(reason=why))])]

    handlers = [RegisterEventHandler(OnProcessExit(target_action=action, on_exit=on_exit))
                for action in list(nodes.values()) + managers]
    handlers.append(RegisterEventHandler(OnShutdown(
        on_shutdown=lambda event, context: shutil.rmtree(tmp, ignore_errors=True))))
    return handlers + list(nodes.values()) + managers


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, default, text in ARGUMENTS] + [OpaqueFunction(function=_graph)])
