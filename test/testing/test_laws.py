# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Python laws in every role (driver, current_pi, commutation besides speed_pi, traction):
the laws of docs/testing.md give the built-in trajectory offline; graph (controller_node) and
offline (halfev_ros.sim.runner) give the same trajectory bit for bit; a law that raises or
answers garbage stops the run with one line, offline, in halfev-sim and in the graph."""

import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import tool

from halfev_ros.config.params import ConfigError
from halfev_ros.laws import LawError
from halfev_ros.sim import runner
from halfev_ros.testing import controller_node
from halfev_ros.testing.graphrun import load_inputs

DURATION = 0.2   # s of sim time: 200 speed ticks, 2000 current ticks
DOC = Path(__file__).resolve().parents[2] / "docs" / "testing.md"


def _doc_laws_source():
    """The python block of docs/testing.md that holds the example laws of every role."""
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    found = [b for b in blocks if "class SixStep" in b]
    assert len(found) == 1, "docs/testing.md: the block of the example laws"
    return found[0]


LAWS_SOURCE = _doc_laws_source()
assert "halfev_ros" not in LAWS_SOURCE   # written from the docs alone
DOC_LAWS = {}
exec(compile(LAWS_SOURCE, str(DOC), "exec"), DOC_LAWS)
CurrentPI, SixStep = DOC_LAWS["CurrentPI"], DOC_LAWS["SixStep"]
ShortTestDriver = DOC_LAWS["ShortTestDriver"]


class SoftCurrentPI(CurrentPI):
    """The documented current PI at half the run's proportional gain."""

    def reset(self, params):
        super().reset(params)
        self.kp *= 0.5


class LowDutySixStep(SixStep):
    """Six-step at 95 % of the duty; with the overlap law it reads the phase currents too."""

    def reset(self, params):
        self.overlap = params["overlap"]

    def step(self, inputs):
        assert ("phase_currents" in inputs) == self.overlap
        if self.overlap:
            assert len(inputs["phase_currents"]) == 3
        u = inputs["duty"]
        return super().step(dict(inputs, duty=0.95 * u))


class ScenarioDriver:
    """The scenario's reference 1 km/h lower, minus a trace of the wheel speed (the law
    reads its input)."""

    def reset(self, params):
        self.ref = params["speed_ref"]
        assert params["scenario"] == "short_test" and params["dt"] == 1e-3

    def step(self, inputs):
        (w,) = inputs["velocity"]
        assert len(inputs["position"]) == len(inputs["effort"]) == 1
        return self.ref(inputs["time"]) - 1.0 / 3.6 - 1e-6 * w


def test_the_docs_table_names_every_roles_inputs_and_output():
    from halfev_ros.laws import LAW_ROLES
    rows = {m.group(1): m.group(0) for m in re.finditer(r"^\| `(\w+)` \| (?:speed|current) \|.*$",
                                                          DOC.read_text(encoding="utf-8"), re.M)}
    assert set(rows) == set(LAW_ROLES)
    for role, spec in LAW_ROLES.items():
        cells = rows[role].split(" | ")
        assert cells[1] == spec["loop"], role
        for key in spec["inputs"]:
            assert f"`{key}`" in cells[3], (role, key)
        assert f"`{spec['output']}`" in cells[4], role


def _column(res, label):
    return res.published_state[:, list(res.labels).index(label)]


@pytest.mark.parametrize("scenario_name, laws, duration", [
    ("short_test", {"current_pi": CurrentPI}, DURATION),
    ("short_test", {"commutation": SixStep}, DURATION),
    ("short_test", {"driver": ShortTestDriver}, 0.7),   # into the ramp
    ("short_test", {"driver": ShortTestDriver, "current_pi": CurrentPI,
                    "commutation": SixStep}, DURATION),
    # a stuck and an invalid Hall code: the laws see what the faulted sensors report
    ("faults_demo", {"current_pi": CurrentPI, "commutation": SixStep}, 0.65),
], ids=["current_pi", "commutation", "driver", "three", "hall_faults"])
def test_the_documented_laws_give_the_builtin_trajectory(scenario_name, laws, duration):
    config, scenario = load_inputs(scenario_name)
    builtin = runner.run(config, scenario, duration)
    res = runner.run(config, scenario, duration, controller=laws)
    # an independent computation of the same laws: equal up to rounding (the driver's ramp
    # by another formula differs by an ulp, which the speed PI's feedforward d/dt amplifies)
    assert np.allclose(res.speed_ref, builtin.speed_ref, rtol=1e-14, atol=0.0)
    for name in ("current_ref", "duty", "gates", "currents", "state"):
        assert np.allclose(getattr(res, name), getattr(builtin, name), rtol=1e-9,
                           atol=1e-9), name
    assert np.array_equal(res.hall, builtin.hall)
    if "driver" in laws and duration > 0.5:
        assert res.speed_ref[-1] > res.speed_ref[0]   # the ramp was reached
    if scenario_name == "faults_demo":   # the invalid code opened every switch
        assert (res.hall == 0).any() and not res.gates[res.hall == 0].any()


def test_an_offline_law_is_run_and_the_compiled_path_stays_without_one():
    config, scenario = load_inputs("short_test")
    builtin = runner.run(config, scenario, DURATION)
    soft = runner.run(config, scenario, DURATION, controller={"current_pi": SoftCurrentPI})
    assert not np.array_equal(soft.duty, builtin.duty)
    low = runner.run(config, scenario, DURATION, controller={"commutation": LowDutySixStep})
    on = low.gates[low.gates > 0.0]
    assert not np.array_equal(low.gates, builtin.gates) and on.max() <= 0.975
    with pytest.raises(ConfigError, match="cannot take a Python law"):
        runner.run(config, scenario, DURATION, controller={"speed": SixStep})


GRAPH_CASES = [
    ("current_pi", {"current_pi": SoftCurrentPI}, None),
    ("commutation", {"commutation": LowDutySixStep}, None),
    ("driver", {"driver": ScenarioDriver}, None),
    # traction control: the current PI's reference is traction_ref
    ("current_pi_traction", {"current_pi": SoftCurrentPI},
     ["traction.enabled=true", "traction.target_slip=0.001"]),
    # the overlap law: the commutation reads phase_currents too
    ("commutation_overlap", {"commutation": LowDutySixStep}, ["commutation.overlap=true"]),
    ("several", {"driver": ScenarioDriver, "current_pi": SoftCurrentPI,
                 "commutation": LowDutySixStep}, None),
]


@pytest.mark.graph
@pytest.mark.parametrize("laws, sets", [c[1:] for c in GRAPH_CASES],
                         ids=[c[0] for c in GRAPH_CASES])
def test_graph_and_offline_give_the_same_trajectory(halfev_graph, laws, sets):
    config, scenario = load_inputs("short_test", set=sets)
    res = runner.run(config, scenario, DURATION, controller=laws)
    run = halfev_graph("short_test", set=sets, duration=DURATION,
                       nodes={role: controller_node(cls, role) for role, cls in laws.items()})
    assert run.exit_status == 0, run.failures
    # the same Python laws on the same values in the same order, the same compiled plant
    assert np.array_equal(run.topic("speed_ref")[1], res.speed_ref)
    assert np.array_equal(run.topic("current_ref")[1], res.current_ref)
    assert np.array_equal(run.topic("duty")[1], res.duty)
    assert np.array_equal(run.topic("gates")[1], res.gates)
    assert np.array_equal(run.topic("phase_currents")[1], res.currents)
    state = run.topic("plant_state")[1]
    for label in ("vehicle_speed", "wheel_speed", "dc_current"):
        assert np.array_equal(state[label], _column(res, label)), label
    if sets and "traction.enabled=true" in sets:
        assert np.array_equal(run.topic("traction_ref")[1], res.traction_ref)
    # the laws ran, not ours
    builtin = runner.run(config, scenario, DURATION)
    assert not np.array_equal(res.duty if "current_pi" in laws else res.gates,
                              builtin.duty if "current_pi" in laws else builtin.gates)
    if "driver" in laws:
        assert np.all(res.speed_ref < builtin.speed_ref)


# ---- a law that fails ---------------------------------------------------------------------
BAD_LAWS = '''
class RaisesInStep:
    def reset(self, params):
        self.n = 0

    def step(self, inputs):
        self.n += 1
        if self.n > 7:
            raise ZeroDivisionError("no current measured")
        return 0.5 * (1.0 + 0.0 * inputs["hall_code"])


class RaisesInReset:
    def reset(self, params):
        raise KeyError("no_such_gain")

    def step(self, inputs):
        return 0.0


class FiveGates:
    def reset(self, params):
        pass

    def step(self, inputs):
        return [0.0] * 5


class ShootThrough:
    def reset(self, params):
        pass

    def step(self, inputs):
        return [1.0, 0.0, 0.0, 1.0, 0.0, 0.0]


class NoneDriver:
    def reset(self, params):
        pass

    def step(self, inputs):
        return None


class TextDriver(NoneDriver):
    def step(self, inputs):
        return "16.7"


class NaNDriver(NoneDriver):
    def step(self, inputs):
        return float("nan")


class DutyTooLarge(NoneDriver):
    def step(self, inputs):
        return 1.5
'''
_bad = {}
exec(compile(BAD_LAWS, "bad_laws", "exec"), _bad)
# (role, law, what the one line says, the tick it names)
BAD_CASES = [
    ("current_pi", "RaisesInStep", "step() raised ZeroDivisionError: no current measured",
     "current tick 7 (t = 0.000700 s)"),
    ("commutation", "RaisesInReset", "reset() raised KeyError: 'no_such_gain'", None),
    ("commutation", "FiveGates", "step() returned [0.0, 0.0, 0.0, 0.0, 0.0]; the role expects "
     "gates: 6", "current tick 0 (t = 0.000000 s)"),
    ("commutation", "ShootThrough", "upper + lower <= 1", "current tick 0"),
    ("driver", "NoneDriver", "step() returned None; the role expects a finite number, "
     "speed_ref", "speed tick 0 (t = 0.000000 s)"),
    ("driver", "TextDriver", "step() returned '16.7'", "speed tick 0"),
    ("driver", "NaNDriver", "step() returned nan", "speed tick 0"),
    ("current_pi", "DutyTooLarge", "step() returned 1.5; the role expects duty: a number in "
     "[-1, 1], or NaN", "current tick 0"),
]


def _check_line(line, role, name, says, tick):
    assert f"controller {name} (role {role})" in line, line
    assert says in line, line
    if tick is not None:
        assert f"at {tick}" in line, line


@pytest.mark.parametrize("role, name, says, tick", BAD_CASES, ids=[c[1] for c in BAD_CASES])
def test_a_failing_law_stops_the_offline_run_with_one_line(role, name, says, tick):
    config, scenario = load_inputs("short_test")
    with pytest.raises(LawError) as err:
        runner.run(config, scenario, DURATION, controller={role: _bad[name]})
    assert err.value.exit_code == 1
    assert "\n" not in str(err.value)
    _check_line(str(err.value), role, name, says, tick)


@pytest.mark.graph
@pytest.mark.parametrize("role, name, says, tick",
                         [c for c in BAD_CASES if c[1] in ("RaisesInStep", "RaisesInReset",
                                                           "FiveGates", "NoneDriver")],
                         ids=["RaisesInStep", "RaisesInReset", "FiveGates", "NoneDriver"])
def test_a_failing_law_fails_its_node_and_stops_the_graph(halfev_graph, role, name, says,
                                                         tick):
    run = halfev_graph("short_test", duration=DURATION,
                       nodes={role: controller_node(_bad[name], role)},
                       input_timeout=120.0)   # the stop is the law's, not a reader's timeout
    assert run.exit_status == 1
    assert len(run.failures) == 1, run.failures
    line = run.failures[0]
    assert line.startswith(f"node /{role} failed: controller {name}"), line
    _check_line(line, role, name, says, tick)
    assert run.sim_time < DURATION   # stopped at the law's failure


def _sim(args, env, timeout=300):
    return subprocess.run([tool("halfev-sim"),
                           "--scenario", "short_test", *args], env=env, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture
def law_env(tmp_path):
    (tmp_path / "my_laws.py").write_text(LAWS_SOURCE + "\n" + BAD_LAWS + '''

class SoftCurrentPI(CurrentPI):
    def reset(self, params):
        super().reset(params)
        self.kp *= 0.5
''')
    return dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(tmp_path)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))


def test_halfev_sim_runs_laws_of_several_roles(tmp_path, law_env):
    out = tmp_path / "out"
    proc = _sim(["--duration", str(DURATION), "--format", "npz", "--current-signals",
                 "--out", str(out),
                 "--controller", "current_pi=my_laws:SoftCurrentPI,commutation=my_laws:SixStep",
                 "--controller", "driver=my_laws:ShortTestDriver"], law_env)
    assert proc.returncode == 0, proc.stderr
    saved = np.load(out / "trajectory.npz")
    config, scenario = load_inputs("short_test")
    res = runner.run(config, scenario, DURATION, controller={
        "current_pi": SoftCurrentPI, "commutation": SixStep, "driver": ShortTestDriver})
    assert np.array_equal(saved["duty"], res.duty)
    assert np.array_equal(saved["plant_state"], res.state)
    proc = _sim(["--duration", "0.01", "--controller", "driver=my_laws:NoneDriver",
                 "--controller", "driver=my_laws:ShortTestDriver"], law_env, 120)
    assert proc.returncode == 2 and "role driver is given twice" in proc.stderr, proc.stderr


@pytest.mark.parametrize("role, name, says, tick",
                         [c for c in BAD_CASES if c[1] in ("RaisesInStep", "RaisesInReset",
                                                           "FiveGates", "TextDriver")],
                         ids=["RaisesInStep", "RaisesInReset", "FiveGates", "TextDriver"])
def test_halfev_sim_prints_one_line_for_a_failing_law(tmp_path, law_env, role, name, says,
                                                       tick):
    out = tmp_path / "out"
    proc = _sim(["--duration", str(DURATION), "--out", str(out), "--controller",
                 f"{role}=my_laws:{name}"], law_env)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith(f"halfev-sim: controller {name} (role {role})"), lines
    _check_line(lines[0], role, name, says, tick)
    assert not out.exists() or not any(p.name in ("trajectory.npz", "summary.json")
                                       for p in out.iterdir())   # nothing half-written
