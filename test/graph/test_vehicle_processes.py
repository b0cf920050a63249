# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Several vehicles: each in a process of its own, each bag that of the vehicle alone.

``halfev-launch --vehicles 2`` runs each vehicle's graph in a child process; a vehicle's
recorded topics must be the ones the same vehicle records alone, bit for bit (``/clock`` is
the first vehicle's, in its bag only); a killed vehicle
process is named and stops the other one, whose bag is closed; Ctrl-C stops both.
"""

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from halfev_ros import contract
from halfev_ros.errors import EXIT_INTERRUPTED
from halfev_ros.io import bag
from halfev_ros.tools.launch.vehicles import one_process_reason

pytestmark = pytest.mark.graph  # every test here starts ROS nodes or processes

REPO = Path(__file__).resolve().parents[2]
CHILD = "halfev_ros.tools.launch.child"
SPLIT_LINE = "2 vehicles, each in a process of its own"
START_TIMEOUT = 180.0   # s until both vehicles tick
STOP_TIMEOUT = 60.0     # s for the launcher to end after the stop


def _launch(args, env, timeout=300):
    return subprocess.run([sys.executable, "-m", "halfev_ros.tools.launch", *args], env=env,
                          cwd=REPO, capture_output=True, text=True, timeout=timeout)


def _start(args, env):
    return subprocess.Popen([sys.executable, "-m", "halfev_ros.tools.launch", *args], env=env,
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def _vehicle_processes(proc):
    """{vehicle index: pid} of the launcher's vehicle processes (from /proc)."""
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (entry / "cmdline").read_bytes().decode().split("\0")
        except (OSError, IndexError, ValueError):
            continue   # gone meanwhile
        if ppid == proc.pid and CHILD in cmd:
            out[int(Path(cmd[cmd.index(CHILD) + 1]).stem.rsplit("_", 1)[1])] = int(entry.name)
    return out


def _mcap_size(path):
    files = list(Path(path).glob("*.mcap"))
    return files[0].stat().st_size if files else 0


def _wait_ticking(proc, out):
    """Until both vehicle processes run and both bags hold ticks."""
    deadline = time.monotonic() + START_TIMEOUT
    while not (len(_vehicle_processes(proc)) == 2
               and all(_mcap_size(out / car) > 64 * 1024 for car in ("car1", "car2"))):
        assert proc.poll() is None, f"ended before ticking: {proc.communicate()[1][-3000:]}"
        assert time.monotonic() < deadline, "the vehicles did not tick"
        time.sleep(0.2)


def _finish(proc):
    try:
        return proc.communicate(timeout=STOP_TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise AssertionError(f"the launcher did not end within {STOP_TIMEOUT} s") from None


def test_each_vehicle_runs_in_its_own_process_and_records_what_it_records_alone(tmp_path,
                                                                                 ros_env):
    two, alone = tmp_path / "two", tmp_path / "alone"
    common = ["--scenario", "short_test", "--duration", "0.05", "--quiet"]
    r2 = _launch([*common, "--vehicles", "2", "--record", str(two)], ros_env)
    assert r2.returncode == 0, r2.stderr[-3000:]
    assert SPLIT_LINE in r2.stdout, r2.stdout
    for car in ("/car1", "/car2"):
        assert f"{car} plant completed 0.050 s of sim time" in r2.stdout, r2.stdout
        assert f"{car} summary" in r2.stdout, r2.stdout
    r1 = _launch([*common, "--namespace", "car2", "--record", str(alone)], ros_env)
    assert r1.returncode == 0, r1.stderr[-3000:]
    assert "process of its own" not in r1.stdout
    compared = 0
    for topic in contract.TOPICS:
        if topic.name.startswith("/"):
            continue   # /clock: the first vehicle's
        name = f"/car2/{topic.name}"
        if name not in [t["name"] for t in bag.info(str(alone))["topics"]]:
            continue
        a = bag.read_payloads(str(two / "car2"), [name])[name]
        b = bag.read_payloads(str(alone), [name])[name]
        assert len(a.time_ns) == len(b.time_ns) > 0, name
        assert np.array_equal(a.time_ns, b.time_ns), name
        if a.rows is not None and b.rows is not None:   # the serialized messages, bit for bit
            assert np.array_equal(a.rows, b.rows), name
        else:
            assert a.blobs == b.blobs, name
        compared += 1
    assert compared >= 10
    # /clock is the first vehicle's: its bag has it whole, the second vehicle's none
    for car, expected in (("car1", [50]), ("car2", [])):
        clock = [t["count"] for t in bag.info(str(two / car))["topics"] if t["name"] == "/clock"]
        assert clock == expected, (car, clock)


def _run_and_stop(out, env, stop):
    """Launch two vehicles for 30 s recording into ``out``, call ``stop(proc)`` once both
    tick; returns (exit status, stderr)."""
    proc = _start(["--scenario", "paper_2022", "--duration", "30", "--vehicles", "2",
                   "--quiet", "--record", str(out)], env)
    try:
        _wait_ticking(proc, out)
        stop(proc)
        _, err = _finish(proc)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, err


def _plant_states(path):
    data = bag.info(str(path))   # a closed bag: summary and statistics
    assert data["duration_ns"] < 30e9
    return [t["count"] for t in data["topics"] if t["name"].endswith("/plant_state")][0]


def test_a_killed_vehicle_process_is_named_and_stops_the_other(tmp_path, ros_env):
    out = tmp_path / "bags"
    code, err = _run_and_stop(
        out, ros_env, lambda proc: os.kill(_vehicle_processes(proc)[0], signal.SIGKILL))
    assert code == 1, err[-3000:]
    assert "the process of vehicle /car1 was killed (SIGKILL)" in err, err[-3000:]
    assert "stopped /car2 after /car1 failed" in err, err[-3000:]
    assert _plant_states(out / "car2") > 0   # closed by its own process


def test_ctrl_c_stops_every_vehicle_and_closes_their_bags(tmp_path, ros_env):
    out = tmp_path / "bags"
    # the terminal's Ctrl-C: SIGINT to the launcher's process group
    code, err = _run_and_stop(out, ros_env, lambda proc: os.killpg(proc.pid, signal.SIGINT))
    assert code == EXIT_INTERRUPTED, err[-3000:]
    assert "Traceback" not in err and "failed" not in err, err[-3000:]
    for car in ("car1", "car2"):
        assert _plant_states(out / car) > 0


def _args(**options):
    values = dict(one_process=False, foxglove=None, external=None)
    values.update(options)
    return argparse.Namespace(**values)


TWO = [("/car1", {}), ("/car2", {})]


@pytest.mark.parametrize("options, changes, reason", [
    ({}, [], None),
    ({"one_process": True}, [], "--one-process"),
    ({"foxglove": "8765"}, [], "--foxglove"),
    ({"external": "speed_pi"}, [], "--external"),
    ({}, [{"node": "speed_pi"}], "recorded parameter changes"),
])
def test_what_keeps_several_vehicles_in_one_process(options, changes, reason):
    got = one_process_reason(_args(**options), TWO, changes)
    assert (got is None) if reason is None else (reason in got), got
    assert one_process_reason(_args(**options), TWO[:1], changes) == "one vehicle"
