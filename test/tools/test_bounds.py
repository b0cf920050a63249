# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Every input bounded before anything is allocated: YAML size and aliases, a sweep's point
count, durations, rates, cycle times, namespaces, ramps (issue 21 item 7).

Each refusal is one line on stderr naming the input, exit status 2, no traceback.
"""

import contextlib
import os
import signal
import subprocess
import textwrap
import tracemalloc
from pathlib import Path

import pytest
from conftest import tool as tool_path

from halfev_ros.config.params import ConfigError
from halfev_ros.config.scenario import Scenario
from halfev_ros.sim.sweep.spec import SpecError, load_spec, parse_spec

BIN = Path(tool_path("halfev-sim")).parent


def _bomb(levels=9):
    """A 'billion laughs' document: each level lists the one below ten times."""
    lines = ['lol0: &a0 "lol"']
    for i in range(1, levels + 1):
        lines.append(f"lol{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    return lines


def _cli(tool, *args, timeout=120):
    return subprocess.run([str(BIN / tool), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def _refused(proc, fragment):
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-2000:], proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert fragment in lines[0], lines[0]


def test_yaml_bomb_scenario_is_refused_small(tmp_path):
    """Nine levels of ten aliases (10**9 nodes from 1 kB): refused while it is composed, with
    a small peak of memory (the whole document is never built)."""
    path = tmp_path / "bomb.yaml"
    path.write_text("scenario:\n  name: bomb\n  source:\n"
                    + "".join(f"    {line}\n" for line in _bomb())
                    + "  segments:\n    - {duration: 1, hold: 1}\n")
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match="aliases expand it to more than"):
            Scenario.load(str(path))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 100e6, peak
    _refused(_cli("halfev-sim", "--scenario", path), f"{path}: YAML refused")


def test_yaml_bounds_of_every_reader(tmp_path):
    """A params file, a sweep spec and a --set value go through the same bounded loader; a
    document nested too deeply or too large is refused too; a plain file still loads."""
    bomb = "\n".join(_bomb(7)) + "\n"
    params = tmp_path / "params.yaml"
    params.write_text(bomb)
    _refused(_cli("halfev-sim", "--scenario", "short_test", "--duration", "0.01",
                  "--params", params), "YAML refused")
    spec = tmp_path / "spec.yaml"
    spec.write_text("base: {scenario: short_test}\n" + bomb)
    with pytest.raises(SpecError, match="YAML refused"):
        load_spec(str(spec))
    deep = tmp_path / "deep.yaml"
    deep.write_text("[" * 20000 + "]" * 20000 + "\n")
    with pytest.raises(ConfigError, match="YAML refused: nested too deeply"):
        Scenario.load(str(deep))
    big = tmp_path / "big.yaml"
    big.write_text("scenario:\n  description: '" + "x" * (9 * 1024 * 1024) + "'\n")
    with pytest.raises(ConfigError, match="YAML refused: larger than"):
        Scenario.load(str(big))
    _refused(_cli("halfev-sim", "--scenario", "short_test", "--duration", "0.01",
                  "--set", "speed_pi.kp=[1, 2"), "--set 'speed_pi.kp=[1, 2'")
    assert Scenario.load("paper_2022").duration == 72.0


def _spec(**blocks):
    return {"base": {"scenario": "short_test", "duration": 0.05}, **blocks}


def test_sweep_points_are_counted_before_anything_is_built():
    with pytest.raises(SpecError, match=r"random.n: 1000000000 points, more than the cap of "
                                        r"100000 \(raise it with --max-points"):
        parse_spec(_spec(random={"seed": 1, "n": 10**9, "axes": {"speed_pi.kp": [10, 50]}}))
    with pytest.raises(SpecError, match="grid.speed_pi.kp.num: 1000000000 points"):
        parse_spec(_spec(grid={"speed_pi.kp": {"start": 1, "stop": 2, "num": 10**9}}))
    grid = {"speed_pi.kp": {"start": 10, "stop": 50, "num": 1000},
            "speed_pi.ki": {"start": 100, "stop": 500, "num": 1000}}
    with pytest.raises(SpecError, match="the sweep: 1000000 points, more than the cap"):
        parse_spec(_spec(grid=grid))
    with pytest.raises(SpecError, match="the sweep: 200000 points"):   # grid x samples
        parse_spec(_spec(grid={"speed_pi.kp": [10, 20]},
                         random={"seed": 1, "n": 100000, "axes": {"speed_pi.ki": [1, 5]}}))
    assert parse_spec(_spec(grid=grid), max_points=10**6).point_count == 10**6


def test_sweep_cli_cap_and_interrupt(tmp_path):
    """halfev-sweep refuses a 1000 x 1000 grid at once; with --max-points raised it builds the
    points, and SIGINT stops it promptly (exit 130, one line)."""
    spec = tmp_path / "grid.yaml"
    spec.write_text(textwrap.dedent("""\
        base: {scenario: short_test, duration: 0.05}
        grid:
          speed_pi.kp: {start: 10, stop: 50, num: 1000}
          speed_pi.ki: {start: 100, stop: 500, num: 1000}
        """))
    _refused(_cli("halfev-sweep", spec, "--out", tmp_path / "out"), "more than the cap")
    _refused(_cli("halfev-sweep", spec, "--max-points", "0"), "--max-points")
    proc = subprocess.Popen([str(BIN / "halfev-sweep"), str(spec), "--out", str(tmp_path / "o"),
                             "--max-points", "1000000"], stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        # the point checks of 10**6 points take minutes: interrupt them once they started
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=8)
        assert proc.returncode is None, "the 10**6 points were built in 8 s: test too weak"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err, err


@pytest.mark.parametrize("args, fragment", [
    (["--duration", "1e9"], "--duration 1e+09 s is past the end of scenario 'short_test' "
                            "(1.5 s)"),
    (["--duration", "2"], "--duration 2 s is past the end of scenario"),
    (["--duration", "1e-9"], "--duration 1e-09 s is shorter than one speed-loop tick"),
])
def test_sim_duration_in_range(args, fragment):
    _refused(_cli("halfev-sim", "--scenario", "short_test", *args), fragment)


def _scenario(tmp_path, segment):
    path = tmp_path / "sc.yaml"
    path.write_text(f"scenario:\n  name: sc\n  segments:\n    - {segment}\n")
    return path


def test_scenario_times_in_range(tmp_path):
    """A ramp longer than its segment, a cycle of 1e308 s, a day-long segment: refused."""
    path = _scenario(tmp_path, "{duration: 2, ramp_kmh: [0, 50], ramp_time: 5}")
    with pytest.raises(ConfigError, match=r"segment 1: ramp_time 5 s is longer than the "
                                          r"segment \(2 s\)"):
        Scenario.load(str(path))
    cycle = tmp_path / "far.csv"
    cycle.write_text("time_s,speed_mps\n0,0\n1e308,1\n")
    path = _scenario(tmp_path, f"{{cycle: {cycle}}}")
    _refused(_cli("halfev-sim", "--scenario", path),
             f"segment 1: cycle '{cycle}' spans 1e+308 s, more than the 86400 s")
    path = _scenario(tmp_path, "{duration: 1000000, hold: 1.0}")
    with pytest.raises(ConfigError, match="duration 1e[+]06 s, more than the 86400 s"):
        Scenario.load(str(path))


@pytest.mark.parametrize("args, fragment", [
    (["--duration", "1e9"], "--duration 1e+09 s is past the end of scenario"),
    (["--duration", "1e-9"], "shorter than one speed-loop tick"),
    (["--namespace", "n" * 300], "(300 characters): at most 100 characters"),
    (["--mode", "paced", "--rate", "1e-9"], "--rate must be within 0.001 and 1000"),
    (["--mode", "paced", "--rate", "1e9"], "--rate must be within 0.001 and 1000"),
])
def test_launch_ranges(args, fragment):
    """halfev-launch refuses before it starts a node (no graph, no ROS domain used)."""
    _refused(_cli("halfev-launch", "--scenario", "short_test", *args), fragment)


def test_soak_rate_in_range():
    _refused(_cli("halfev-soak", "--rate", "1e-9", "--duration", "1"), "--rate must be within")


def test_no_scenario_of_the_package_is_refused():
    from halfev_ros.resources import config_dir, known_names
    names = known_names(config_dir("scenarios"), ".yaml")
    assert names
    for name in names:
        assert Scenario.load(name).duration > 0
    assert os.path.isdir(config_dir("scenarios"))
