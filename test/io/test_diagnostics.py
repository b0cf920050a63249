# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The ROS-free part of ``/diagnostics`` and ``faults``: the level rule, the key-values."""

from halfev_ros.io import diagnostics as D


def test_names_and_hardware_ids_tell_vehicles_apart():
    assert D.status_name("/ev1/plant") == "halfev/ev1/plant"
    assert D.status_name("/plant") == "halfev/plant"
    assert D.node_of("halfev/ev1/plant") == "/ev1/plant"
    assert D.node_of("camera: driver") is None and D.node_of("halfevil/x") is None
    assert D.hardware_id("/ev1") == "/ev1" and D.hardware_id("/ev1/") == "/ev1"
    assert D.hardware_id("/") == "/" and D.hardware_id("") == "/"


def test_level_ok_warn_error_with_the_reason():
    assert D.status_level({"node": "/plant", "rejected": {}, "faults": []}) == (D.OK, "ok")
    level, text = D.status_level({"rejected": {"gates": 4}, "foreign": {"duty": 2},
                                  "lost": {"hall": 0}})
    assert level == D.WARN
    assert text == "inputs not used as sent: 4 'gates' rejected, 2 'duty' from a foreign publisher"
    # fail-safe ticks count after the start-up only (before the first gates they are expected)
    assert D.status_level({"failsafe_ticks": 7, "startup_failsafe_ticks": 7})[0] == D.OK
    level, text = D.status_level({"failsafe_ticks": 9, "startup_failsafe_ticks": 7})
    assert level == D.WARN and "2 fail-safe ticks" in text
    level, text = D.status_level({"active_faults": ["stuck", "sag"]})
    assert level == D.WARN and text == "2 active fault(s): stuck, sag"
    # overruns and held-back outputs are figures, not a degraded node
    assert D.status_level({"overrun_ticks": 30, "held_back": {"gates": 3}})[0] == D.OK
    # a failed node is ERROR whatever else, with its reason
    failure = "lockstep: no 'gates' message from node 'commutation' for tick 12 within 10 s"
    assert D.status_level({"rejected": {"gates": 1}}, failure) == (D.ERROR, failure)


def test_key_values_are_strings_and_read_back():
    payload = {"node": "/ev1/plant", "rejected": {"gates": 3}, "faults": ["a, b", "c"],
               "sim_time": 0.1 + 0.2, "tick": 3000, "active_faults": [], "ok": True,
               "latency_ms": {"mean": 0.25, "p99": 1.5}, "foreign_publishers":
               {"gates": ["/intruder", "/other"]}}
    pairs = D.key_values(payload)
    assert all(isinstance(k, str) and isinstance(v, str) for k, v in pairs)
    got = dict(pairs)
    assert got["rejected.gates"] == "3" and got["faults.1"] == "a, b" and got["faults.2"] == "c"
    assert got["latency_ms.p99"] == "1.5" and got["ok"] == "true"
    assert got["foreign_publishers.gates.2"] == "/other"
    assert "active_faults" not in got and float(got["sim_time"]) == 0.1 + 0.2   # exact
    back = D.unflatten(pairs)
    assert back["rejected"] == {"gates": 3} and back["faults"] == ["a, b", "c"]
    assert back["sim_time"] == 0.1 + 0.2 and back["tick"] == 3000
    assert back["latency_ms"] == {"mean": 0.25, "p99": 1.5}
    assert back["foreign_publishers"] == {"gates": ["/intruder", "/other"]}
    assert D.unflatten(pairs, numbers=False)["tick"] == "3000"


def test_numpy_scalars_are_written_as_numbers():
    import numpy as np
    got = dict(D.key_values({"x": np.float64(0.1) + np.float64(0.2), "n": np.int64(7),
                             "ok": np.bool_(False)}))
    assert got == {"x": "0.30000000000000004", "n": "7", "ok": "false"}


def test_no_list_is_cut_short():
    faults = [f"fault {i}" for i in range(250)]
    pairs = D.key_values({"faults": faults})
    assert len(pairs) == 250 and D.unflatten(pairs)["faults"] == faults


def test_fault_transitions_round_trip():
    item = {"t": 0.1 + 0.2, "x": 12.5, "state": "start", "name": "sag 1", "kind": "dc_sag",
            "source": "scenario", "at": 0.3, "duration": 0.05, "voltage": 150.0}
    level, suffix, message, values = D.fault_status(item)
    assert level == D.WARN and suffix == "faults/sag 1"
    assert message == "fault started: sag 1 (dc_sag) at t = 0.3000 s, x = 12.50 m"
    assert D.fault_event(values) == item
    end = dict(item, state="end", t=0.35)
    assert D.fault_status(end)[0] == D.OK
    assert D.fault_event([("state", "start"), ("name", "n")]) is None
    assert D.fault_event([("state", "start"), ("name", "7"), ("t", "x")]) is None
    # a name that reads as a number stays the name
    assert D.fault_event([("state", "end"), ("name", "7"), ("t", "1")])["name"] == "7"
    # a transition without time or position still gets its message
    assert "t = nan s" in D.fault_status({"state": "end", "name": "n", "kind": "road"})[2]
