# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-launch --external ROLE``: a user's node (a separate process that imports nothing of
ours) in a role's place; a node that breaks the role's contract stops the run with one line.

The users' nodes are the scripts in ``test/tools/user_nodes``.
"""

import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import node_executable, tool

from halfev_ros.io import bag

USER_NODES = Path(__file__).resolve().parent / "user_nodes"
LAUNCH_TIMEOUT = 400   # s: the machine running the suite may be slow; no timing is asserted
# whole graph runs beside a user's process: beyond the suite's default per-test limit
pytestmark = [pytest.mark.graph, pytest.mark.timeout(900)]


def start_user_node(script, *args, env):
    """The user's node as its own process (stopped by the test with SIGINT)."""
    return subprocess.Popen([sys.executable, str(USER_NODES / script), *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def launch(*args, env, timeout=LAUNCH_TIMEOUT):
    return subprocess.run([tool("halfev-launch"), *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


def told(res):
    """The launcher's own lines and the nodes' errors (for a failed assertion)."""
    return "\n".join(ln for ln in (res.stdout + res.stderr).splitlines()
                     if ln.startswith("halfev-launch:") or "[ERROR]" in ln or "[WARN]" in ln)


def lines_with(text, *words):
    return [ln for ln in text.splitlines() if all(w in ln for w in words)]


def test_a_speed_controller_written_from_the_docs_runs_in_the_graph(tmp_path, ros_env):
    """The docs-only controller subscribes to exactly vehicle_speed and speed_ref: it starts,
    answers every one of the 1500 speed ticks, and the report reads the bag."""
    out = tmp_path / "run"
    user = start_user_node("speed_controller.py", env=ros_env)
    try:
        res = launch("--scenario", "short_test", "--external", "speed_pi", "--record",
                     str(out), env=ros_env)
    finally:
        stop(user)
    assert res.returncode == 0, res.stderr[-3000:]
    assert len(lines_with(res.stdout, "waiting up to 60 s", "vehicle_speed", "speed_ref",
                          "current_ref")) == 1
    assert "your node /my_speed_controller" in res.stdout
    counts = {t["name"]: t["count"] for t in bag.info(out)["topics"]}
    assert counts["/current_ref"] == 1500 and counts["/vehicle_speed"] == 1500
    # the recorded answers are the user's law: P + I on (speed_ref - vehicle_speed) / r
    ref = bag.read_arrays(out, "/speed_ref").data
    v = bag.read_arrays(out, "/vehicle_speed").data
    i_ref = bag.read_arrays(out, "/current_ref").data
    err = (ref - v) / 0.28
    integral = np.clip(np.cumsum(400.0 * 1e-3 * err), -120, 120)   # not saturated here
    assert np.abs(integral).max() < 120
    np.testing.assert_allclose(i_ref, np.clip(60.0 * err + integral, -120, 120), rtol=1e-9,
                               atol=1e-9)
    rep = subprocess.run([tool("halfev-report"), str(out), "--out",
                          str(tmp_path / "report"), "--no-figures"], env=ros_env,
                         capture_output=True, text=True, timeout=300)
    assert rep.returncode == 0, rep.stderr[-2000:]


def test_no_node_in_the_role_is_a_bounded_wait_with_one_line(tmp_path, ros_env):
    res = launch("--scenario", "short_test", "--external", "speed_pi", "--external-timeout",
                 "3", "--record", str(tmp_path / "run"), env=ros_env, timeout=200)
    assert res.returncode == 1
    line, = lines_with(res.stderr, "within 3 s", "--external-timeout")
    assert "/current_ref" in line and "speed_pi" in line
    assert bag.info(tmp_path / "run")["topics"] is not None   # closed and readable


@pytest.mark.parametrize("how, words", [
    ("twice", ("/bad_speed_controller", "answered twice", "/current_ref",
               "one current_ref per speed tick")),
    ("never", ("/bad_speed_controller", "'current_ref'", "tick 0", "input_timeout",
               "one current_ref per speed tick")),
    ("late", ("/bad_speed_controller", "'current_ref'", "tick 200", "input_timeout",
              "one current_ref per speed tick")),
    ("float32", ("/bad_speed_controller", "/current_ref", "std_msgs/msg/Float32",
                 "std_msgs/msg/Float64", "before tick 0")),
    ("best_effort", ("/bad_speed_controller", "/current_ref", "best-effort",
                     "reliable, KEEP_ALL", "before tick 0")),
])
def test_a_node_that_breaks_the_role_stops_the_run_with_one_line(tmp_path, ros_env, how,
                                                                 words):
    out = tmp_path / "run"
    user = start_user_node("misbehaving_controller.py", how, env=ros_env)
    try:
        res = launch("--scenario", "short_test", "--external", "speed_pi", "--record",
                     str(out), env=ros_env)
    finally:
        stop(user)
    assert res.returncode == 1, (res.stdout[-2000:], res.stderr[-2000:])
    launcher = [ln for ln in lines_with(res.stderr, *words) if ln.startswith("halfev-launch:")]
    assert len(launcher) == 1, res.stderr[-3000:]
    assert "Traceback" not in res.stderr
    if how == "twice":
        # the second answer of tick 5 (message 7); a node preempted between its two publish
        # calls (a loaded machine) sends it after tick 6 began, and then message 8 is the
        # first that cannot be an answer of its tick
        assert re.search(r"speed-loop tick (5 .*message 7|6 .*message 8)\b", launcher[0]), \
            launcher[0]
    info = bag.info(out)   # the bag is closed and readable
    counts = {t["name"]: t["count"] for t in info["topics"]}
    if how in ("twice", "late"):
        assert counts["/vehicle_speed"] > 5


def test_replay_drives_a_graph_started_with_external_driver_bit_for_bit(tmp_path, ros_env):
    """``halfev-replay BAG --inputs-only`` in the driver's place: the run records the replayed
    speed_ref bit for bit, and (same references, same graph) the trajectory of halfev-sim."""
    sim = subprocess.run([tool("halfev-sim"), "--scenario",
                          "short_test", "--format", "mcap", "--no-current-signals", "--out",
                          str(tmp_path / "sim")], env=ros_env, capture_output=True, text=True,
                         timeout=300)
    assert sim.returncode == 0, sim.stderr[-2000:]
    source = tmp_path / "sim" / "bag"
    out = tmp_path / "run"
    graph = subprocess.Popen([tool("halfev-launch"), "--scenario",
                              "short_test", "--external", "driver", "--external-timeout", "200",
                              "--record", str(out)], env=ros_env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        replay = subprocess.run([tool("halfev-replay"), str(source),
                                 "--inputs-only", "--subscribers", "2",
                                 "--wait-for-subscribers", "200"], env=ros_env,
                                capture_output=True, text=True, timeout=LAUNCH_TIMEOUT)
        stdout, stderr = graph.communicate(timeout=LAUNCH_TIMEOUT)
    finally:
        stop(graph)
    assert replay.returncode == 0, replay.stderr[-2000:]
    assert "published 1500 messages" in replay.stdout
    assert graph.returncode == 0, stderr[-3000:]
    assert "foreign" not in stderr
    assert lines_with(stdout, "waiting up to 200 s", "driver", "speed_ref")
    recorded = bag.read_arrays(out, "/speed_ref").data
    replayed = bag.read_arrays(source, "/speed_ref").data
    assert recorded.shape == (1500,) and np.array_equal(recorded, replayed)
    assert np.array_equal(bag.read_arrays(out, "/vehicle_speed").data,
                          bag.read_arrays(source, "/vehicle_speed").data)


@pytest.mark.parametrize("script, args, code, verdict", [
    ("speed_controller.py", (), 0, "verdict: conforms"),
    ("misbehaving_controller.py", ("twice",), 1, "verdict: does NOT conform: tick 5: 2 answers"),
])
def test_check_reports_on_the_node_alone(ros_env, script, args, code, verdict):
    user = start_user_node(script, *args, env=ros_env)
    try:
        res = launch("--scenario", "short_test", "--external", "speed_pi", "--check",
                     env=ros_env, timeout=300)
    finally:
        stop(user)
    assert res.returncode == code, (res.stdout[-2000:], res.stderr[-2000:])
    out = res.stdout
    assert "input  vehicle_speed   std_msgs/msg/Float64, reliable, volatile (needed)" in out
    assert "input  wheel_speed     not subscribed (not needed)" in out
    assert "output current_ref     std_msgs/msg/Float64, reliable, volatile" in out
    assert "answer latency: median" in out and verdict in out
    if code == 0:
        assert "answers per tick: min 1, max 1; exactly one in 200 of 200 ticks" in out


def test_write_params_with_external_keeps_the_role_out_of_the_plant_s_wait(tmp_path, ros_env):
    import yaml
    path = tmp_path / "graph.yaml"
    res = launch("--scenario", "short_test", "--external", "speed_pi", "--write-params",
                 str(path), env=ros_env, timeout=120)
    assert res.returncode == 0, res.stderr
    data = yaml.safe_load(path.read_text())
    plant = data["/plant"]["ros__parameters"]
    assert plant["external_roles"] == ["speed_pi"]
    assert "speed_pi" not in plant["wait_for_ready"]
    assert data["/speed_pi"]["ros__parameters"]["autostart"] is True
    again = launch("--scenario", "short_test", "--write-params", str(path), env=ros_env,
                   timeout=120)
    assert again.returncode == 2 and "exists" in again.stderr
    assert yaml.safe_load(path.read_text()) == data   # not overwritten


def test_processes_namespace_and_a_managed_node_of_yours(tmp_path, ros_env):
    """With --processes and --namespace: our own speed_pi, started by hand unconfigured from
    the --write-params file, is a managed node of the user's; the launcher configures and
    activates it in the speed_pi role's place."""
    params = tmp_path / "graph.yaml"
    res = launch("--scenario", "short_test", "--namespace", "ev1", "--external", "speed_pi",
                 "--record", str(tmp_path / "run"), "--write-params", str(params), env=ros_env,
                 timeout=120)
    assert res.returncode == 0, res.stderr
    node = subprocess.Popen([node_executable("speed_pi"),
                             "--ros-args", "-r", "__ns:=/ev1", "--params-file", str(params),
                             "-p", "autostart:=false"], env=ros_env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        res = launch("--scenario", "short_test", "--namespace", "ev1", "--external",
                     "speed_pi", "--processes", "--record", str(tmp_path / "run"), env=ros_env)
    finally:
        stop(node)
    assert res.returncode == 0, (res.stdout[-2000:], res.stderr[-3000:])
    assert "configuring your managed node /ev1/speed_pi" in res.stdout
    assert "speed_pi in /ev1: your node /ev1/speed_pi" in res.stdout
    counts = {t["name"]: t["count"] for t in bag.info(tmp_path / "run")["topics"]}
    assert counts["/ev1/current_ref"] == 1500


def test_two_vehicles_each_with_a_node_of_yours(tmp_path, ros_env):
    users = [start_user_node("speed_controller.py", "--ros-args", "-r", f"__ns:=/car{i}",
                             env=ros_env) for i in (1, 2)]
    try:
        res = launch("--scenario", "short_test", "--vehicles", "2", "--external", "speed_pi",
                     "--record", str(tmp_path / "run"), env=ros_env)
    finally:
        for user in users:
            stop(user)
    assert res.returncode == 0, res.stderr[-3000:]
    for i in (1, 2):
        assert f"speed_pi in /car{i}: your node /car{i}/my_speed_controller" in res.stdout
        counts = {t["name"]: t["count"] for t in bag.info(tmp_path / "run" / f"car{i}")["topics"]}
        assert counts[f"/car{i}/current_ref"] == 1500


def test_check_of_the_built_in_speed_pi_started_by_hand(tmp_path, ros_env):
    """Our own speed_pi, started ros2-run style with the --write-params file, conforms."""
    params = tmp_path / "graph.yaml"
    res = launch("--scenario", "short_test", "--external", "speed_pi", "--write-params",
                 str(params), env=ros_env, timeout=120)
    assert res.returncode == 0, res.stderr
    node = subprocess.Popen([node_executable("speed_pi"),
                             "--ros-args", "--params-file", str(params)], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        res = launch("--scenario", "short_test", "--external", "speed_pi", "--check",
                     env=ros_env, timeout=300)
    finally:
        stop(node)
    assert res.returncode == 0, (res.stdout[-2000:], res.stderr[-2000:])
    assert "conformance of /speed_pi in the speed_pi role (200 of 200" in res.stdout
    assert "answers per tick: min 1, max 1; exactly one in 200 of 200 ticks" in res.stdout
    assert "verdict: conforms" in res.stdout


@pytest.mark.parametrize("processes", [False, True])
def test_a_managed_node_of_yours_is_configured_and_activated(tmp_path, ros_env, processes):
    """A LifecycleNode written from the docs alone, started unconfigured: the launcher
    configures it, activates it in the speed_pi role's place, and its answers drive the run."""
    user = start_user_node("managed_speed_controller.py", env=ros_env)
    out = tmp_path / "run"
    try:
        res = launch("--scenario", "short_test", "--duration", "0.2", "--external", "speed_pi",
                     "--record", str(out), *(["--processes"] if processes else []),
                     env=ros_env)
    finally:
        stop(user)
    assert res.returncode == 0, told(res)
    assert "configuring your managed node /managed_speed_controller" in res.stdout
    ref = bag.read_arrays(out, "/speed_ref").data
    v = bag.read_arrays(out, "/vehicle_speed").data
    i_ref = bag.read_arrays(out, "/current_ref").data
    assert i_ref.shape == (200,)
    np.testing.assert_array_equal(i_ref, 30.0 * (ref - v))


def test_external_speed_pi_behind_traction_control_needs_no_traction_ref_reader(tmp_path,
                                                                                ros_env):
    """Our traction node's activation counts the readers the roles need (contract.readers):
    a user's speed_pi that reads only vehicle_speed and speed_ref is no traction_ref reader."""
    out = tmp_path / "run"
    user = start_user_node("speed_controller.py", env=ros_env)
    try:
        res = launch("--scenario", "short_test", "--duration", "0.2", "--external", "speed_pi",
                     "--set", "traction.enabled=true",
                     "--record", str(out), env=ros_env)
    finally:
        stop(user)
    assert res.returncode == 0, told(res)
    counts = {t["name"]: t["count"] for t in bag.info(out)["topics"]}
    assert counts["/traction_ref"] == counts["/current_ref"] == 200


# role: (the node that reads the role's output and finds the second answer, output, loop)
TWICE = {"driver": ("/speed_pi", "speed_ref", "speed"),
         "speed_pi": ("/current_pi", "current_ref", "speed"),
         "traction": ("/current_pi", "traction_ref", "speed"),
         "current_pi": ("/commutation", "duty", "current"),
         "commutation": ("/plant", "gates", "current")}


@pytest.mark.parametrize("role, processes", [(role, False) for role in TWICE]
                         + [("speed_pi", True), ("commutation", True)])
def test_a_second_answer_in_one_tick_stops_the_run_with_one_launcher_line(tmp_path, ros_env,
                                                                          role, processes):
    """Every role: a user's node (test/tools/user_nodes/twice_node.py) that answers tick 5
    twice stops the run, exit status 1, with one line naming the node, the topic, the tick and
    what the role expects; with --processes the same line (the failed node's last status)."""
    reader, topic, loop = TWICE[role]
    out = tmp_path / "run"
    # a name of its own per case: no node of an earlier case can be taken for it
    name = f"twice_{role}" + ("_p" if processes else "")
    user = start_user_node("twice_node.py", role, "--ros-args", "-r", f"__node:={name}",
                           env=ros_env)
    sets = ["--set", "traction.enabled=true"] if role == "traction" else []
    try:
        res = launch("--scenario", "short_test", "--duration", "0.05", "--external", role,
                     *sets, "--record", str(out), *(["--processes"] if processes else []),
                     env=ros_env)
    finally:
        stop(user)
    assert res.returncode == 1, told(res)
    lines = [ln for ln in res.stderr.splitlines()
             if ln.startswith("halfev-launch:") and "answered twice" in ln]
    assert len(lines) == 1, told(res)
    line = lines[0]
    found = re.match(rf"halfev-launch: node {reader} failed: conformance: /{name} answered "
                     rf"twice in {loop}-loop tick (\d+) on /{topic} \(message (\d+), ", line)
    assert found, told(res)
    # the second answer of tick 5; in another process than the reader, a second answer sent
    # after the next tick's input (a node descheduled between its two publishes) is found at
    # a later tick, when the node's answers fall behind their inputs
    tick, message = map(int, found.groups())
    assert tick >= 5 and message == tick + 2, told(res)
    assert f"the {role} role expects one {topic} per {loop} tick" in line
    assert "Traceback" not in res.stderr
    counts = {t["name"]: t["count"] for t in bag.info(out)["topics"]}   # closed, readable
    assert counts[f"/{topic}"] >= 6
