# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""What ``halfev-sim`` prints and writes: the table of the vehicle's layout, strict JSON."""

import json

from halfev_ros.tools import sim


def _strict(text):
    """JSON without the NaN/Infinity extension Python's json module accepts by default."""
    def refuse(name):
        raise ValueError(f"not JSON: {name}")
    return json.loads(text, parse_constant=refuse)


def test_motor_bench_prints_the_bench_table_and_writes_strict_json(tmp_path, capsys):
    out = tmp_path / "bench"
    assert sim.main(["--scenario", "bldc_drive_paper2", "--duration", "0.05", "--out", str(out),
                     "--format", "npz"]) == 0
    text = capsys.readouterr().out
    assert "(motor bench)" in text and "rad/s" in text
    assert "km/h" not in text and "Wh/km" not in text
    summary = _strict((out / "summary.json").read_text(encoding="utf-8"))
    # the bench does not move: no Wh/km, written as null rather than a bare NaN
    assert summary["Wh_per_km"] is None


def test_vehicle_prints_the_vehicle_table(capsys):
    assert sim.main(["--scenario", "short_test", "--duration", "0.05"]) == 0
    assert "km/h" in capsys.readouterr().out


CURRENT_TOPICS = {"/hall", "/phase_currents", "/duty", "/gates"}


def test_current_loop_signals_are_summarised_by_default_and_written_on_request(tmp_path, capsys):
    """By default the outputs hold the speed loop only while the summary still has the
    current-loop figures; --current-signals writes every current-loop tick as well, and
    --no-current-signals keeps none (no figures)."""
    import numpy as np

    from halfev_ros.io import bag
    runs = {}
    for name, flags in (("default", []), ("current", ["--current-signals"]),
                        ("none", ["--no-current-signals"])):
        out = tmp_path / name
        assert sim.main(["--scenario", "short_test", "--duration", "0.02", "--out", str(out),
                         "--format", "both", *flags]) == 0
        capsys.readouterr()
        topics = set(bag.topic_types(out / "bag"))
        with np.load(out / "trajectory.npz") as z:
            arrays = set(z.files)
        summary = _strict((out / "summary.json").read_text(encoding="utf-8"))
        runs[name] = (topics, arrays, summary)
    default, current, none = runs["default"], runs["current"], runs["none"]
    assert not default[0] & CURRENT_TOPICS and current[0] >= CURRENT_TOPICS
    assert default[0] == none[0] == current[0] - CURRENT_TOPICS
    assert "phase_currents" not in default[1] and "phase_currents" in current[1]
    with np.load(tmp_path / "current" / "trajectory.npz") as z:
        peak = float(np.max(np.abs(z["phase_currents"])))
    # the default run's summary is the full run's: the peak over every written tick
    assert default[2]["peak_phase_current_A"] == current[2]["peak_phase_current_A"] == peak > 0
    assert default[2]["duty_saturation_share"] == current[2]["duty_saturation_share"]
    assert "peak_phase_current_A" not in none[2]


def test_default_output_is_the_npz_and_the_bag_is_one_option_away(tmp_path, capsys):
    """Without --format the run writes trajectory.npz and summary.json (no bag: the same
    data twice); --format mcap writes the bag alone, its data the npz's."""
    import numpy as np

    from halfev_ros.io import bag
    base = ["--scenario", "short_test", "--duration", "0.02", "--out"]
    assert sim.main([*base, str(tmp_path / "default")]) == 0
    assert sim.main([*base, str(tmp_path / "mcap"), "--format", "mcap"]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in (tmp_path / "default").iterdir()
                  if not p.name.startswith(".")) == ["summary.json", "trajectory.npz"]
    assert sorted(p.name for p in (tmp_path / "mcap").iterdir()
                  if not p.name.startswith(".")) == ["bag", "summary.json"]
    with np.load(tmp_path / "default" / "trajectory.npz") as z:
        state = z["plant_state"]
    rows = bag.read_arrays(tmp_path / "mcap" / "bag", "/plant_state")
    np.testing.assert_array_equal(rows.data[:state.shape[0]], state)


def test_current_signal_options_exclude_each_other(capsys):
    import pytest
    with pytest.raises(SystemExit) as exc:
        sim.main(["--scenario", "short_test", "--current-signals", "--no-current-signals"])
    assert exc.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err
