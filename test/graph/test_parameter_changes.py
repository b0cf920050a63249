# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Parameters set at run time are in the bag, and a re-run (--inputs-from) applies them again.

A gain set through the parameter API while ``halfev-launch --record`` runs
(``ros2 param set /pc/speed_pi kp 30.0``, here the same service call) lands in the
bag's custom_data with the sim time it took effect, the time its ``/parameter_events``
message carries and is logged at; ``--inputs-from`` that bag says it re-applies it, at
the tick of that sim time, and its own bag records it at the same time, exactly, in its
metadata and on its ``/parameter_events``.
"""

import subprocess
import sys
import time
from pathlib import Path

import pytest

from halfev_ros.graph.changes import recorded_changes
from halfev_ros.io import bag

pytestmark = pytest.mark.graph  # every test here starts ROS nodes or processes

REPO = Path(__file__).resolve().parents[2]
NS = "/pc"
# The setter waits for this sim time [s] on /clock, so the change falls in the run.
SET_AFTER = 1.0
TIMEOUT = 300

SETTER = f"""
import time, rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
rclpy.init()
node = rclpy.create_node("pc_setter")
cli = node.create_client(SetParameters, "{NS}/speed_pi/set_parameters")
assert cli.wait_for_service(timeout_sec={TIMEOUT})
sim = [0.0]
node.create_subscription(Clock, "/clock", lambda m: sim.__setitem__(0, m.clock.sec + 1e-9 *
                         m.clock.nanosec), QoSProfile(depth=1,
                                                      reliability=ReliabilityPolicy.BEST_EFFORT))
end = time.monotonic() + {TIMEOUT}
while sim[0] < {SET_AFTER} and time.monotonic() < end:   # the run is on
    rclpy.spin_once(node, timeout_sec=0.1)
req = SetParameters.Request(parameters=[Parameter("kp", value=30.0).to_parameter_msg()])
fut = cli.call_async(req)
rclpy.spin_until_future_complete(node, fut, timeout_sec=60)
print("successful" if fut.result().results[0].successful else "refused")
"""


def _events(path):
    """[(log time ns, stamp ns)] of the changes on the bag's /parameter_events (rosbags reads
    it), checked to be the one change of kp from /pc/speed_pi; events of nodes outside /pc
    (the setter) are not in this vehicle's bag."""
    from msgchecks import rosbags_messages
    events = rosbags_messages(path, ["/parameter_events"])["/parameter_events"]
    assert {m.node.rsplit("/", 1)[0] for _, m in events} == {NS}
    changed = [(t, m, p) for t, m in events for p in m.changed_parameters]
    assert [(m.node, p.name, p.value.type, p.value.double_value) for _, m, p in changed] == \
        [(f"{NS}/speed_pi", "kp", 3, 30.0)]
    return [(t, m.stamp.sec * 1_000_000_000 + m.stamp.nanosec) for t, m, _ in changed]


def _check_parameter_events(path, t_set):
    """The change on /parameter_events is stamped and logged in sim time (use_sim_time: sim
    seconds, not ~1.8e9 s) at the time the metadata gives, exactly; halfev-bag params
    shows it."""
    (t_log, stamp), = _events(path)
    t_ns = round(t_set * 1e9)
    assert (t_log, stamp) == (t_ns, t_ns), (t_log, stamp, t_set)
    table = subprocess.run([sys.executable, "-m", "halfev_ros.tools.bag", "params", path],
                           capture_output=True, text=True, timeout=60)
    assert table.returncode == 0, table.stderr
    assert f"{NS}/speed_pi  kp" in table.stdout and "30.0" in table.stdout, table.stdout


def _launch(argv, env):
    return subprocess.run([sys.executable, "-m", "halfev_ros.tools.launch", *argv], env=env,
                          cwd=REPO, capture_output=True, text=True, timeout=TIMEOUT)


def test_run_time_gain_is_recorded_and_reapplied(ros_env, tmp_path):
    first, second = str(tmp_path / "first"), str(tmp_path / "second")
    setter = subprocess.Popen([sys.executable, "-c", SETTER], env=ros_env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        run = _launch(["--scenario", "paper_2022", "--duration", "4", "--namespace", NS,
                       "--record", first], ros_env)
        out, err = setter.communicate(timeout=TIMEOUT)
    finally:
        if setter.poll() is None:
            setter.kill()
            setter.wait()
    assert run.returncode == 0, run.stderr[-3000:]
    assert "successful" in out, err[-2000:]
    changes = recorded_changes(bag.custom_data(first))
    assert [(c["node"], c["name"], c["value"]) for c in changes] == \
        [(f"{NS}/speed_pi", "kp", 30.0)]
    assert 0.0 < changes[0]["t"] < 4.0
    _check_parameter_events(first, changes[0]["t"])

    t0 = time.monotonic()
    rerun = _launch(["--inputs-from", first, "--namespace", NS, "--record", second], ros_env)
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    assert "re-applying the parameter changes" in rerun.stdout
    again = recorded_changes(bag.custom_data(second))
    assert again == changes, f"re-run recorded {again} ({time.monotonic() - t0:.1f} s)"
    _check_parameter_events(second, changes[0]["t"])
    assert _events(second) == _events(first)
