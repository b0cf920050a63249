# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Smaller defects of the tools (issue 21 item 8): errors that blame the right input, bags
cut or damaged at their ends, ``halfev-bag`` in a pipe, and ``halfev-report`` checking its
options before it reads the bag and leaving no stale files in a reused ``--out``.
"""

import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import tool

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(tool("halfev-sim")).parent
SAMPLE = ROOT / "bags" / "paper_2022_sample"
MCAP = "paper_2022_sample_0.mcap"


def _cli(tool, *args, timeout=300):
    return subprocess.run([str(BIN / tool), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def _one_line(proc, *fragments):
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-1000:], proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr, proc.stderr
    line = proc.stderr.strip().splitlines()[0]
    for fragment in fragments:
        assert fragment in line, line
    return line


@pytest.mark.parametrize("item, fragment", [
    ("speed_pi.kp=abc", "speed_pi: kp must be a number"),
    ("speed_pi.kpx=1", "speed_pi.kpx: unknown parameter"),
    ("speed_pi.kp=-5", "kp must be >= 0"),
])
@pytest.mark.graph   # runs the tools as processes
def test_set_errors_name_the_set_argument(item, fragment):
    proc = _cli("halfev-sim", "--scenario", "short_test", "--duration", "0.01", "--set", item)
    line = _one_line(proc, f"--set {item!r}: ", fragment)
    assert "half_ev.yaml" not in line


def _copy(tmp_path, name="bag"):
    folder = tmp_path / name
    shutil.copytree(SAMPLE, folder)
    return folder


@pytest.mark.graph   # runs the tools as processes
@pytest.mark.parametrize("size", [8, 30])
def test_bag_cut_at_its_start_names_the_file(tmp_path, size):
    folder = _copy(tmp_path)
    mcap = folder / MCAP
    mcap.write_bytes(mcap.read_bytes()[:size])
    for args in (["info", folder], ["scenario", folder],
                 ["export", folder, "--topics", "/wheel_speed", "--out", tmp_path / "x.csv"]):
        proc = _cli("halfev-bag", *args)
        line = _one_line(proc, str(mcap), f"only {size} bytes", "halfev-bag recover")
        assert "Invalid argument" not in proc.stderr, line
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.graph   # runs the tools as processes
def test_flipped_closing_magic_fails_info_export_and_scenario(tmp_path):
    folder = _copy(tmp_path)
    mcap = folder / MCAP
    data = bytearray(mcap.read_bytes())
    data[-1] ^= 0xFF
    mcap.write_bytes(bytes(data))
    for args in (["info", folder], ["scenario", folder],
                 ["export", folder, "--topics", "/wheel_speed", "--out", tmp_path / "x.csv"]):
        _one_line(_cli("halfev-bag", *args), "not the closing MCAP magic")
    assert not (tmp_path / "x.csv").exists()
    assert _cli("halfev-bag", "recover", folder).returncode == 0
    assert _cli("halfev-bag", "info", folder).returncode == 0


@pytest.mark.graph   # runs the tools as processes
def test_scenario_of_a_damaged_bag_exits_non_zero(tmp_path):
    """A bag whose chunk fails its CRC: ``halfev-bag scenario`` says so (the scenario text in
    metadata.yaml is still there, but the recording it describes is damaged)."""
    folder = _copy(tmp_path)
    mcap = folder / MCAP
    data = bytearray(mcap.read_bytes())
    data[len(data) // 2] ^= 0xFF
    mcap.write_bytes(bytes(data))
    proc = _cli("halfev-bag", "scenario", folder)
    assert proc.returncode == 2, proc.stdout[:500]
    assert "halfev-bag recover" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.graph   # runs the tools as processes
def test_bag_info_into_a_closed_pipe_is_not_an_error():
    """``halfev-bag info BAG | head``: the reader went away before the output was written."""
    proc = subprocess.Popen([str(BIN / "halfev-bag"), "info", str(SAMPLE)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()   # as head does once it has its lines
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert b"Broken pipe" not in err and b"error" not in err, err


def test_report_checks_window_and_csv_before_reading_the_bag(tmp_path, monkeypatch):
    """A wrong --window or --csv is refused from the bag's summary: the messages are never
    decoded (the log reader is not called) and nothing is written."""
    from halfev_ros.tools.report import cli

    def no_read(*args, **kwargs):
        raise AssertionError("the bag was read before the options were checked")

    monkeypatch.setattr(cli, "open_log", no_read)
    out = tmp_path / "rep"
    assert cli.main([SAMPLE, "--window", "100:200", "--out", out]) == 2
    assert cli.main([SAMPLE, "--csv", "nosuch", "--out", out]) == 2
    assert cli.main([SAMPLE, "--csv", "/gates,nosuch", "--out", out]) == 2
    (tmp_path / "file").write_text("x")
    assert cli.main([SAMPLE, "--out", tmp_path / "file"]) == 2
    assert not out.exists()


@pytest.mark.graph   # runs the tools as processes
def test_report_rerun_leaves_no_stale_files(tmp_path):
    """A second report into the same --out removes the files of the first that it does not
    write again (here the CSV of a topic no longer asked for); other files stay."""
    out = tmp_path / "rep"
    proc = _cli("halfev-report", SAMPLE, "--no-figures", "--csv", "duty,hall", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert (out / "duty.csv").is_file() and (out / "hall.csv").is_file()
    (out / "notes.txt").write_text("mine")
    proc = _cli("halfev-report", SAMPLE, "--no-figures", "--csv", "hall", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert not (out / "duty.csv").exists()
    assert (out / "hall.csv").is_file() and (out / "summary.json").is_file()
    assert (out / "notes.txt").read_text() == "mine"
    assert not [p for p in out.iterdir() if p.name.startswith(".halfev-partial")]


def test_sweep_report_names_a_metric_column_that_holds_text():
    from halfev_ros.errors import UserError
    from halfev_ros.tools.sweep.report import best_points
    table = {"status": ["ok", "ok", "failed"], "m": [2.0, 1.0, 0.5], "note": ["a", "b", "c"]}
    assert best_points(table, "m", 2) == [1, 0]      # the failed point is left out
    with pytest.raises(UserError, match="column 'note' holds values that are not numbers"):
        best_points(table, "note", 1)
