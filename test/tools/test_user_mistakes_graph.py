# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""User mistakes with the graph tools and nodes: each is refused with exit status 2 and one
line that names the bad thing, never a traceback.

One row per mistake: the command (a tool's or a node's module, run as a user runs it) and
a fragment of the message. The rows stop before any graph starts (the argument and
parameter checks come first), so each takes about a second.
"""

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.graph  # every test here starts ROS nodes or processes

REPO = Path(__file__).resolve().parents[2]
SAMPLE_BAG = str(REPO / "bags" / "paper_2022_sample")
LAUNCH = ("halfev_ros.tools.launch",)
SIM = ("halfev_ros.tools.sim",)
REPLAY_TOOL = ("halfev_ros.tools.replay",)
TIMEOUT = 120  # s per command: a node may compile its kernels first

# (id, module, argv, fragment of the message)
MISTAKES = [
    ("rate-without-paced", LAUNCH, ["--rate", "2"], "--rate applies to --mode paced only"),
    ("rate-not-positive", LAUNCH, ["--mode", "paced", "--rate", "-2"], "--rate must be"),
    ("vehicles-zero", LAUNCH, ["--vehicles", "0"], "--vehicles must be >= 1"),
    ("vehicles-and-namespace", LAUNCH, ["--namespace", "car1", "--vehicles", "2"],
     "either --vehicles or --namespace"),
    ("namespace-bad-name", LAUNCH, ["--namespace", "bad name"], "'bad name': not a ROS namespace"),
    ("namespace-twice", LAUNCH, ["--namespace", "car1", "--namespace", "/car1"],
     "'/car1' is given twice"),
    ("negative-duration-value", LAUNCH, ["--duration", "-1e-3"], "--duration must be"),
    ("duration-range-as-value", SIM, ["--duration", "-5:-1"], "invalid float value: '-5:-1'"),
    ("inputs-from-missing", LAUNCH, ["--inputs-from", "/nonexistent/bag"], "does not exist"),
    ("inputs-from-sample-bag", LAUNCH, ["--inputs-from", SAMPLE_BAG],
     "not one per speed-loop tick"),
    ("inputs-from-and-vehicle", LAUNCH,
     ["--inputs-from", SAMPLE_BAG, "--vehicle", "three_wheeler"], "--vehicle does not apply"),
    ("scenario-on-other-layout", LAUNCH,
     ["--scenario", "short_test", "--vehicle", "bldc_drive_paper2"],
     "made for vehicle 'half_ev' (layout half_ev)"),
    ("sim-scenario-on-other-layout", SIM,
     ["--scenario", "short_test", "--vehicle", "three_wheeler", "--duration", "0.01"],
     "layout three_wheeler"),
    ("sim-out-is-a-file", SIM, ["--scenario", "short_test", "--duration", "0.01",
                                "--out", "/etc/passwd"], "--out '/etc/passwd'"),
    ("replay-offset-past-end", REPLAY_TOOL, [SAMPLE_BAG, "--start-offset", "100"],
     "past the end of bag"),
    ("replay-missing-bag", REPLAY_TOOL, ["/nonexistent/bag"], "does not exist"),
    ("node-unknown-parameter", ("halfev_ros.nodes.current_pi",),
     ["--ros-args", "-p", "kpp:=1.0"], "unknown parameter(s) 'kpp' (did you mean 'kp'?)"),
]


@pytest.fixture(scope="module")
def offline_bag(tmp_path_factory):
    """A full recording of 0.05 s of short_test (halfev-sim's bag: scenario and parameters in
    its metadata, one speed_ref per speed-loop tick)."""
    from halfev_ros.tools import sim
    out = tmp_path_factory.mktemp("offline")
    assert sim.main(["--scenario", "short_test", "--duration", "0.05", "--out", str(out),
                     "--format", "mcap"]) == 0
    return str(out / "bag")


def test_inputs_from_names_the_recorded_scenario(offline_bag, ros_env):
    proc = _run(LAUNCH, ["--inputs-from", offline_bag, "--scenario", "paper_2022"], ros_env)
    _check_refused(proc, "holds scenario 'short_test'")


def test_inputs_from_refuses_a_longer_duration(offline_bag, ros_env):
    proc = _run(LAUNCH, ["--inputs-from", offline_bag, "--duration", "1"], ros_env)
    _check_refused(proc, "holds 0.050 s of references")


def test_inputs_from_reruns_the_recorded_length(offline_bag, ros_env):
    """Without --duration the re-run lasts as long as the recording, not the scenario's 1.5 s
    (the driver would run out of recorded references and fail)."""
    proc = _run(LAUNCH, ["--inputs-from", offline_bag, "--set", "speed_pi.kp=40",
                         "--wall-limit", "100"], ros_env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "plant completed 0.050 s of sim time" in proc.stdout, proc.stdout[-2000:]


def test_bag_info_of_a_multi_vehicle_record_names_the_bags(offline_bag, ros_env, tmp_path):
    """--record DIR with several vehicles writes DIR/<namespace>: halfev-bag info DIR says so."""
    import shutil
    for ns in ("car1", "car2"):
        shutil.copytree(offline_bag, tmp_path / "rec" / ns)
    proc = _run(("halfev_ros.tools.bag",), ["info", str(tmp_path / "rec")], ros_env)
    _check_refused(proc, f"it holds the bags {tmp_path / 'rec' / 'car1'}")


def _run(module, argv, env):
    return subprocess.run([sys.executable, "-m", *module, *argv], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=TIMEOUT)


def _check_refused(proc, fragment):
    err = proc.stderr
    tail = f"\n--- stdout:\n{proc.stdout[-2000:]}\n--- stderr:\n{err[-2000:]}"
    assert proc.returncode == 2, f"exit status {proc.returncode}, expected 2{tail}"
    assert "Traceback" not in err + proc.stdout, f"traceback{tail}"
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("[INFO]")]
    assert len(lines) == 1, f"expected one line on stderr{tail}"
    assert fragment in lines[0], f"message lacks {fragment!r}{tail}"


@pytest.mark.parametrize("module, argv, fragment",
                         [pytest.param(m, a, f, id=i) for i, m, a, f in MISTAKES])
def test_mistake_is_refused_in_one_line(module, argv, fragment, ros_env):
    _check_refused(_run(module, argv, ros_env), fragment)


def test_replay_node_takes_an_integer_rate(ros_env):
    """``-p rate:=2`` (an integer for a double) plays at rate 2 rather than failing; with a
    start offset past the end the refusal names the offset, so the rate was accepted."""
    proc = _run(("halfev_ros.nodes.replay",), ["--ros-args", "-p", f"bag:={SAMPLE_BAG}",
                                               "-p", "rate:=2", "-p", "start_offset:=100.0"],
                ros_env)
    _check_refused(proc, "start_offset 100 s is past the end")


@pytest.mark.parametrize("how", ["-p", "params-file"])
def test_plant_takes_an_empty_wait_for_ready(how, ros_env, tmp_path):
    """``wait_for_ready: []`` (as README advises, to wait for no controller) is an empty list,
    not an uninitialised parameter: the plant is built and goes on to the check of its
    start-up parameters, which refuses the misspelt one by name."""
    if how == "-p":
        args = ["--ros-args", "-p", "wait_for_ready:=[]", "-p", "integration_stepp:=1.0"]
    else:
        path = tmp_path / "plant.yaml"
        path.write_text("/plant:\n  ros__parameters:\n    wait_for_ready: []\n"
                        "    integration_stepp: 1.0\n", encoding="utf-8")
        args = ["--ros-args", "--params-file", str(path)]
    proc = _run(("halfev_ros.nodes.plant",), args, ros_env)
    _check_refused(proc, "unknown parameter(s) 'integration_stepp'")
