# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The graph's nodes are managed (lifecycle) nodes: standard services, safe outputs while
inactive, bumpless re-activation, activation bound to matched outputs, transitions in the
middle of a lockstep run from another context, the launcher's bring-up errors."""

import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from spinning import probe as _probe
from spinning import spin as _spin

from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.inprocess import InProcessGraph
from halfev_ros.graph.params import node_parameters, recorder_parameters
from halfev_ros.io import bag
from halfev_ros.io.cdr import topics as T
from halfev_ros.sim import runner as sim

pytestmark = pytest.mark.graph

LIFECYCLE_SERVICES = ("change_state", "get_state", "get_available_states",
                      "get_available_transitions", "get_transition_graph")


def _node(kind, context, ns, **values):
    from rclpy.parameter import Parameter

    from halfev_ros.graph.inprocess import _node_classes
    overrides = [Parameter(k, value=v) for k, v in values.items()]
    return _node_classes()[kind](context=context, namespace=ns, parameter_overrides=overrides)


def test_every_graph_node_offers_the_lifecycle_services_and_starts_unconfigured(rclpy_context):
    kinds = ("plant", "driver", "speed_pi", "traction", "current_pi", "commutation")
    nodes = [_node(k, rclpy_context, "/lc_srv") for k in kinds]
    probe, ex = _probe(rclpy_context, "/lc_srv")
    try:
        def offered(kind):
            names = {n for n, _ in probe.get_service_names_and_types_by_node(kind, "/lc_srv")}
            return all(f"/lc_srv/{kind}/{s}" in names for s in LIFECYCLE_SERVICES)
        assert _spin(ex, 20, lambda: all(offered(k) for k in kinds))
        for node in nodes:
            assert node._state_machine.current_state[1] == "unconfigured"
            assert not node.configured and not node.active and not list(node.subscriptions)
    finally:
        for node in nodes + [probe]:
            node.destroy_node()


def test_inactive_commutation_and_current_pi_open_every_switch(rclpy_context):
    """Both answer every lockstep input while inactive (the pairing holds): the current PI
    with duty NaN (the open-bridge command), which an active commutation turns into all
    six switches off; the PI neither acts nor integrates then, and starts again from
    integral 0."""
    from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

    from halfev_ros.nodes.base import SUCCESS
    from halfev_ros.nodes.qos import TICK_QOS
    ns = "/lc_safe"
    com = _node("commutation", rclpy_context, ns, activate_timeout=20.0)
    cpi = _node("current_pi", rclpy_context, ns, activate_timeout=20.0, speed_loop_rate=10000.0,
                initial_integral=0.3)
    probe, ex = _probe(rclpy_context, ns)
    for node in (com, cpi):
        ex.add_node(node)
    try:
        assert com.trigger_configure() == SUCCESS and cpi.trigger_configure() == SUCCESS
        gates, duty = [], []
        probe.create_subscription(Float64MultiArray, "gates", lambda m: gates.append(
            list(m.data)), TICK_QOS)   # the readers the outputs wait for: the plant's place
        hall = probe.create_publisher(UInt8MultiArray, "hall", TICK_QOS)
        cur = probe.create_publisher(Float64MultiArray, "phase_currents", TICK_QOS)
        ref = probe.create_publisher(Float64, "current_ref", TICK_QOS)
        cpi_duty = probe.create_subscription(Float64, "duty", lambda m: duty.append(m.data),
                                             TICK_QOS)
        assert cpi_duty is not None
        assert com.trigger_activate() == SUCCESS and cpi.trigger_activate() == SUCCESS
        assert _spin(ex, 10, lambda: hall.get_subscription_count() == 2
                     and cur.get_subscription_count() == 1 and ref.get_subscription_count())

        def tick(n_expected):
            ref.publish(Float64(data=20.0))
            hall.publish(UInt8MultiArray(data=[1, 0, 0]))
            cur.publish(Float64MultiArray(data=[5.0, -5.0, 0.0]))
            assert _spin(ex, 10, lambda: len(duty) == n_expected and len(gates) == n_expected)

        tick(1)
        assert duty[-1] != 0.0 and cpi.pi.integral != 0.3
        assert com.trigger_deactivate() == SUCCESS and cpi.trigger_deactivate() == SUCCESS
        frozen = cpi.pi.integral
        for n in (2, 3):
            tick(n)
        # inactive: duty NaN from the PI, every switch of the commutation off
        assert np.isnan(duty[1:]).all() and gates[1:] == [[0.0] * 6] * 2
        assert cpi.pi.integral == frozen and cpi.tick == 3 and com.tick == 3
        assert cpi.inactive_ticks == 2 and com.inactive_ticks == 2
        # the active commutation opens the bridge on the open-bridge duty as well
        assert com.trigger_activate() == SUCCESS
        tick(4)
        assert np.isnan(duty[-1]) and gates[-1] == [0.0] * 6 and com.guard.rejected == {}
        assert cpi.trigger_activate() == SUCCESS
        assert cpi.pi.integral == 0.0   # bumpless: from the safe output, nothing wound up
        tick(5)
        assert np.isfinite(duty[-1]) and duty[-1] != 0.0 and gates[-1] != [0.0] * 6
    finally:
        for node in (com, cpi):
            ex.remove_node(node)
            node.destroy_node()
        probe.destroy_node()


def test_activation_fails_naming_the_output_without_its_reader(rclpy_context):
    from halfev_ros.nodes.base import FAILURE, SUCCESS
    node = _node("commutation", rclpy_context, "/lc_nobody", activate_timeout=0.2)
    try:
        assert node.trigger_configure() == SUCCESS
        t0 = time.monotonic()
        assert node.trigger_activate() == FAILURE
        assert 0.2 <= time.monotonic() - t0 < 5.0
        assert "/lc_nobody/gates has 0/1 readers (plant)" in node.transition_error
        assert "activate_timeout" in node.transition_error
        assert not node.active and node._state_machine.current_state[1] == "inactive"
        assert node.trigger_cleanup() == SUCCESS and not list(node.subscriptions)
        assert node.trigger_configure() == SUCCESS and len(list(node.subscriptions)) == 2
    finally:
        node.destroy_node()


def _change_state(steps, ready):
    """From a context of its own (another participant, as ``ros2 lifecycle set`` is): run
    ``steps`` [(condition, fully qualified node, transition label)] through the standard
    ChangeState service, each once its condition holds; ``ready`` is set once every service
    is there. Returns the answers [(node, label, success)]."""
    import rclpy
    from lifecycle_msgs.srv import ChangeState
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    context = Context()
    rclpy.init(args=[], context=context)
    node = rclpy.create_node("lc_operator", context=context)
    ex = EventsExecutor(context=context)
    ex.add_node(node)
    answers = []
    try:
        clients = {fqn: node.create_client(ChangeState, f"{fqn}/change_state")
                   for _, fqn, _ in steps}
        assert _spin(ex, 60, lambda: all(c.service_is_ready() for c in clients.values()))
        ready.set()
        for condition, fqn, label in steps:
            end = time.monotonic() + 60
            while not condition() and time.monotonic() < end:
                time.sleep(0.001)
            request = ChangeState.Request()
            request.transition.label = label
            future = clients[fqn].call_async(request)
            ex.spin_until_future_complete(future, timeout_sec=30)
            answers.append((fqn, label, future.done() and future.result().success))
    finally:
        ready.set()
        ex.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return answers


def _operate(steps):
    """:func:`_change_state` in a thread, started and ready; returns (thread, answers)."""
    answers = []
    ready = threading.Event()
    thread = threading.Thread(target=lambda: answers.extend(_change_state(steps, ready)),
                              daemon=True)
    thread.start()
    return thread, answers, ready


def test_mid_run_deactivate_and_activate_through_the_services(tmp_path, rclpy_context):
    """In the middle of a lockstep run: current_pi deactivated (duty NaN from then on) and
    activated again, the plant paused and resumed; the run completes with every tick."""
    ns = "/lc_mid"
    sc = Scenario.load("short_test")
    cfg = load_config(sc.vehicle)
    params = node_parameters(cfg, sc, duration=0.3, record=True)
    out = str(tmp_path / "bag")
    graph = InProcessGraph([(ns, params)], [(ns, recorder_parameters(cfg, sc, out))],
                           context=rclpy_context)
    plant = graph.plants[0]
    cpi = next(n for n in graph.nodes if n.get_name() == "current_pi")
    marks = {}

    def later(ticks, key):
        # counted from the first look, made once the previous transition has been answered:
        # a slow service answer (350 ticks in one CI run) shortens no span
        def condition():
            start = marks.setdefault(key + "_asked", plant.tick)
            if plant.tick >= start + ticks:
                marks.setdefault(key, plant.tick)
                return True
            return False
        return condition

    paused = {}

    def pause_seen():
        if plant.paused and plant._held is not None:
            paused.setdefault("tick", plant.tick)
            time.sleep(1.0)   # a pause longer than nothing: no tick goes out meanwhile
            paused["still"] = plant.tick
            return True
        return False

    steps = [(later(500, "off"), f"{ns}/current_pi", "deactivate"),
             (later(450, "on"), f"{ns}/current_pi", "activate"),
             (later(200, "pause"), f"{ns}/plant", "deactivate"),
             (pause_seen, f"{ns}/plant", "activate")]
    try:
        operator, answers, ready = _operate(steps)
        assert ready.wait(60)   # discovery needs no spin: the run starts after it
        failed = graph.spin(wall_limit=240)
        operator.join(timeout=60)
        assert not failed, [n.failure for n in failed]
        assert [a[2] for a in answers] == [True] * 4, answers
        assert plant.tick == plant.n_ticks and cpi.active and cpi.activations == 2
        assert paused["still"] == paused["tick"]
    finally:
        graph.shutdown()
    duty = bag.read_arrays(out, f"{ns}/duty").data.ravel()
    assert len(duty) == plant.n_ticks   # every tick answered, the pause lost none
    off = np.flatnonzero(np.isnan(duty))
    # the deactivated span: duty NaN from a tick after the request to one after the activation
    assert marks["off"] <= off[0] and off[-1] >= marks["on"] - 1 and len(off) >= 400
    assert np.all(np.isnan(duty[off[0]:off[-1] + 1]))
    assert np.count_nonzero(duty[off[-1] + 1:]) > 0.9 * len(duty[off[-1] + 1:])


def test_plant_pause_keeps_the_lockstep_run_equal_to_the_offline_runner(tmp_path,
                                                                        rclpy_context):
    """A pause holds the next tick back and changes nothing: the log is the offline
    runner's, bit for bit."""
    ns = "/lc_pause"
    sc = Scenario.load("short_test")
    cfg = load_config(sc.vehicle)
    ref = sim.run(cfg, sc, duration=0.05)
    out = str(tmp_path / "bag")
    graph = InProcessGraph([(ns, node_parameters(cfg, sc, duration=0.05, record=True))],
                           [(ns, recorder_parameters(cfg, sc, out))], context=rclpy_context)
    plant = graph.plants[0]
    steps = [(lambda: plant.tick >= 100, f"{ns}/plant", "deactivate"),
             (lambda: plant._held is not None, f"{ns}/plant", "activate")]
    try:
        operator, done, ready = _operate(steps)
        assert ready.wait(60)   # discovery needs no spin: the run starts after it
        failed = graph.spin(wall_limit=240)
        operator.join(timeout=60)
        assert not failed, [n.failure for n in failed]
        assert [a[2] for a in done] == [True, True], done
        assert plant.tick == plant.n_ticks and plant.activations == 2
    finally:
        graph.shutdown()
    for name, expected in (("phase_currents", ref.currents), ("duty", ref.duty),
                           ("gates", ref.gates), ("plant_state", ref.published_state)):
        got = bag.read_arrays(out, f"{ns}/{name}").data
        assert got.shape == expected.shape and np.array_equal(got, expected), name


def test_launcher_names_the_node_process_whose_configure_failed(ros_env, tmp_path):
    """With one process per node the launcher asks the lifecycle services; a refused
    configure names the node and the transition."""
    from halfev_ros.graph.lifecycle import BringUpError, LifecycleManager
    from halfev_ros.graph.processes import executable
    proc = subprocess.Popen(executable("driver") + ["--ros-args", "-r", "__ns:=/lc_bad", "-p",
                                                     "scenario:=nowhere"],
                            env=ros_env, stderr=subprocess.PIPE, text=True)
    manager = LifecycleManager(["/lc_bad/driver"])
    try:
        manager.wait_for_services(timeout=120)
        with pytest.raises(BringUpError) as info:
            manager.transition("/lc_bad/driver", "configure", 60)
        assert info.value.exit_code == 2
        assert str(info.value).startswith("node /lc_bad/driver: configure failed (it stays "
                                          "unconfigured)")
    finally:
        manager.close()
        proc.send_signal(2)
        _, err = proc.communicate(timeout=60)
    assert "configure failed: scenario 'nowhere'" in err and "Traceback" not in err


def test_autostart_node_alone_fails_activation_naming_the_topic(ros_env):
    run = subprocess.run([sys.executable, "-m", "halfev_ros.nodes.current_pi", "--ros-args",
                          "-r", "__ns:=/lc_auto", "-p", "autostart:=true",
                          "-p", "activate_timeout:=0.3"],
                         env=ros_env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stderr[-2000:]
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    assert lines == ["current_pi: node /lc_auto/current_pi: activate failed: outputs not "
                     "matched to their readers within 0.3 s (activate_timeout): "
                     "/lc_auto/duty has 0/1 readers (commutation)"], run.stderr[-2000:]


def test_gates_while_paused_with_a_tick_held_are_rejected(rclpy_context):
    plant = _node("plant", rclpy_context, "/lc_held", scenario="short_test", duration=0.01)
    try:
        plant.trigger_configure()
        plant.started = True   # what the start handshake does once the graph is connected
        plant.paused = True
        sent = []
        plant.sensors.hall = sent.append
        plant.sensors.phase_currents = sent.append
        good = T.gates_bytes(0.8, 0.0, 0.0, 0.0, 0.8, 0.0)
        plant.on_gates(good)          # the tick in flight: applied, the next one held
        assert plant.tick == 1 and sent == [] and plant._held is not None
        plant.on_gates(good)          # no tick out: refused
        assert plant.tick == 1 and plant.guard.rejected == {"gates": 1}
    finally:
        plant.destroy_node()


@pytest.mark.parametrize("grace, timeout", [(0.5, 120.0), (None, 8.0)],
                         ids=["after_the_grace", "wait_shorter_than_the_grace"])
def test_launcher_refuses_a_node_name_taken_twice(ros_env, monkeypatch, grace, timeout):
    """Another graph in the same domain and namespace: the services could reach its node, so
    the bring-up stops before any transition (once the name stays taken twice, or at the end
    of a wait shorter than that grace: the twins are named, not a timeout)."""
    from halfev_ros.graph import lifecycle
    from halfev_ros.graph.lifecycle import BringUpError, LifecycleManager
    if grace is not None:
        monkeypatch.setattr(lifecycle, "TWIN_GRACE", grace)
    from halfev_ros.graph.processes import executable
    procs = [subprocess.Popen(executable("commutation") + ["--ros-args", "-r", "__ns:=/lc_twin"],
                              env=ros_env, stderr=subprocess.DEVNULL) for _ in range(2)]
    manager = LifecycleManager(["/lc_twin/commutation"])
    try:
        end = time.monotonic() + 120
        names = []
        while names.count(("commutation", "/lc_twin")) < 2 and time.monotonic() < end:
            manager._spin(0.1)
            names = manager.node.get_node_names_and_namespaces()
        with pytest.raises(BringUpError, match=r"/lc_twin/commutation run twice in ROS domain"):
            manager.wait_for_services(timeout=timeout)
    finally:
        manager.close()
        for p in procs:
            p.send_signal(2)
            p.wait(timeout=60)


def test_a_lost_transition_answer_is_taken_from_the_nodes_state(ros_env, monkeypatch):
    """Fast DDS may drop a service response ("failed to send response (timeout)"): the
    transition happened, its answer never comes. The launcher then reads the node's state
    instead of waiting out the whole limit."""
    from rclpy.task import Future

    from halfev_ros.graph import lifecycle
    from halfev_ros.graph.lifecycle import LifecycleManager
    from halfev_ros.graph.processes import executable
    monkeypatch.setattr(lifecycle, "STATE_LOOK", 0.3)
    fqn = "/lc_lost/commutation"
    proc = subprocess.Popen(executable("commutation") + ["--ros-args", "-r", "__ns:=/lc_lost"],
                            env=ros_env, stderr=subprocess.DEVNULL)
    manager = LifecycleManager([fqn])
    try:
        manager.wait_for_services(timeout=120)
        send = manager.change[fqn].call_async

        def answer_lost(request):
            send(request)       # the node gets the request ...
            return Future()     # ... and its answer never arrives
        manager.change[fqn].call_async = answer_lost
        t0 = time.monotonic()
        manager.transition(fqn, "configure", 60.0)
        assert time.monotonic() - t0 < 30.0
        assert manager._state_label(fqn) == "inactive"
    finally:
        manager.close()
        proc.send_signal(2)
        proc.wait(timeout=60)


def test_a_destroyed_node_leaves_the_ros_graph_with_its_lifecycle_services(rclpy_context):
    """rclpy's LifecycleNode keeps its state machine, and with it the node, in the graph after
    destroy_node; a later graph in the same namespace would meet that ghost."""
    import rclpy
    from rclpy.context import Context
    other = Context()
    rclpy.init(args=[], context=other)
    probe = rclpy.create_node("probe", namespace="/lc_ghost", context=rclpy_context)
    try:
        node = _node("commutation", other, "/lc_ghost")
        node.trigger_configure()

        def present():
            return ("commutation", "/lc_ghost") in probe.get_node_names_and_namespaces()

        end = time.monotonic() + 20
        while not present() and time.monotonic() < end:
            time.sleep(0.05)
        assert present()
        node.destroy_node()
        end = time.monotonic() + 20
        while present() and time.monotonic() < end:
            time.sleep(0.05)
        assert not present()
        assert not [n for n, _ in probe.get_service_names_and_types()
                    if n.startswith("/lc_ghost/commutation/")]
    finally:
        probe.destroy_node()
        rclpy.try_shutdown(context=other)


@pytest.mark.parametrize("topic, settings, external, readers", [
    ("traction_ref", {"traction": True}, (), ("speed_pi", "current_pi")),
    # a user's speed_pi need not read traction_ref (its anti-windup is ours only)
    ("traction_ref", {"traction": True}, ("speed_pi",), ("current_pi",)),
    ("current_ref", {"traction": True}, ("speed_pi",), ("traction",)),
    ("current_ref", {}, (), ("current_pi",)),
    ("duty", {}, ("commutation",), ("commutation",)),
    ("speed_ref", {}, ("driver",), ("speed_pi",)),
])
def test_activation_counts_the_readers_the_roles_need(topic, settings, external, readers):
    """A controller's activation waits for contract.readers under the run's settings and
    external roles (the rule of the plant's start handshake), plus the recorder."""
    from halfev_ros.nodes.ready import expected_readers, readers_of
    assert sorted(readers_of(topic, settings, external)) == sorted(readers)
    assert expected_readers(topic, 1, settings, external) == len(readers) + 1


def test_node_parameters_give_every_controller_the_external_roles():
    config = load_config("half_ev", {"traction": {"enabled": True}})
    params = node_parameters(config, Scenario.load("short_test"), external=("speed_pi",))
    for node in ("driver", "traction", "current_pi", "commutation"):
        assert params[node]["external_roles"] == ["speed_pi"]
