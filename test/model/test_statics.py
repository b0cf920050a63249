# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Tests of the three-wheeler statics (halfev_ros.model.statics) and its CLI."""

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from halfev_ros.model import statics
from halfev_ros.tools import statics as cli

# Paper 2 (Sateesh et al. 2017) vehicle.
M, G, L, L1, H = 300.0, 9.81, 2.6, 1.6, 0.8
L2 = L - L1
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _isolated_env(monkeypatch, tmp_path):
    # The CLI imports ament_index_python; keep any ROS tooling local and private.
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_HOME", str(tmp_path / "ros_home"))


# --- normal reactions ------------------------------------------------------

def test_level_reactions_paper_values_by_hand():
    # m g = 300 * 9.81 = 2943 N
    # Wf = m g l2 / L = 2943 * 1.0 / 2.6 = 1131.923 N
    # Wr = m g l1 / (2 L) = 2943 * 1.6 / 5.2 = 905.538 N (each rear wheel)
    # Wf + 2 Wr = 1131.923 + 1811.077 = 2943.000 N
    r = statics.normal_reactions(M, L, L1, H)
    assert r.front == pytest.approx(1131.923, abs=1e-3)
    assert r.rear == pytest.approx(905.538, abs=1e-3)
    assert r.total == pytest.approx(2943.0, abs=1e-9)
    wf, wr = r   # unpacks as (front, each rear)
    assert (wf, wr) == (r.front, r.rear)


def test_incline_reactions_paper_values_by_hand():
    # 10 deg facing uphill: cos = 0.984808, sin = 0.173648
    # Wf = 2943 * (1.0 * 0.984808 - 0.8 * 0.173648) / 2.6 = 2943 * 0.845889 / 2.6 = 957.48 N
    # Wr = 2943 * (1.6 * 0.984808 + 0.8 * 0.173648) / 5.2 = 2943 * 1.714612 / 5.2 = 970.40 N
    # sum = 957.48 + 2 * 970.40 = 2898.29 N = 2943 * cos(10 deg)
    r = statics.normal_reactions(M, L, L1, H, slope=math.radians(10.0), g=G)
    assert r.front == pytest.approx(957.48, abs=0.01)
    assert r.rear == pytest.approx(970.40, abs=0.01)
    assert r.total == pytest.approx(2898.29, abs=0.01)
    # Facing downhill the load moves onto the front wheel.
    d = statics.normal_reactions(M, L, L1, H, slope=math.radians(-10.0), g=G)
    assert d.front > 1131.923 > r.front
    assert d.rear < 905.538 < r.rear


def test_slope_zero_reduces_to_level_formula():
    r = statics.normal_reactions(M, L, L1, H, slope=0.0)
    assert r.front == pytest.approx(M * G * L2 / L, rel=1e-15)
    assert r.rear == pytest.approx(M * G * L1 / (2 * L), rel=1e-15)
    # Continuity: a tiny slope changes the reactions by a tiny amount.
    tiny = statics.normal_reactions(M, L, L1, H, slope=1e-9)
    assert tiny.front == pytest.approx(r.front, rel=1e-8)


@pytest.mark.parametrize("slope_deg", [-60.0, -30.0, -5.0, 0.0, 3.0, 15.0, 45.0, 51.0])
def test_sum_check_on_inclines(slope_deg):
    slope = math.radians(slope_deg)
    r = statics.normal_reactions(M, L, L1, H, slope=slope, g=G)
    assert r.total == pytest.approx(M * G * math.cos(slope), rel=1e-12)
    assert abs(statics.reaction_sum_residual(r, M, slope, G)) < 1e-9
    assert r.front >= 0.0 and r.rear >= 0.0


def test_reactions_match_independent_moment_balance():
    # Moment balance about the front contact line instead of the rear one.
    slope = math.radians(20.0)
    w = M * G
    rear_total = (w * math.cos(slope) * L1 + w * math.sin(slope) * H) / L
    r = statics.normal_reactions(M, L, L1, H, slope=slope, g=G)
    assert 2 * r.rear == pytest.approx(rear_total, rel=1e-12)


def test_zero_cog_height_has_no_load_transfer():
    slope = math.radians(25.0)
    level = statics.normal_reactions(M, L, L1, 0.0)
    r = statics.normal_reactions(M, L, L1, 0.0, slope=slope)
    assert r.front == pytest.approx(level.front * math.cos(slope), rel=1e-12)
    assert r.rear == pytest.approx(level.rear * math.cos(slope), rel=1e-12)


def test_tip_over_slope_and_beyond():
    up = statics.tip_over_slope(L, L1, H, "uphill")
    down = statics.tip_over_slope(L, L1, H, "downhill")
    assert math.tan(up) == pytest.approx(L2 / H)       # 1.0 / 0.8 = 1.25
    assert math.tan(down) == pytest.approx(L1 / H)     # 1.6 / 0.8 = 2.0
    at_tip = statics.normal_reactions(M, L, L1, H, slope=up)
    assert at_tip.front == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="tip-over.*front wheel"):
        statics.normal_reactions(M, L, L1, H, slope=up + 0.01)
    with pytest.raises(ValueError, match="tip-over.*rear wheels"):
        statics.normal_reactions(M, L, L1, H, slope=-(down + 0.01))


@pytest.mark.parametrize("kwargs, name", [
    (dict(mass=0.0), "mass"),
    (dict(mass=-300.0), "mass"),
    (dict(mass=float("nan")), "mass"),
    (dict(wheelbase=0.0), "wheelbase"),
    (dict(cog_to_front=0.0), "cog_to_front"),
    (dict(cog_to_front=2.6), "cog_to_front"),
    (dict(cog_height=-0.1), "cog_height"),
    (dict(slope=math.pi / 2), "slope"),
    (dict(g=0.0), "g"),
    (dict(mass="heavy"), "mass"),
])
def test_normal_reactions_rejects_bad_arguments(kwargs, name):
    args = dict(mass=M, wheelbase=L, cog_to_front=L1, cog_height=H)
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        statics.normal_reactions(**args)


# --- parking gradeability -------------------------------------------------

def test_gradeability_paper_values_by_hand():
    # f = 0.02 (paper), l1 1.6, l2 1.0, h 0.8, L 2.6:
    # rear:  tan t = 0.02 * 1.6 / (2.6 - 0.02 * 0.8) = 0.032 / 2.584 = 0.012384 -> 0.7095 deg
    # front: tan t = 0.02 * 1.0 / (2.6 + 0.02 * 0.8) = 0.020 / 2.616 = 0.007645 -> 0.4380 deg
    # all:   tan t = 0.02                                           -> 1.1458 deg
    expected = {"rear": (0.012384, 0.7095), "front": (0.007645, 0.4380), "all": (0.02, 1.1458)}
    for braking, (tan_t, deg) in expected.items():
        t = statics.max_parking_slope(0.02, L, L1, H, braking)
        assert math.tan(t) == pytest.approx(tan_t, abs=1e-6)
        assert math.degrees(t) == pytest.approx(deg, abs=1e-4)
        assert statics.grade_percent(t) == pytest.approx(100 * tan_t, abs=1e-4)


def _required_friction(slope, braking):
    """Friction the braked wheels need to hold the vehicle, from a linear solve.

    Unknowns x = [Wf, Wr, Ff, Fr] (front normal, each rear normal, front brake
    force, total rear brake force), equations: force balance along and normal
    to the road and moment balance about the CoG, plus "unbraked wheels carry
    no brake force". For all-wheel braking the force split is statically
    indeterminate; at the sliding limit every wheel is at f, so the resultant
    brake force is f times the total normal force.
    """
    w = M * G
    s, c = math.sin(slope), math.cos(slope)
    # Contacts relative to the CoG: front (l1, -h), rear (-l2, -h); moment
    # x * Fz - z * Fx for in-plane forces (Fx, Fz).
    rows = [
        [0.0, 0.0, 1.0, 1.0],            # Ff + Fr = m g sin t
        [1.0, 2.0, 0.0, 0.0],            # Wf + 2 Wr = m g cos t
        [L1, -2.0 * L2, H, H],           # moments about the CoG
    ]
    # Fourth equation: the unbraked wheels' brake force is zero. For "all",
    # only Ff + Fr enters the balances (both act at the road, h below the CoG),
    # so the normals do not depend on the split: fix Ff = 0 and use the
    # resultant, mu = |Ff + Fr| / (Wf + 2 Wr).
    rows.append([0.0, 0.0, 0.0, 1.0] if braking == "front" else [0.0, 0.0, 1.0, 0.0])
    rhs = [w * s, w * c, 0.0, 0.0]
    wf, wr, ff, fr = np.linalg.solve(np.array(rows), np.array(rhs))
    if braking == "rear":
        return abs(fr) / (2.0 * wr)
    if braking == "front":
        return abs(ff) / wf
    return abs(ff + fr) / (wf + 2.0 * wr)


@pytest.mark.parametrize("facing", ["uphill", "downhill"])
@pytest.mark.parametrize("braking", ["rear", "front", "all"])
@pytest.mark.parametrize("friction", [0.02, 0.1, 0.3, 0.6, 0.9])
def test_gradeability_formula_matches_numeric_balance(friction, braking, facing):
    sign = 1.0 if facing == "uphill" else -1.0
    tip = statics.tip_over_slope(L, L1, H, facing)
    # Required friction rises monotonically from 0 with the slope; find where
    # it equals the available friction.
    numeric = brentq(lambda t: _required_friction(sign * t, braking) - friction,
                     1e-9, tip - 1e-9, xtol=1e-14)
    formula = statics.max_parking_slope(friction, L, L1, H, braking, facing=facing)
    assert formula == pytest.approx(numeric, abs=1e-10)


def test_gradeability_ordering_and_downhill_symmetry():
    f = 0.6
    rear = statics.max_parking_slope(f, L, L1, H, "rear")
    front = statics.max_parking_slope(f, L, L1, H, "front")
    both = statics.max_parking_slope(f, L, L1, H, "all")
    # All-wheel braking holds the most; the rear axle carries more load (l1 > l2).
    assert front < rear < both
    # Facing downhill = uphill formulas with h -> -h.
    down_rear = statics.max_parking_slope(f, L, L1, H, "rear", facing="downhill")
    assert math.tan(down_rear) == pytest.approx(f * L1 / (L + f * H))
    down_front = statics.max_parking_slope(f, L, L1, H, "front", facing="downhill")
    assert math.tan(down_front) == pytest.approx(f * L2 / (L - f * H))
    assert statics.max_parking_slope(0.0, L, L1, H, "rear") == 0.0


@pytest.mark.parametrize("kwargs, pattern", [
    (dict(friction=-0.1), "friction"),
    (dict(friction=float("inf")), "friction"),
    (dict(wheelbase=-2.6), "wheelbase"),
    (dict(cog_to_front=3.0), "cog_to_front"),
    (dict(cog_height=-1.0), "cog_height"),
    (dict(braking="middle"), "braking"),
    (dict(facing="sideways"), "facing"),
    # L - f h = 2.6 - 4 * 0.8 < 0: the rear-braked vehicle never slides uphill.
    (dict(friction=4.0), "friction \\* cog_height must be < wheelbase.*never slide"),
    (dict(friction=3.25), "friction \\* cog_height"),   # exactly zero denominator
])
def test_max_parking_slope_rejects_bad_arguments(kwargs, pattern):
    args = dict(friction=0.5, wheelbase=L, cog_to_front=L1, cog_height=H, braking="rear")
    args.update(kwargs)
    with pytest.raises(ValueError, match=pattern):
        statics.max_parking_slope(**args)


def test_front_braking_downhill_denominator_checked():
    with pytest.raises(ValueError, match="front braking facing downhill"):
        statics.max_parking_slope(4.0, L, L1, H, "front", facing="downhill")
    # Front braking uphill has L + f h > 0 for any f.
    assert statics.max_parking_slope(4.0, L, L1, H, "front") > 0.0


def test_road_friction_table():
    by_key = {rf.key: rf for rf in statics.ROAD_FRICTION}
    assert set(by_key) >= {"dry_asphalt", "wet_asphalt", "gravel", "snow", "ice", "paper"}
    for rf in statics.ROAD_FRICTION:
        assert rf.low <= rf.friction <= rf.high, rf
        assert rf.source
    assert 0.8 <= by_key["dry_asphalt"].friction <= 1.0
    assert 0.5 <= by_key["wet_asphalt"].friction <= 0.7
    assert 0.2 <= by_key["snow"].friction <= 0.3
    assert by_key["ice"].friction == pytest.approx(0.1)
    assert by_key["paper"].friction == 0.02


# --- CLI ---------------------------------------------------------------------

def _write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


VEHICLE_YAML = """\
plant:
  ros__parameters:
    mass: {mass}
    cog_to_front: {l1}
    cog_to_rear: {l2}
    cog_height: {h}
    gravity: {g}
"""


def test_cli_text_output(capsys):
    assert cli.main(["--vehicle", "three_wheeler", "--slope", "10"]) == 0
    out = capsys.readouterr().out
    assert "three_wheeler.yaml" in out
    # Level and 10 deg reactions (hand values above), and the sum check.
    assert "1131.92" in out and "905.54" in out and "2943.00" in out
    assert "957.48" in out and "970.40" in out and "2898.29" in out
    # Gradeability at the paper's f = 0.02, uphill: 0.710, 0.438, 1.146 deg.
    lines = {line.split()[0]: line.split() for line in out.splitlines() if line.strip()}
    assert lines["rear"][1] == "0.710"
    assert lines["front"][1] == "0.438"
    assert lines["all"][1] == "1.146"
    assert "dry asphalt" in out and "ice" in out


def test_cli_json_output(capsys):
    assert cli.main(["--slope", "-12", "--friction", "0.8", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["vehicle"]["wheelbase"] == pytest.approx(2.6)
    level = doc["normal_reactions"]["level"]
    assert level["front_N"] == pytest.approx(M * G * L2 / L)
    assert level["rear_each_N"] == pytest.approx(M * G * L1 / (2 * L))
    sloped = doc["normal_reactions"]["slope"]
    t = math.radians(-12.0)
    assert sloped["slope_rad"] == pytest.approx(t)
    assert sloped["front_N"] == pytest.approx(M * G * (L2 * math.cos(t) - H * math.sin(t)) / L)
    assert abs(sloped["residual_N"]) < 1e-9
    g = doc["gradeability"]
    assert g["friction"] == 0.8
    rear_up = g["cases"]["rear"]["uphill"]
    assert math.tan(rear_up["slope_rad"]) == pytest.approx(0.8 * L1 / (L - 0.8 * H))
    assert rear_up["tips_first"] is False
    all_down = g["cases"]["all"]["downhill"]
    assert all_down["slope_deg"] == pytest.approx(math.degrees(math.atan(0.8)))
    ice = next(row for row in doc["typical_friction"] if row["key"] == "ice")
    ice_front = ice["uphill"]["front"]["slope_rad"]
    assert math.tan(ice_front) == pytest.approx(0.1 * L2 / (L + 0.1 * H))


def test_cli_vehicle_from_path_and_tipping(tmp_path, capsys):
    # A tall vehicle, L 2.0 m, h 2.0 m: the tip-over slope uphill has
    # tan t = l2 / h = 0.5. At f = 1.2 rear braking has L - f h = 2.0 - 2.4 < 0,
    # so it never slides, and all-wheel braking (tan t = 1.2) tips first.
    path = _write(tmp_path / "tall.yaml",
                  VEHICLE_YAML.format(mass=500, l1=1.0, l2=1.0, h=2.0, g=9.8))
    assert cli.main(["--vehicle", str(path), "--slope", "0", "--friction", "1.2", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["vehicle"]["name"] == "tall"
    assert doc["normal_reactions"]["level"]["front_N"] == pytest.approx(500 * 9.8 / 2)
    rear_up = doc["gradeability"]["cases"]["rear"]["uphill"]
    assert rear_up["slides"] is False and rear_up["tips_first"] is True
    assert math.tan(rear_up["slope_rad"]) == pytest.approx(1.0 / 2.0)
    all_up = doc["gradeability"]["cases"]["all"]["uphill"]
    assert all_up["slides"] is True and all_up["tips_first"] is True
    assert cli.main(["--vehicle", str(path), "--friction", "1.2"]) == 0
    assert "(tips)" in capsys.readouterr().out


@pytest.mark.parametrize("yaml_text, pattern", [
    ("plant: [unclosed\n", r"line \d+: invalid YAML"),
    ("other: {}\n", "missing key 'plant'"),
    ("plant:\n  params: {}\n", "missing key 'ros__parameters'"),
    (VEHICLE_YAML.format(mass=300, l1=1.6, l2=1.0, h=0.8, g=9.81)
     .replace("    cog_height: 0.8\n", ""),
     r"missing key 'plant\.ros__parameters\.cog_height'"),
    (VEHICLE_YAML.format(mass=-300, l1=1.6, l2=1.0, h=0.8, g=9.81),
     r"'plant\.ros__parameters\.mass' must be > 0 kg"),
    (VEHICLE_YAML.format(mass=300, l1=1.6, l2=0.0, h=0.8, g=9.81),
     r"'plant\.ros__parameters\.cog_to_rear' must be > 0 m"),
    (VEHICLE_YAML.format(mass=300, l1=1.6, l2=1.0, h=-0.8, g=9.81),
     r"'plant\.ros__parameters\.cog_height' must be >= 0 m"),
    (VEHICLE_YAML.format(mass="heavy", l1=1.6, l2=1.0, h=0.8, g=9.81),
     r"'plant\.ros__parameters\.mass' must be a number"),
    (VEHICLE_YAML.format(mass=".nan", l1=1.6, l2=1.0, h=0.8, g=9.81),
     r"'plant\.ros__parameters\.mass' must be > 0"),
    ("plant:\n  ros__parameters:\n    vehicle_layout: half_ev\n    mass: 600.0\n",
     r"'plant\.ros__parameters\.vehicle_layout' is 'half_ev'"),
])
def test_cli_bad_vehicle_file(tmp_path, capsys, yaml_text, pattern):
    path = _write(tmp_path / "bad.yaml", yaml_text)
    assert cli.main(["--vehicle", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert str(path) in captured.err
    assert re.search(pattern, captured.err), captured.err


@pytest.mark.parametrize("argv, pattern", [
    (["--vehicle", "four_wheeler"], "unknown vehicle 'four_wheeler'.*three_wheeler"),
    (["--vehicle", "/nonexistent/dir/car.yaml"], "does not exist"),
    (["--friction", "-0.5"], "--friction"),
    (["--slope", "95"], "--slope"),
    (["--slope", "abc"], "--slope"),
    (["--slope", "60"], "tip-over"),   # beyond the 51.3 deg tip-over slope
])
def test_cli_usage_errors(capsys, argv, pattern):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert re.search(pattern, err), err
    assert "Traceback" not in err


def test_cli_binary_file(tmp_path, capsys):
    path = tmp_path / "blob.yaml"
    path.write_bytes(b"\xff\xfe\x00plant")
    assert cli.main(["--vehicle", str(path)]) == 2
    assert str(path) in capsys.readouterr().err


@pytest.mark.graph
def test_cli_process_exit_code_and_no_traceback(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_HOME=str(tmp_path / "ros_home"))
    bad = _write(tmp_path / "bad.yaml", "plant: {ros__parameters: {mass: 1}}\n")
    proc = subprocess.run([sys.executable, "-m", "halfev_ros.tools.statics", "--vehicle",
                           str(bad)], capture_output=True, text=True, env=env, timeout=60)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "plant.ros__parameters.cog_to_front" in proc.stderr
    ok = subprocess.run([sys.executable, "-m", "halfev_ros.tools.statics", "--json"],
                        capture_output=True, text=True, env=env, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["gradeability"]["friction"] == 0.02
