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
