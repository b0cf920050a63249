# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The node graph over real ROS 2 topics: contract, tracking, determinism, equivalence.

Every run here is in lockstep, so the expectations are exact: the graph must
reproduce the offline runner (the same compiled functions called on the same
values in the same order) bit for bit.
"""

import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from halfev_ros import contract
from halfev_ros.config.params import load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.inprocess import InProcessGraph
from halfev_ros.graph.inputs import inputs_from_bag
from halfev_ros.graph.params import node_parameters, recorder_parameters
from halfev_ros.io import bag
from halfev_ros.model.plant.inverter import SHOOT_THROUGH_MARGIN
from halfev_ros.sim import runner as sim

pytestmark = pytest.mark.graph  # every test here starts ROS nodes or processes


def _run_graph(tmp_path, rclpy_context, scenario="short_test", duration=0.2, namespaces=("/",),
               overrides=None, name="bag", tap_recording=True):
    sc = Scenario.load(scenario)
    cfg = load_config(sc.vehicle, overrides)
    vehicles = [(ns, node_parameters(cfg, sc, duration=duration, record=True,
                                     publish_clock=(i == 0)))
                for i, ns in enumerate(namespaces)]
    outs = [str(tmp_path / f"{name}_{i}") for i in range(len(namespaces))]
    recs = [(ns, recorder_parameters(cfg, sc, out))
            for ns, out in zip(namespaces, outs, strict=True)]
    graph = InProcessGraph(vehicles, recs, context=rclpy_context, tap_recording=tap_recording)
    try:
        if tap_recording:   # no reliable DDS reader of the recorder on a tick topic of ours
            from rclpy.qos import ReliabilityPolicy
            for rec in graph.recorders:
                read = {sub.topic_name for sub in rec.subscriptions
                        if sub.qos_profile.reliability == ReliabilityPolicy.RELIABLE}
                assert not read & set(rec.tapped) and "/clock" in rec.tapped, read
        failed = graph.spin(wall_limit=240)
        assert not failed, [n.failure for n in failed]
        stats = [r.stats() for r in graph.recorders]
    finally:
        graph.shutdown()
    return sc, cfg, outs, stats


@pytest.fixture(scope="module")
def offline_short():
    sc = Scenario.load("short_test")
    cfg = load_config("half_ev")
    return sim.run(cfg, sc, duration=0.2)


def _topic(ns, name):
    return name if name.startswith("/") else f"{ns.rstrip('/')}/{name}"


def _assert_equal_to_offline(out, ns, res):
    pairs = (("phase_currents", res.currents), ("duty", res.duty), ("gates", res.gates),
             ("plant_state", res.published_state), ("current_ref", res.current_ref),
             ("speed_ref", res.speed_ref))
    for name, ref in pairs:
        got = bag.read_arrays(out, _topic(ns, name)).data
        assert got.shape == ref.shape, name
        # bit for bit: the same compiled code on the same inputs in the same order
        assert np.array_equal(got, ref), f"{name} differs from the offline runner"
    h = bag.read_arrays(out, _topic(ns, "hall")).data.astype(int)
    assert np.array_equal(h[:, 0] * 4 + h[:, 1] * 2 + h[:, 2], res.hall)


def test_graph_contract_tracking_and_equivalence(tmp_path, rclpy_context, offline_short):
    sc, cfg, (out,), (stats,) = _run_graph(tmp_path, rclpy_context)
    res = offline_short
    n_cur, n_speed = res.currents.shape[0], res.state.shape[0]
    types = bag.topic_types(out)
    for t in contract.TOPICS:
        name = _topic("/", t.name)
        assert types[name] == t.type, name
        expected = n_cur if contract.TICK_LOOP[t.name] == "current" else n_speed
        expected += t.name == "plant_state"   # and the end of the run's row
        assert stats[name]["received"] == stats[name]["written"] == expected, name
    # the recorder's counts, in the bag as it closed it: the messages each producer
    # published, counted by their sequence numbers, against the bag's own
    recorded = bag.recording_counts(out)
    summary, f = bag.read_summary(out)
    f.close()
    in_bag = {c.topic: summary.statistics.channel_message_counts.get(c.id, 0)
              for c in summary.channels.values()}
    for t in contract.TOPICS:
        name = _topic("/", t.name)
        expected = n_cur if contract.TICK_LOOP[t.name] == "current" else n_speed
        expected += t.name == "plant_state"
        assert in_bag[name] == expected, name
        assert recorded[name] == {"received": expected, "written": expected,
                                  "published": expected}, name
    # value ranges of the contract
    hall = bag.read_arrays(out, "/hall").data
    assert set(np.unique(hall)) <= {0, 1}
    codes = hall[:, 0] * 4 + hall[:, 1] * 2 + hall[:, 2]
    assert not np.any((codes == 0) | (codes == 7))
    duty = bag.read_arrays(out, "/duty").data
    assert np.all(np.abs(duty) <= 1.0)
    gates = bag.read_arrays(out, "/gates").data
    assert gates.shape[1] == 6 and np.all((gates >= 0) & (gates <= 1))
    assert np.all(gates[:, :3] + gates[:, 3:] <= 1.0 + SHOOT_THROUGH_MARGIN)  # no shoot-through
    state = bag.read_arrays(out, "/plant_state")
    assert state.labels == contract.PLANT_STATE_LABELS
    # log times follow the ticks exactly
    assert np.array_equal(bag.read_arrays(out, "/hall").time_ns, np.arange(n_cur) * 100_000)
    clock = bag.read_arrays(out, "/clock")
    assert np.array_equal(clock.time_ns, np.arange(n_speed) * 1_000_000)
    # speed tracking during the hold: within 0.2 km/h of the 60 km/h reference
    v = state.data[:-1, contract.PLANT_STATE_LABELS.index("vehicle_speed")]   # the ticks'
    ref = bag.read_arrays(out, "/speed_ref").data
    assert state.time_ns[-1] == n_speed * 1_000_000   # the last row: the end of the run
    assert np.max(np.abs(v - ref)) * 3.6 < 0.2
    _assert_equal_to_offline(out, "/", res)
    # JointState and BatteryState carry the sim time and the documented fields
    msgs = list(bag.read_messages(out, topics=["/wheel_state", "/dc_bus"]))
    js = [(t_ns, m) for topic, _, t_ns, m in msgs if topic == "/wheel_state"]
    assert len(js) == n_speed
    column = contract.PLANT_STATE_LABELS.index
    k = 5   # speed-loop tick 5: 5 ms of sim time
    t_ns, m = js[k]
    assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t_ns == 5_000_000
    assert list(m.name) == ["front_wheel"]
    assert m.velocity[0] == pytest.approx(state.data[k, column("wheel_speed")], abs=0)
    assert m.effort[0] == state.data[k, column("motor_torque")]
    k = 10  # speed-loop tick 10
    bus = [m for topic, _, _, m in msgs if topic == "/dc_bus"][k]
    assert bus.voltage == 300.0
    # BatteryState fields are float32; current < 0 while the motor draws power
    assert bus.current == -np.float32(state.data[k, column("dc_current")]) < 0
    assert (bus.power_supply_status, bus.header.frame_id) == (2, "base_link")
    _assert_messages_equal_offline_bag(out, "/", res, tmp_path / "offline")


def _assert_messages_equal_offline_bag(out, ns, res, offline_dir):
    """dc_bus and odom of the graph are the offline bag's messages byte for byte."""
    from halfev_ros.sim import bag as offline_bag
    offline_bag.write_bag(res, offline_dir, namespace=ns)
    names = [_topic(ns, "dc_bus"), _topic(ns, "odom")]
    graph = list(bag.read_raw(out, names))
    offline = list(bag.read_raw(offline_dir, names))
    assert len(graph) == len(offline) == 2 * len(res.t)
    for (topic, _, t_ns, data), ref in zip(graph, offline, strict=False):
        assert (topic, t_ns, bytes(data)) == (ref[0], ref[2], bytes(ref[3])), (topic, t_ns)


def test_two_runs_identical_and_two_vehicles_do_not_cross_talk(tmp_path, rclpy_context,
                                                               offline_short):
    # two vehicles in one graph: if any message leaked between namespaces the
    # pairing by order would break and the data would differ from the offline run
    _, _, outs, _ = _run_graph(tmp_path, rclpy_context, namespaces=("/car1", "/car2"))
    for ns, out in zip(("/car1", "/car2"), outs, strict=False):
        _assert_equal_to_offline(out, ns, offline_short)
        # the frame ids carry the namespace (car1/odom, car1/base_link)
        _assert_messages_equal_offline_bag(out, ns, offline_short, tmp_path / f"offline{ns}")
    # the recorded bag read by rosbags: sign, status, frames, odometry against the speed
    from msgchecks import check_dc_bus, check_odometry, rosbags_messages
    state = bag.read_arrays(outs[0], "/car1/plant_state")
    # the ticks' rows (the last plant_state row is the end of the run, no sensor message)
    column = {label: state.data[:-1, i] for i, label in enumerate(state.labels)}
    msgs = rosbags_messages(outs[0], ["/car1/dc_bus", "/car1/odom"])
    for topic in msgs:
        assert [t for t, _ in msgs[topic]] == state.time_ns[:-1].tolist(), topic
    check_dc_bus([m for _, m in msgs["/car1/dc_bus"]], column["dc_current"], "car1/base_link")
    check_odometry([m for _, m in msgs["/car1/odom"]], column["position"],
                   column["vehicle_speed"], "car1/")
    assert "/clock" in bag.topic_types(outs[0])


def _per_topic(out):
    """{topic: [(log time, bytes)]} of a bag, in its order."""
    got = {}
    for topic, _, t_ns, data in bag.read_raw(out):
        got.setdefault(topic, []).append((t_ns, bytes(data)))
    return got


def test_recording_from_the_publish_calls_equals_recording_through_dds(tmp_path, rclpy_context):
    """In one process the recorders take our nodes' tick topics from their publish calls
    (nodes.tap); the bags of two vehicles are those of DDS readers, message for message,
    with the same counts (received, written, published) and metadata."""
    names = ("/tap1", "/tap2")
    _, _, tapped, stats = _run_graph(tmp_path, rclpy_context, duration=0.05, namespaces=names,
                                     name="tapped")
    _, _, dds, dds_stats = _run_graph(tmp_path, rclpy_context, duration=0.05, namespaces=names,
                                      name="dds", tap_recording=False)
    for ns, a, b, sa, sb in zip(names, tapped, dds, stats, dds_stats, strict=True):
        got, ref = _per_topic(a), _per_topic(b)
        assert sorted(got) == sorted(ref)
        for topic in ref:
            if topic in ("/diagnostics", "/parameter_events"):
                continue   # wall-clock stamps and levels: not a tick topic's bytes
            assert got[topic] == ref[topic], topic
        def ticks(counts):
            return {t: c for t, c in counts.items()
                    if t not in ("/diagnostics", "/parameter_events")}
        assert ticks(sa) == ticks(sb)
        assert len(got["/clock"]) == 50 and len(got[f"{ns}/hall"]) == 500
        assert bag.custom_data(a) == bag.custom_data(b)
        counts = bag.recording_counts(a)
        assert ticks(counts) == ticks(bag.recording_counts(b))
        assert counts[f"{ns}/hall"] == {"received": 500, "written": 500, "published": 500}


def test_runtime_parameter_validation(rclpy_context):
    from rclpy.parameter import Parameter

    from halfev_ros.nodes.speed_pi import SpeedPINode
    node = SpeedPINode(context=rclpy_context)
    node.trigger_configure()   # the PI exists from configure on
    try:
        res = node.set_parameters([Parameter("kp", value=-5.0)])[0]
        assert not res.successful and "kp" in res.reason and "-5.0" in res.reason
        res = node.set_parameters([Parameter("anti_windup", value="sometimes")])[0]
        assert not res.successful and "anti_windup" in res.reason
        res = node.set_parameters([Parameter("current_limit", value=0.0)])[0]
        assert not res.successful and "current_limit" in res.reason
        res = node.set_parameters([Parameter("wheel_radius", value=0.3)])[0]  # structural
        assert not res.successful
        res = node.set_parameters([Parameter("kp", value=30.0)])[0]
        assert res.successful and node.pi.p[0] == 30.0  # takes effect at the next tick
    finally:
        node.destroy_node()


def test_missing_node_stops_lockstep_start_with_its_name(rclpy_context):
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter

    from halfev_ros.nodes.plant import PlantNode
    # a namespace of its own: nodes of earlier graphs may linger in the DDS graph view
    node = PlantNode(namespace="/lonely_plant", context=rclpy_context, parameter_overrides=[
        Parameter("scenario", value="short_test"), Parameter("start_timeout", value=0.5)])
    node.bring_up()   # the start handshake runs from the first activation
    ex = EventsExecutor(context=rclpy_context)
    ex.add_node(node)
    try:
        for _ in range(50):
            ex.spin_until_future_complete(node.done, timeout_sec=0.1)
            if node.finished:
                break
        assert node.exit_code == 1
        assert "gates" in node.failure and "commutation" in node.failure
        assert "current_pi" in node.failure  # hall has no subscribers either
    finally:
        ex.remove_node(node)
        node.destroy_node()


def test_plant_waits_for_the_overlap_commutation_as_a_phase_currents_reader(rclpy_context):
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter

    from halfev_ros.nodes.plant import PlantNode
    node = PlantNode(namespace="/lonely_overlap", context=rclpy_context, parameter_overrides=[
        Parameter("scenario", value="short_test"), Parameter("start_timeout", value=0.3),
        Parameter("commutation_overlap", value=True)])
    node.bring_up()
    ex = EventsExecutor(context=rclpy_context)
    ex.add_node(node)
    try:
        assert ("phase_currents", 1, 2) in node.start.expected_edges()
        for _ in range(50):
            ex.spin_until_future_complete(node.done, timeout_sec=0.1)
            if node.finished:
                break
        assert node.exit_code == 1
        assert "/lonely_overlap/phase_currents (publishers 1/1 from plant, subscribers 0/2: " \
               "current_pi, commutation)" in node.failure, node.failure
    finally:
        ex.remove_node(node)
        node.destroy_node()


def _launch(args, env, timeout=240):
    return subprocess.run([sys.executable, "-m", "halfev_ros.tools.launch", *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_processes_mode_with_namespace_end_to_end(tmp_path, ros_env):
    out = tmp_path / "bag"
    r = _launch(["--scenario", "short_test", "--duration", "0.05", "--processes",
                 "--namespace", "car7", "--record", str(out), "--wall-limit", "200"], ros_env)
    assert r.returncode == 0, r.stderr[-3000:]
    hall = bag.read_arrays(str(out), "/car7/hall")
    assert hall.data.shape == (500, 3)
    assert bag.read_arrays(str(out), "/car7/gates").data.shape == (500, 6)
    # a plant started with -r __ns:=/car7 names its frames car7/...
    from msgchecks import check_dc_bus, check_odometry, rosbags_messages
    state = bag.read_arrays(str(out), "/car7/plant_state")
    # the ticks' rows; the last one is the end of the run (0.05 s)
    column = {label: state.data[:-1, i] for i, label in enumerate(state.labels)}
    msgs = rosbags_messages(out, ["/car7/dc_bus", "/car7/odom"])
    assert len(msgs["/car7/odom"]) == len(state.time_ns) - 1 == 50
    assert state.time_ns[-1] == 50_000_000
    check_dc_bus([m for _, m in msgs["/car7/dc_bus"]], column["dc_current"], "car7/base_link")
    check_odometry([m for _, m in msgs["/car7/odom"]], column["position"],
                   column["vehicle_speed"], "car7/")


def test_paced_mode_runs_and_reports(tmp_path, ros_env):
    r = _launch(["--scenario", "short_test", "--duration", "0.02", "--mode", "paced",
                 "--rate", "0.02", "--wall-limit", "120"], ros_env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "overrun ticks" in r.stdout + r.stderr


def test_launch_bad_input_is_a_clear_error(ros_env):
    r = _launch(["--scenario", "no_such_scenario"], ros_env, timeout=60)
    assert r.returncode == 2 and "no_such_scenario" in r.stderr and "Traceback" not in r.stderr
    r = _launch(["--scenario", "short_test", "--set", "plant.mass=-3"], ros_env, timeout=60)
    assert r.returncode == 2 and "mass" in r.stderr and "Traceback" not in r.stderr


def _ros2_run_path(node):
    """Resolve an executable the way ``ros2 run halfev_ros <node>`` does."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        path = os.path.join(get_package_prefix("halfev_ros"), "lib", "halfev_ros", node)
    except PackageNotFoundError:
        pytest.skip("halfev_ros is not installed in this environment (run `make test`)")
    assert os.access(path, os.X_OK), path
    return path


def test_ros2_run_executables_start_with_params(ros_env, rclpy_context):
    import time

    from halfev_ros.resources import config_dir
    params_file = os.path.join(config_dir(), "half_ev.yaml")
    exe = _ros2_run_path("current_pi")
    # rcl applies -p and --params-file in the order given (config/half_ev.yaml applies in
    # any namespace): -p after the file wins
    proc = subprocess.Popen([exe, "--ros-args", "-r", "__ns:=/runcheck", "--params-file",
                             params_file, "-p", "kp:=0.02"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        import rclpy
        probe = rclpy.create_node("probe", context=rclpy_context)
        seen = False
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not seen:
            seen = ("current_pi", "/runcheck") in probe.get_node_names_and_namespaces()
            time.sleep(0.2)
        assert seen, "current_pi did not appear in the graph"
        from rcl_interfaces.srv import GetParameters
        cli = probe.create_client(GetParameters, "/runcheck/current_pi/get_parameters")
        assert cli.wait_for_service(timeout_sec=30)
        fut = cli.call_async(GetParameters.Request(names=["kp", "ki"]))
        from rclpy.experimental import EventsExecutor
        ex = EventsExecutor(context=rclpy_context)
        ex.add_node(probe)
        ex.spin_until_future_complete(fut, timeout_sec=30)
        kp, ki = fut.result().values
        assert kp.double_value == 0.02      # -p after the params file wins
        assert ki.double_value == 8.0       # from config/half_ev.yaml
        ex.remove_node(probe)
        probe.destroy_node()
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err[-2000:]
    bad = subprocess.run([exe, "--ros-args", "-p", "duty_limit:=1.5"], env=ros_env,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "duty_limit" in bad.stderr and "Traceback" not in bad.stderr


def test_input_replay_reproduces_a_lockstep_log_and_tries_other_gains(tmp_path, rclpy_context):
    _, _, (first,), _ = _run_graph(tmp_path, rclpy_context, duration=0.1, name="first")

    def rerun(overrides, name):
        cfg, sc, _ = inputs_from_bag(first, overrides, ())
        out = str(tmp_path / name)
        veh = [("/", node_parameters(cfg, sc, duration=0.1, record=True, reference_bag=first))]
        graph = InProcessGraph(veh, [("/", recorder_parameters(cfg, sc, out))],
                                      context=rclpy_context)
        try:
            assert not graph.spin(wall_limit=120)
        finally:
            graph.shutdown()
        return out

    same = rerun(None, "same")
    def data(path, topic):
        return bag.read_arrays(path, topic).data

    for topic in ("/phase_currents", "/duty", "/gates", "/plant_state", "/speed_ref",
                  "/current_ref"):
        assert np.array_equal(data(first, topic), data(same, topic)), topic
    other = rerun({"speed_pi": {"kp": 30.0}}, "other")
    assert np.array_equal(data(first, "/speed_ref"), data(other, "/speed_ref"))
    assert not np.array_equal(bag.read_arrays(first, "/current_ref").data,
                              bag.read_arrays(other, "/current_ref").data)


SLOPE_HOLD = """scenario:
  name: slope_hold
  description: 80 km/h on a wet 3 degree slope (Vdc < 4E, the overlap law acts)
  vehicle: half_ev
  initial: {speed_kmh: 80.0}
  wind_kmh: 10.0
  road: wet
  slope_deg: 3.0
  segments:
    - {name: hold, duration: 1.0, road: wet, hold_kmh: 80.0, slope_deg: 3.0}
"""


def test_graph_equals_offline_with_overlapping_commutation(tmp_path, rclpy_context):
    """``commutation.overlap``: the commutation node reads phase_currents as a third lockstep
    input and runs the overlap law on them, as the offline runner does, bit for bit; the
    plant's start counts it as a reader; the law acts (gates off the six-step table)."""
    from halfev_ros.model.control.commutation import decode_gates
    path = tmp_path / "slope_hold.yaml"
    path.write_text(SLOPE_HOLD)
    overrides = {"commutation": {"overlap": True}}
    sc, cfg, (out,), _ = _run_graph(tmp_path, rclpy_context, scenario=str(path),
                                    duration=0.1, overrides=overrides)
    params = node_parameters(cfg, sc)
    assert params["plant"]["commutation_overlap"] is True
    assert params["commutation"]["phase_inductance"] == cfg["plant"]["phase_inductance"]
    assert contract.consumers("phase_currents", True) == ("current_pi", "commutation")
    res = sim.run(cfg, sc, duration=0.1)
    _assert_equal_to_offline(out, "/", res)
    table = np.zeros(6)
    acted = 0
    for code, u, g in zip(res.hall, res.duty, res.gates, strict=False):
        decode_gates(int(code), u, table)
        acted += not np.array_equal(table, g)
    assert acted > 50, acted   # measured: 85 ticks, at nearly every one of the 91 commutations
    default = sim.run(load_config("half_ev"), sc, duration=0.1)
    assert not np.array_equal(default.currents, res.currents)
