# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""halfev_ros.testing: run_graph with our nodes and with the user's, the halfev_graph fixture,
a Python law offline and in the graph (the same trajectory bit for bit)."""

import os
import subprocess

import numpy as np
import pytest
from conftest import tool

from halfev_ros.config.params import ConfigError
from halfev_ros.sim import runner
from halfev_ros.sim.summary import summary
from halfev_ros.testing import ROLES, controller_node, run_graph
from halfev_ros.testing.graphrun import load_inputs

pytestmark = pytest.mark.graph  # every test here starts ROS nodes or processes

DURATION = 0.2   # s of sim time: 200 speed ticks, 2000 current ticks

# A speed law as a user writes it from docs/testing.md (plain Python, no halfev_ros import).
LAW_SOURCE = '''
class VehicleSpeedPI:
    """PI on the vehicle speed with clamping anti-windup."""

    def reset(self, params):
        self.kp, self.ki = params["kp"], params["ki"]
        self.limit, self.dt = params["current_limit"], params["dt"]
        self.r = params["wheel_radius"]
        self.integral = params["initial_integral"]

    def step(self, inputs):
        error = (inputs["speed_ref"] - inputs["vehicle_speed"]) / self.r
        u = self.kp * error + self.integral
        if -self.limit < u < self.limit:
            self.integral += self.ki * error * self.dt
        return max(-self.limit, min(self.limit, u))
'''
_namespace = {}
exec(compile(LAW_SOURCE, "law", "exec"), _namespace)
VehicleSpeedPI = _namespace["VehicleSpeedPI"]


class HalfDemandAboveSlip:
    """A traction law: halves the speed PI's demand while the slip is above its target."""

    def reset(self, params):
        self.target, self.r = params["target_slip"], params["wheel_radius"]
        self.v_min = params["slip_speed_min"]

    def step(self, inputs):
        v = inputs["vehicle_speed"]
        slip = (inputs["wheel_speed"] * self.r - v) / max(abs(v), self.v_min)
        return inputs["current_ref"] * (0.5 if slip > self.target else 1.0)


class SoftSpeedPI(VehicleSpeedPI):
    """The same law at half the run's proportional gain: not the built-in trajectory."""

    def reset(self, params):
        super().reset(params)
        self.kp *= 0.5



def published(res, label):
    """The ``plant_state`` column ``label`` as the plant publishes it: every speed tick's row
    and the end-of-run row."""
    return res.published_state[:, list(res.labels).index(label)]

def _plain_speed_node(inputs, gain=40.0, answers=True, namespace="/", repeat=1):
    """A plain rclpy speed controller written from the topic contract alone: it subscribes
    ``inputs`` (reliable, KEEP_ALL), pairs the n-th message of each, and answers
    P control on the vehicle speed error plus a fixed offset on current_ref."""
    from collections import deque

    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                     reliability=ReliabilityPolicy.RELIABLE)

    class PlainSpeedController(Node):
        def __init__(self):
            super().__init__("my_speed_controller", namespace=namespace)
            self.queues = {name: deque() for name in inputs}
            self.pub = self.create_publisher(Float64, "current_ref", qos)
            for name in inputs:
                self.create_subscription(Float64, name, self._on(name), qos)
            self.answered = 0

        def _on(self, name):
            def cb(msg):
                self.queues[name].append(msg.data)
                while answers and all(self.queues.values()):
                    got = {k: q.popleft() for k, q in self.queues.items()}
                    for _ in range(repeat):
                        self.pub.publish(Float64(data=law(got["speed_ref"],
                                                          got["vehicle_speed"])))
                    self.answered += 1
            return cb

    def law(v_ref, v):
        return 22.0 + gain * (v_ref - v)

    return PlainSpeedController(), law


@pytest.fixture(scope="module")
def offline():
    config, scenario = load_inputs("short_test")
    return runner.run(config, scenario, DURATION)


def test_run_graph_of_our_nodes_equals_halfev_sim(offline, halfev_graph):
    run = halfev_graph("short_test", duration=DURATION)
    assert run.exit_status == 0, run.failures
    t, current_ref = run.topic("current_ref")
    assert np.allclose(t, offline.t, rtol=0, atol=1e-12)   # log time = sim time
    assert np.array_equal(current_ref, offline.current_ref)   # lockstep: bit for bit
    state = run.topic("plant_state")[1]
    for label in ("vehicle_speed", "wheel_speed", "pair_current", "dc_power"):
        assert np.array_equal(state[label], published(offline, label)), label
    assert np.allclose(run.topic("/clock")[1], offline.t, rtol=0, atol=1e-12)
    # the same tracking_metrics as halfev-sim on the same trajectory
    ours, sims = run.summary["segments"], summary(offline)["segments"]
    assert [s["name"] for s in ours] == [s["name"] for s in sims]
    for a, b in zip(ours, sims, strict=False):
        assert a["max_abs_speed_error_kmh"] == pytest.approx(b["max_abs_speed_error_kmh"],
                                                             rel=1e-12)
    assert 0 < run.startup_s < run.wall_time_s


def test_a_plain_rclpy_node_plays_speed_pi(halfev_graph):
    # exactly the role's needed inputs under feedback: vehicle (half_ev's)
    node, law = _plain_speed_node(("vehicle_speed", "speed_ref"))
    try:
        run = halfev_graph("short_test", nodes={"speed_pi": node}, duration=DURATION)
        answered = node.answered
    finally:
        node.destroy_node()
    assert run.exit_status == 0, run.failures
    _, current_ref = run.topic("current_ref")
    _, speed_ref = run.topic("speed_ref")
    # row n is tick n's; the plant publishes one more, the end-of-run state
    v = run.topic("plant_state")[1]["vehicle_speed"][:len(speed_ref)]
    assert len(current_ref) == answered == int(round(DURATION * 1000))
    # the n-th answer is the law on the n-th inputs: recomputed from the recorded ones
    assert np.array_equal(current_ref, [law(r, s) for r, s in zip(speed_ref, v, strict=False)])
    # and it drives the plant: the vehicle stays near its 60 km/h reference
    assert np.max(np.abs(v - speed_ref)) * 3.6 < 1.0


def test_a_node_from_a_callable_in_a_namespace(halfev_graph):
    made = []

    def make(ns):
        # every input our speed_pi may read: extra subscriptions are harmless
        node, _ = _plain_speed_node(("vehicle_speed", "speed_ref", "wheel_speed"),
                                    namespace=ns)
        made.append(node.get_fully_qualified_name())
        return node

    run = halfev_graph("short_test", nodes={"speed_pi": make}, namespace="/car7",
                       duration=DURATION)
    assert run.exit_status == 0, run.failures
    assert made == ["/car7/my_speed_controller"]
    assert len(run.topic("current_ref")[1]) == len(run.topic("/car7/speed_ref")[1]) == 200
    # a node made in another namespace than the run's would never connect: refused
    node, _ = _plain_speed_node(("vehicle_speed", "speed_ref"))
    try:
        with pytest.raises(ConfigError, match="in namespace '/', the run in '/car8'"):
            halfev_graph("short_test", nodes={"speed_pi": node}, namespace="/car8")
    finally:
        node.destroy_node()


def test_a_node_that_never_answers_fails_the_run_naming_the_topic(halfev_graph):
    node, _ = _plain_speed_node(("vehicle_speed", "speed_ref"), answers=False)
    try:
        run = halfev_graph("short_test", nodes={"speed_pi": node}, duration=DURATION,
                           input_timeout=1.0)
    finally:
        node.destroy_node()
    assert run.exit_status == 1
    # named by the reader of its output, current_pi, not by a node further down
    assert len(run.failures) == 1 and run.failures[0].startswith("node /current_pi failed"), \
        run.failures
    assert "current_ref" in run.failures[0]
    assert len(run.topic("current_ref")[1]) == 0   # the bag is closed and readable


def test_a_law_gives_the_same_trajectory_offline_and_in_the_graph(halfev_graph):
    config, scenario = load_inputs("short_test")
    res = runner.run(config, scenario, DURATION, controller=SoftSpeedPI)
    run = halfev_graph("short_test", nodes={"speed_pi": controller_node(SoftSpeedPI)},
                       duration=DURATION, namespace="/law")
    assert run.exit_status == 0, run.failures
    _, current_ref = run.topic("current_ref")
    # the same Python law on the same floats in the same order, the same compiled plant and
    # current loop: bit for bit
    assert np.array_equal(current_ref, res.current_ref)
    state = run.topic("plant_state")[1]
    assert np.array_equal(state["vehicle_speed"], published(res, "vehicle_speed"))
    assert np.array_equal(run.topic("duty")[1], res.duty)
    # the law ran, not the built-in speed loop (the same PI at the full gain)
    builtin = runner.run(config, scenario, DURATION)
    assert not np.array_equal(res.current_ref, builtin.current_ref)
    # the unchanged law is the built-in PI during the hold (no ramp: no feedforward)
    same = runner.run(config, scenario, DURATION, controller=VehicleSpeedPI)
    assert np.allclose(same.current_ref, builtin.current_ref, rtol=1e-12, atol=1e-12)


def test_a_node_that_answers_twice_fails_the_run_and_the_bag_stays(halfev_graph, tmp_path):
    node, _ = _plain_speed_node(("vehicle_speed", "speed_ref"), repeat=2)
    try:
        run = halfev_graph("short_test", nodes={"speed_pi": node}, duration=DURATION,
                           record=tmp_path / "bag")
    finally:
        node.destroy_node()
    assert run.exit_status == 1
    assert any("current_ref" in line for line in run.failures), run.failures
    run.close()   # a record directory is the user's: it stays, readable
    assert len(run.topic("speed_ref")[1]) >= 1


def test_a_traction_law_gives_the_same_trajectory_offline_and_in_the_graph(halfev_graph):
    # a slip target the hold exceeds (about 0.2 %), so the law acts
    sets = ["traction.enabled=true", "traction.target_slip=0.001"]
    config, scenario = load_inputs("short_test", set=sets)
    res = runner.run(config, scenario, DURATION, controller={"traction": HalfDemandAboveSlip})
    run = halfev_graph("short_test", set=sets, duration=DURATION,
                       nodes={"traction": controller_node(HalfDemandAboveSlip, "traction")})
    assert run.exit_status == 0, run.failures
    assert np.array_equal(run.topic("traction_ref")[1], res.traction_ref)
    assert np.array_equal(run.topic("current_ref")[1], res.current_ref)
    assert np.array_equal(run.topic("plant_state")[1]["slip"], published(res, "slip"))
    halved = res.traction_ref < res.current_ref
    assert halved.any() and np.array_equal(res.traction_ref[halved],
                                           0.5 * res.current_ref[halved])
    off, _ = load_inputs("short_test")
    with pytest.raises(ConfigError, match="traction.enabled"):
        runner.run(off, scenario, DURATION, controller={"traction": HalfDemandAboveSlip})


def test_bad_arguments_are_one_clear_error(tmp_path, halfev_graph):
    with pytest.raises(ConfigError, match="unknown role.*'speed'"):
        halfev_graph("short_test", nodes={"speed": object()})
    with pytest.raises(ConfigError, match="traction.enabled"):
        halfev_graph("short_test", nodes={"traction": lambda ns: None})
    with pytest.raises(ConfigError, match=r"nodes\['speed_pi'\]: the callable returned int"):
        halfev_graph("short_test", nodes={"speed_pi": lambda ns: 3}, duration=DURATION)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("data")
    with pytest.raises(ConfigError, match="not empty"):
        halfev_graph("short_test", record=tmp_path / "full")
    assert (tmp_path / "full" / "keep.txt").read_text() == "data"
    with pytest.raises(ConfigError, match="speed_pi.kp"):
        halfev_graph("short_test", set={"kp": 3})
    with pytest.raises(ConfigError, match="duration"):
        halfev_graph("short_test", duration=-1.0)
    assert set(ROLES) == {"driver", "speed_pi", "traction", "current_pi", "commutation"}


def _write_law_module(tmp_path):
    (tmp_path / "my_law.py").write_text(LAW_SOURCE)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(tmp_path)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    return env


def test_halfev_sim_runs_a_law_of_the_user(tmp_path):
    env = _write_law_module(tmp_path)
    out = tmp_path / "out"
    proc = subprocess.run([tool("halfev-sim"),
                           "--scenario", "short_test", "--duration", str(DURATION),
                           "--controller", "speed_pi=my_law:VehicleSpeedPI", "--out", str(out),
                           "--format", "npz"], env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    saved = np.load(out / "trajectory.npz")
    config, scenario = load_inputs("short_test")
    res = runner.run(config, scenario, DURATION, controller=VehicleSpeedPI)
    assert np.array_equal(saved["current_ref"], res.current_ref)
    for bad, says in (("speed_pi=no_such_module:X", "cannot import 'no_such_module'"),
                      ("speed_pi=my_law:Nope", "has no 'Nope'"),
                      ("speed=my_law:VehicleSpeedPI", "role 'speed' cannot take"),
                      ("speed_pi", "expected ROLE=pkg.module:Class")):
        proc = subprocess.run([tool("halfev-sim"),
                               "--scenario", "short_test", "--duration", "0.01",
                               "--controller", bad], env=env, capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode == 2, (bad, proc.stderr)
        assert says in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_run_graph_inits_and_shuts_down_the_default_context_for_callables():
    import rclpy
    assert not rclpy.ok()
    for _ in range(2):   # a second run needs a fresh default context again
        run = run_graph("short_test", nodes={"speed_pi": controller_node(VehicleSpeedPI)},
                        duration=0.05)
        try:
            assert run.exit_status == 0, run.failures
            assert len(run.topic("current_ref")[1]) == 50
        finally:
            run.close()
        assert not rclpy.ok()
        assert not os.path.exists(run.bag)   # the temporary bag is gone


def _twice_node(role):
    """The user's node of test/tools/user_nodes/twice_node.py (no halfev_ros import) that
    answers tick 5 of its role twice."""
    import importlib.util
    path = os.path.join(os.path.dirname(__file__), os.pardir, "tools", "user_nodes",
                        "twice_node.py")
    spec = importlib.util.spec_from_file_location("twice_node", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.make_node


@pytest.mark.parametrize("role, topic, loop", [
    ("driver", "speed_ref", "speed"), ("speed_pi", "current_ref", "speed"),
    ("traction", "traction_ref", "speed"), ("current_pi", "duty", "current"),
    ("commutation", "gates", "current")])
def test_a_second_answer_in_one_tick_is_found_in_every_role(halfev_graph, tmp_path, role,
                                                            topic, loop):
    sets = ["traction.enabled=true"] if role == "traction" else []
    make = _twice_node(role)
    run = halfev_graph("short_test", nodes={role: lambda ns: make(role, ns)}, set=sets,
                       duration=0.05, record=tmp_path / "bag")
    assert run.exit_status == 1, run.failures
    line, = [f for f in run.failures if "answered twice" in f]
    assert f"/twice_{role} answered twice in {loop}-loop tick 5 on /{topic}" in line, line
    assert f"the {role} role expects one {topic} per {loop} tick" in line, line
    run.close()   # the bag is closed and readable
    assert len(run.topic(topic)[1]) >= 6


def _managed_speed_node(namespace="/", fail=None):
    """A managed (rclpy.lifecycle) speed controller written from the topic contract alone:
    unconfigured when made; on_configure creates its publisher and its subscriptions to
    vehicle_speed and speed_ref (reliable, KEEP_ALL); it answers one current_ref per speed
    tick while active. ``fail``: the transition whose callback returns FAILURE."""
    from collections import deque

    from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                     reliability=ReliabilityPolicy.RELIABLE)

    class ManagedSpeedController(LifecycleNode):
        def __init__(self):
            super().__init__("managed_speed_controller", namespace=namespace)
            self.transitions = []
            self.answered = 0

        def _result(self, name):
            self.transitions.append(name)
            return (TransitionCallbackReturn.FAILURE if name == fail
                    else TransitionCallbackReturn.SUCCESS)

        def on_configure(self, state):
            self.queues = {"vehicle_speed": deque(), "speed_ref": deque()}
            self.pub = self.create_lifecycle_publisher(Float64, "current_ref", qos)
            self.subs = [self.create_subscription(Float64, name, self._on(name), qos)
                         for name in self.queues]
            return self._result("configure")

        def on_activate(self, state):
            super().on_activate(state)   # activates the lifecycle publisher
            return self._result("activate")

        def on_deactivate(self, state):
            super().on_deactivate(state)
            return self._result("deactivate")

        def on_cleanup(self, state):
            self.destroy_lifecycle_publisher(self.pub)
            for sub in self.subs:
                self.destroy_subscription(sub)
            return self._result("cleanup")

        def on_shutdown(self, state):
            return self._result("shutdown")

        def _on(self, name):
            def cb(msg):
                self.queues[name].append(msg.data)
                while all(self.queues.values()):
                    v_ref, v = self.queues["speed_ref"].popleft(), \
                        self.queues["vehicle_speed"].popleft()
                    self.pub.publish(Float64(data=30.0 * (v_ref - v)))
                    self.answered += 1
            return cb

    return ManagedSpeedController()


def test_a_managed_node_is_brought_up_and_down_by_run_graph(halfev_graph):
    made = []

    def make(ns):
        made.append(_managed_speed_node(ns))
        return made[-1]

    run = halfev_graph("short_test", nodes={"speed_pi": make}, namespace="/ev",
                       duration=DURATION)
    assert run.exit_status == 0, run.failures
    node, = made
    assert node.transitions == ["configure", "activate", "deactivate", "cleanup", "shutdown"]
    _, current_ref = run.topic("current_ref")
    _, speed_ref = run.topic("speed_ref")
    v = run.topic("plant_state")[1]["vehicle_speed"][:len(speed_ref)]
    assert len(current_ref) == node.answered == int(round(DURATION * 1000))
    assert np.array_equal(current_ref, 30.0 * (speed_ref - v))


@pytest.mark.parametrize("transition", ["configure", "activate", "deactivate"])
def test_a_managed_node_s_failed_transition_is_named(halfev_graph, transition):
    node = _managed_speed_node(fail=transition)
    try:
        run = halfev_graph("short_test", nodes={"speed_pi": node}, duration=0.02)
    finally:
        node.destroy_node()
    assert run.exit_status == 1
    line, = [f for f in run.failures if transition in f]
    assert line.startswith(f"your managed node /managed_speed_controller (speed_pi role): "
                           f"{transition} failed: its on_{transition} returned FAILURE"), line
