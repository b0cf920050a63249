# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Tests of the drive cycle files in config/cycles and their loader."""

import math

import numpy as np
import pytest

from halfev_ros.config import cycles

MPH = 0.44704          # m/s per mile per hour (exact)
KMH = 1.0 / 3.6        # m/s per km/h
MILE = 1609.344        # m

# Published figures: duration s, distance m, peak speed m/s.
# UDDS and HWFET: US EPA dynamometer drive schedules (1369 s, 7.45 mi, peak
# 56.7 mph; 765 s, 10.26 mi, peak 59.9 mph). WLTC class 3b: UN GTR No. 15,
# 1800 s, 23.266 km, peak 131.3 km/h.
PUBLISHED = {
    "udds": (1369.0, 7.45 * MILE, 56.7 * MPH),
    "hwfet": (765.0, 10.26 * MILE, 59.9 * MPH),
    "wltc_class3b": (1800.0, 23266.0, 131.3 * KMH),
}
# Distances as often quoted in km (HWFET's 16.45 km is a rounded figure that
# does not match 10.26 mi = 16.51 km; it still lies within 0.5 %).
QUOTED_KM = {"udds": 11.99, "hwfet": 16.45, "wltc_class3b": 23.27}


def test_shipped_cycles_are_listed():
    assert set(cycles.available_cycles()) >= {"udds", "hwfet", "wltc_class3b"}


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_shipped_cycle_matches_published_figures(name):
    t, v = cycles.load_cycle(name)
    duration, distance, peak = PUBLISHED[name]
    assert t.dtype == float and v.dtype == float and t.shape == v.shape
    assert t[0] == 0.0 and t[-1] == duration
    assert np.all(np.diff(t) == 1.0)           # 1 Hz as published
    assert v[0] == 0.0 and v[-1] == 0.0         # starts and ends at rest
    # Independent trapezoid integral (1 s steps: sum minus half the end points).
    integral = float(v.sum() - 0.5 * (v[0] + v[-1]))
    assert cycles.cycle_distance(t, v) == pytest.approx(integral, rel=1e-12)
    assert integral == pytest.approx(QUOTED_KM[name] * 1000.0, rel=5e-3)
    # The published figures are given to 3-4 digits; the data match them to that.
    assert integral == pytest.approx(distance, rel=1e-3)
    assert v.max() == pytest.approx(peak, abs=1e-9)


def test_udds_first_samples_are_the_epa_mph_values():
    # EPA schedule: 20 s idle, then 3.0, 5.9, 8.6, 11.5 mph.
    t, v = cycles.load_cycle("udds")
    assert np.all(v[:21] == 0.0)
    assert v[21:25] == pytest.approx(np.array([3.0, 5.9, 8.6, 11.5]) * MPH, abs=1e-9)


@pytest.mark.parametrize("start, end, km", [
    # UN GTR No. 15, class 3b phases: Low, Medium, High, Extra High.
    (0, 589, 3.095), (589, 1022, 4.756), (1022, 1477, 7.162), (1477, 1800, 8.254),
])
def test_wltc_phase_distances(start, end, km):
    t, v = cycles.load_cycle("wltc_class3b")
    sel = (t >= start) & (t <= end)
    assert v[t == start][0] == 0.0 and v[t == end][0] == 0.0   # phases start/end at rest
    assert cycles.cycle_distance(t[sel], v[sel]) == pytest.approx(km * 1000.0, rel=2e-4)


def test_cycle_speed_interpolates_linearly_and_holds_ends():
    t = np.array([0.0, 10.0, 20.0])
    v = np.array([0.0, 5.0, 1.0])
    assert cycles.cycle_speed(5.0, t, v) == pytest.approx(2.5)
    assert isinstance(cycles.cycle_speed(5.0, t, v), float)
    got = cycles.cycle_speed(np.array([[10.0, 15.0], [-3.0, 99.0]]), t, v)
    assert got.shape == (2, 2)
    assert got == pytest.approx(np.array([[5.0, 3.0], [0.0, 1.0]]))


def test_cycle_speed_on_shipped_cycle():
    t, v = cycles.load_cycle("udds")
    mid = cycles.cycle_speed(21.5, t, v)
    assert mid == pytest.approx(0.5 * (v[21] + v[22]))
    assert cycles.cycle_speed(t[-1] + 100.0, t, v) == 0.0


def test_load_by_path_with_comments_blank_lines_and_extra_column(tmp_path):
    path = tmp_path / "mine.csv"
    path.write_text("# my cycle\n\ntime_s,grade,speed_mps\n0,0,0\n0.5,0.01,2.5\n\n2,0,0\n")
    t, v = cycles.load_cycle(path)
    assert t.tolist() == [0.0, 0.5, 2.0]
    assert v.tolist() == [0.0, 2.5, 0.0]
    assert cycles.cycle_distance(t, v) == pytest.approx(0.5 * 2.5 * 0.5 + 0.5 * 2.5 * 1.5)


@pytest.mark.parametrize("text, line, pattern", [
    ("time_s,speed_mps\n0,0\n1,2\n1,3\n", 4, "must increase strictly"),
    ("time_s,speed_mps\n0,0\n2,1\n1,3\n", 4, "must increase strictly"),
    ("time_s,speed_mps\n0,0\n1,nan\n", 3, "speed_mps must be finite"),
    ("time_s,speed_mps\n0,0\ninf,1\n", 3, "time_s must be finite"),
    ("time_s,speed_mps\n0,0\n1,-0.5\n", 3, "speed_mps must be >= 0"),
    ("time_s,speed_mps\n0,0\n1,fast\n", 3, "expected a number"),
    ("time_s,speed_mps\n0,0\n1\n", 3, "expected 2 columns"),
    ("time_s,velocity\n0,0\n1,1\n", 1, "no column 'speed_mps'"),
    ("# comment\nspeed_mps\n0\n", 2, "no column 'time_s'"),
    ("# header comment\n\ntime_s,speed_mps\n0,0\n\n-1,2\n", 6, "must increase strictly"),
])
def test_bad_file_errors_name_file_and_line(tmp_path, text, line, pattern):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(cycles.CycleError, match=pattern) as info:
        cycles.load_cycle(path)
    assert f"{path}:{line}:" in str(info.value)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("text, pattern", [
    ("", "empty file"),
    ("time_s,speed_mps\n", "at least two samples"),
    ("time_s,speed_mps\n0,0\n", "at least two samples"),
])
def test_too_short_files(tmp_path, text, pattern):
    path = tmp_path / "short.csv"
    path.write_text(text)
    with pytest.raises(cycles.CycleError, match=pattern) as info:
        cycles.load_cycle(path)
    assert str(path) in str(info.value)


def test_unknown_name_and_missing_file(tmp_path):
    with pytest.raises(cycles.CycleError, match="unknown drive cycle 'nedc'.*udds"):
        cycles.load_cycle("nedc")
    missing = tmp_path / "nope.csv"
    with pytest.raises(cycles.CycleError, match="does not exist") as info:
        cycles.load_cycle(missing)
    assert str(missing) in str(info.value)


def test_mean_speeds_are_plausible():
    # Average speeds over the whole cycle, published: UDDS 19.59 mph, HWFET 48.3 mph.
    for name, mph in (("udds", 19.59), ("hwfet", 48.3)):
        t, v = cycles.load_cycle(name)
        mean = cycles.cycle_distance(t, v) / (t[-1] - t[0])
        assert mean / MPH == pytest.approx(mph, abs=0.05)
    assert math.isclose(MPH * 3600.0, MILE)


@pytest.mark.parametrize("name", cycles.available_cycles())
def test_every_shipped_file_loads(name):
    t, v = cycles.load_cycle(name)
    assert len(t) >= 2 and np.all(np.isfinite(v)) and np.all(v >= 0.0)
    assert cycles.cycle_path(name).name == f"{name}.csv"
