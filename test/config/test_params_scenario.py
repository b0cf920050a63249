# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Parameter and scenario files: validation errors name the file and the key.

Each bad file is written to a temporary directory from the reference vehicle
file with one change, so the message can be checked for that file's path and
the offending key.
"""

import copy
import math
from pathlib import Path

import pytest
import yaml

from halfev_ros.config.params import ConfigError, load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.tools import sim as sim_tool

REPO = Path(__file__).resolve().parents[2]
VEHICLE = yaml.safe_load((REPO / "config" / "half_ev.yaml").read_text(encoding="utf-8"))


def vehicle_file(tmp_path, change, name="car.yaml"):
    data = copy.deepcopy(VEHICLE)
    change(data)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return str(path)


def plant_set(key, value):
    def change(data):
        data["/**/plant"]["ros__parameters"][key] = value

    return change


# --- the reference files load ---------------------------------------------------------


def test_reference_vehicle_loads_with_file_values_and_defaults():
    cfg = load_config("half_ev")
    plant = cfg["plant"]
    assert plant["mass"] == 600.0 and plant["pole_pairs"] == 12
    assert plant["phase_inductance"] == 0.3e-3
    assert plant["wheel_radius"] == 0.28  # from the /** wildcard section
    assert cfg["speed_pi"]["wheel_radius"] == 0.28
    assert plant["rolling_velocity_eps"] == 0.05  # not in the file: the default
    assert cfg["speed_pi"]["kp"] == 60.0 and cfg["current_pi"]["ki"] == 8.0


def test_integer_is_accepted_for_a_float_parameter(tmp_path):
    cfg = load_config(vehicle_file(tmp_path, plant_set("mass", 700)))
    assert cfg["plant"]["mass"] == 700.0 and isinstance(cfg["plant"]["mass"], float)


def test_paper_scenario_timeline():
    sc = Scenario.load("paper_2022")
    assert sc.duration == pytest.approx(72.0)
    assert sc.initial_speed == pytest.approx(60 / 3.6)
    assert [s.start for s in sc.segments] == pytest.approx([0, 12, 24, 36, 48, 60])
    # mid-ramp of the first segment: 60 + 20*(4/8) = 70 km/h; after the ramp: 80 km/h
    assert sc.speed_ref(4.0) == pytest.approx(70 / 3.6, rel=1e-12)
    assert sc.speed_ref(10.0) == pytest.approx(80 / 3.6, rel=1e-12)
    assert sc.speed_ref(16.0) == pytest.approx(70 / 3.6, rel=1e-12)  # decelerating
    road, slope, wind, load = sc.environment(65.0)
    assert (road, load) == ("wet", 0.0)
    assert slope == pytest.approx(math.radians(3.0), rel=1e-12)
    assert wind == pytest.approx(10 / 3.6, rel=1e-12)
    assert sc.environment(5.0)[0] == "dry" and sc.environment(30.0)[0] == "wet"


# --- bad vehicle files ------------------------------------------------------------------


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("mass", "heavy", r"mass must be a number"),
        ("mass", True, r"mass must be a number"),
        ("mass", -600.0, r"mass must be > 0"),
        ("mass", 0.0, r"mass must be > 0"),
        ("pole_pairs", 12.5, r"pole_pairs must be an integer"),
        ("tire_model", "brush", r"tire_model must be one of"),
        ("inverter_mode", 3, r"inverter_mode must be a string"),
        ("rolling_resistance", 1.5, r"rolling_resistance must be <= 1.0"),
        ("cog_height", -0.1, r"cog_height must be >= 0.0"),
        ("dc_voltage", float("nan"), r"dc_voltage must be (a number|finite)"),
    ],
)
def test_bad_plant_value_names_file_and_key(tmp_path, key, value, match):
    path = vehicle_file(tmp_path, plant_set(key, value))
    with pytest.raises(ConfigError, match=match) as exc:
        load_config(path)
    assert path in str(exc.value)


def test_unknown_key_names_file_node_and_key(tmp_path):
    path = vehicle_file(tmp_path, plant_set("masss", 600.0))
    with pytest.raises(ConfigError, match=r"plant\.masss: unknown parameter") as exc:
        load_config(path)
    assert path in str(exc.value)


def test_unknown_key_in_wildcard_section(tmp_path):
    def change(data):
        data["/**"]["ros__parameters"]["current_loop_rat"] = 1000.0

    path = vehicle_file(tmp_path, change)
    with pytest.raises(ConfigError, match=r"current_loop_rat: unknown parameter") as exc:
        load_config(path)
    assert path in str(exc.value)


def test_key_of_another_node_in_a_node_section_is_rejected(tmp_path):
    # 'kp' belongs to speed_pi/current_pi; written under plant it has no effect at all.
    path = vehicle_file(tmp_path, plant_set("kp", 5.0))
    with pytest.raises(ConfigError, match=r"plant\.kp"):
        load_config(path)


def test_unknown_section_is_rejected(tmp_path):
    def change(data):
        data["speed_controller"] = {"ros__parameters": {"kp": 1.0}}

    path = vehicle_file(tmp_path, change)
    with pytest.raises(ConfigError, match=r"section 'speed_controller' names no node") as exc:
        load_config(path)
    assert path in str(exc.value)


@pytest.mark.parametrize("rates", [(10000.0, 3000.0), (10000.0, 20000.0), (10000.0, 1500.0)])
def test_rate_not_a_multiple_is_rejected(tmp_path, rates):
    def change(data):
        data["/**"]["ros__parameters"]["current_loop_rate"] = rates[0]
        data["/**"]["ros__parameters"]["speed_loop_rate"] = rates[1]

    path = vehicle_file(tmp_path, change)
    with pytest.raises(
        ConfigError, match=r"current_loop_rate .* integer multiple of\s+speed_loop_rate"
    ) as exc:
        load_config(path)
    assert path in str(exc.value)


def test_rate_with_fractional_nanosecond_period_is_rejected(tmp_path):
    def change(data):
        data["/**"]["ros__parameters"]["current_loop_rate"] = 30000.0  # 33333.3 ns
        data["/**"]["ros__parameters"]["speed_loop_rate"] = 1000.0

    with pytest.raises(ConfigError, match=r"whole number of\s+nanoseconds"):
        load_config(vehicle_file(tmp_path, change))


def test_integration_step_longer_than_a_tick_is_rejected():
    with pytest.raises(ConfigError, match=r"integration_step"):
        load_config("half_ev", {"plant": {"integration_step": 5e-4}})


@pytest.mark.parametrize(
    "text", ["plant: [unclosed\n", "plant:\n  ros__parameters: {mass: 600\n", "\tplant: 1\n"]
)
def test_malformed_yaml_names_the_file(tmp_path, text):
    path = tmp_path / "broken.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=r"malformed YAML") as exc:
        load_config(str(path))
    assert str(path) in str(exc.value)


def test_not_a_mapping_and_missing_files(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"list\.yaml: expected a mapping"):
        load_config(str(path))
    with pytest.raises(ConfigError, match=r"no such file"):
        load_config(str(tmp_path / "absent.yaml"))
    with pytest.raises(ConfigError, match=r"vehicle 'no_such_car': unknown"):
        load_config("no_such_car")
    with pytest.raises(ConfigError, match=r"params file .*extra\.yaml.*no such file"):
        load_config("half_ev", extra_files=[str(tmp_path / "extra.yaml")])


def test_override_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"speed_pi: current_limit must be > 0"):
        load_config("half_ev", {"speed_pi": {"current_limit": -5.0}})
    with pytest.raises(ConfigError, match=r"unknown node 'motor'"):
        load_config("half_ev", {"motor": {"kp": 1.0}})


# --- bad scenarios ------------------------------------------------------------------------

GOOD_SEGMENT = {"name": "a", "duration": 2.0, "ramp_kmh": [60.0, 70.0], "ramp_time": 1.0}


def scenario_file(tmp_path, segment_change=None, top_change=None, name="sc.yaml"):
    seg = dict(GOOD_SEGMENT)
    if segment_change:
        segment_change(seg)
    data = {
        "scenario": {
            "name": "t",
            "initial": {"speed_kmh": 60.0},
            "road": "dry",
            "segments": [dict(GOOD_SEGMENT), seg],
        }
    }
    if top_change:
        top_change(data["scenario"])
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return str(path)


def test_good_scenario_file_loads(tmp_path):
    sc = Scenario.load(scenario_file(tmp_path))
    assert sc.duration == pytest.approx(4.0)
    assert sc.speed_ref(2.5) == pytest.approx(65 / 3.6, rel=1e-12)


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda s: s.update(road="gravel"), r"segment 2: road must be one of .*'gravel'"),
        (lambda s: s.update(wheel="x"), r"segment 2: unknown key\(s\) \['wheel'\]"),
        (lambda s: s.update(duration=-1.0), r"segment 2: duration must be > 0"),
        (lambda s: s.update(duration="long"), r"segment 2: duration must be a finite number"),
        (lambda s: s.update(ramp_kmh=[60.0]), r"segment 2: ramp_kmh must be a list \[from, to\]"),
        (lambda s: s.update(ramp_kmh=[60.0, -5.0]), r"segment 2: ramp_kmh speeds must be >= 0"),
        (lambda s: s.update(hold_kmh=50.0), r"segment 2: give exactly one speed form"),
        (lambda s: s.update(slope_deg=50.0), r"segment 2: slope must be within"),
        (lambda s: s.update(cycle="no_such_cycle"), r"segment 2: give exactly one speed form"),
    ],
)
def test_bad_segment_names_file_and_key(tmp_path, change, match):
    path = scenario_file(tmp_path, segment_change=change)
    with pytest.raises(ConfigError, match=match) as exc:
        Scenario.load(path)
    assert path in str(exc.value)


def test_unknown_cycle_names_the_segment(tmp_path):
    def change(seg):
        for key in ("ramp_kmh", "ramp_time"):
            del seg[key]
        seg["cycle"] = "no_such_cycle"

    path = scenario_file(tmp_path, segment_change=change)
    with pytest.raises(ConfigError, match=r"segment 2: cycle 'no_such_cycle'") as exc:
        Scenario.load(path)
    assert path in str(exc.value)


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda s: s.update(road="gravel"), r"road must be one of .*'gravel'"),  # default for all
        (lambda s: s.update(speed_limit=3), r"scenario: unknown key\(s\) \['speed_limit'\]"),
        (lambda s: s.update(initial=60), r"scenario\.initial must be a mapping"),
        (lambda s: s.update(segments=[]), r"scenario\.segments must be a non-empty list"),
        (lambda s: s.update(wind_kmh="strong"), r"wind_kmh must be a finite number"),
    ],
)
def test_bad_scenario_top_level(tmp_path, change, match):
    path = scenario_file(tmp_path, top_change=change)
    with pytest.raises(ConfigError, match=match) as exc:
        Scenario.load(path)
    assert path in str(exc.value)


def test_malformed_scenario_yaml(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("scenario: {name: x, segments: [\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"malformed YAML") as exc:
        Scenario.load(str(path))
    assert str(path) in str(exc.value)
    with pytest.raises(ConfigError, match=r"scenario 'nope': unknown"):
        Scenario.load("nope")


def test_cli_reports_user_errors_without_traceback(tmp_path, capsys):
    path = scenario_file(tmp_path, segment_change=lambda s: s.update(road="gravel"))
    assert sim_tool.main(["--scenario", path]) == 2
    err = capsys.readouterr().err
    assert "road must be one of" in err and path in err
    assert "Traceback" not in err
    assert sim_tool.main(["--scenario", "short_test", "--set", "plant.mass=-3"]) == 2
    assert "mass must be > 0" in capsys.readouterr().err
