# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A sweep's ``base.controller``: every point runs the user's Python law (halfev_ros.laws),
the spec refuses a law that does not load, and the point hash tells the law apart."""

import math
import sys

import pytest

from halfev_ros.sim import runner
from halfev_ros.sim.sweep.metrics import run_metrics
from halfev_ros.sim.sweep.point import FAILED, OK, PointTask, run_point
from halfev_ros.sim.sweep.points import build_points
from halfev_ros.sim.sweep.spec import SpecError, parse_spec

DURATION = 0.1
LAW = '''
class SlowPI:
    def reset(self, params):
        self.kp, self.ki = 0.5 * params["kp"], params["ki"]
        self.limit, self.dt, self.r = params["current_limit"], params["dt"], params["wheel_radius"]
        self.integral = params["initial_integral"]

    def step(self, inputs):
        e = (inputs["speed_ref"] - inputs["vehicle_speed"]) / self.r
        u = self.kp * e + self.integral
        if -self.limit < u < self.limit:
            self.integral += self.ki * e * self.dt
        return max(-self.limit, min(self.limit, u))


class LowDuty:
    """Six-step commutation at 90 % of the duty."""
    SECTORS = {4: (0, 1), 6: (0, 2), 2: (1, 2), 3: (1, 0), 1: (2, 0), 5: (2, 1)}

    def reset(self, params):
        pass

    def step(self, inputs):
        gates = [0.0] * 6
        u = 0.9 * inputs["duty"]
        if inputs["hall_code"] in self.SECTORS and u == u:
            high, low = self.SECTORS[inputs["hall_code"]]
            gates[high], gates[3 + high] = 0.5 * (1.0 + u), 0.5 * (1.0 - u)
            gates[low], gates[3 + low] = 0.5 * (1.0 - u), 0.5 * (1.0 + u)
        return gates


class Raises(LowDuty):
    def step(self, inputs):
        raise RuntimeError("sensor table missing")
'''


@pytest.fixture
def law_module(tmp_path, monkeypatch):
    (tmp_path / "sweep_law.py").write_text(LAW)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "sweep_law:SlowPI"
    sys.modules.pop("sweep_law", None)


def _spec(controller=None):
    base = {"scenario": "short_test", "duration": DURATION}
    if controller is not None:
        base["controller"] = controller
    return parse_spec({"base": base, "grid": {"speed_pi.ki": [300.0, 400.0]}})


def test_every_point_runs_the_law(law_module):
    spec = _spec(f"speed_pi={law_module}")
    assert spec.controller == f"speed_pi={law_module}"
    assert _spec({"speed_pi": law_module}).controller == f"speed_pi={law_module}"
    points = build_points(spec)
    plain = build_points(_spec())
    assert points[0].hash != plain[0].hash   # a resumed table never mixes the two
    import sweep_law
    for point in points:
        task = PointTask(point.hash, point.config, DURATION, ("mean_abs_speed_error_kmh",),
                         spec.settling_band_kmh, None, spec.controller)
        row = run_point(task, spec.scenario)
        assert row["status"] == OK, row["error"]
        res = runner.run(point.config, spec.scenario, DURATION, controller=sweep_law.SlowPI)
        want = run_metrics(res, spec.settling_band_kmh)["mean_abs_speed_error_kmh"]
        builtin = run_metrics(runner.run(point.config, spec.scenario, DURATION),
                              spec.settling_band_kmh)["mean_abs_speed_error_kmh"]
        assert row["mean_abs_speed_error_kmh"] == want != builtin
        assert math.isfinite(want)


def test_every_point_runs_laws_of_several_roles(law_module):
    mod = law_module.split(":")[0]
    text = f"speed_pi={mod}:SlowPI,commutation={mod}:LowDuty"
    spec = _spec({"speed_pi": f"{mod}:SlowPI", "commutation": f"{mod}:LowDuty"})
    assert spec.controller == text == _spec(text).controller
    import sweep_law
    metric = "mean_abs_speed_error_kmh"
    point = build_points(spec)[0]
    task = PointTask(point.hash, point.config, DURATION, (metric,), spec.settling_band_kmh,
                     None, spec.controller)
    row = run_point(task, spec.scenario)
    assert row["status"] == OK, row["error"]
    both = runner.run(point.config, spec.scenario, DURATION,
                      controller={"speed_pi": sweep_law.SlowPI, "commutation": sweep_law.LowDuty})
    one = runner.run(point.config, spec.scenario, DURATION, controller=sweep_law.SlowPI)
    want = run_metrics(both, spec.settling_band_kmh)[metric]
    assert row[metric] == want != run_metrics(one, spec.settling_band_kmh)[metric]
    # a law that fails: the point's row says so in one line, the sweep goes on
    bad = _spec(f"commutation={mod}:Raises")
    point = build_points(bad)[0]
    row = run_point(PointTask(point.hash, point.config, DURATION, (metric,),
                              bad.settling_band_kmh, None, bad.controller), bad.scenario)
    assert row["status"] == FAILED
    assert "controller Raises (role commutation) at current tick 0" in row["error"]
    assert "sensor table missing" in row["error"] and "\n" not in row["error"]


@pytest.mark.parametrize("value, says", [
    ("speed_pi=no_such_law_module:X", "cannot import 'no_such_law_module'"),
    ("speed=a.b:C", "role 'speed' cannot take"),
    ("speed_pi=sweep_law:SlowPI,speed_pi=sweep_law:SlowPI", "given twice"),
    ("speed_pi", "expected ROLE=pkg.module:Class"),
    (3, "expected speed_pi=pkg.module:Class"),
])
def test_a_controller_that_does_not_load_is_refused_before_any_run(value, says):
    with pytest.raises(SpecError, match="base.controller") as err:
        _spec(value)
    assert says in str(err.value)
