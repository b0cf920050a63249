# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A user's mistakes with the offline tools (``halfev-report``, ``halfev-statics``,
``halfev-sim``): exit status 2, one line on stderr that names the bad thing, no traceback.

One table row per mistake: the tool, its arguments and a fragment of the message.
Arguments may name the files of the ``files`` fixture as ``{name}``. Every tool runs
as its console script, the way a user starts it.
"""

import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import tool as tool_path

pytestmark = pytest.mark.graph  # every test here starts ROS nodes or processes

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(tool_path("halfev-sim")).parent
SAMPLE = str(ROOT / "bags" / "paper_2022_sample")

MISTAKES = [
    # halfev-report: the bag
    ("halfev-report", ["{missing}"], "no such file or directory"),
    ("halfev-report", ["{text_file}"], "is not an MCAP file"),
    ("halfev-report", ["{empty_dir}"], "has no .mcap file"),
    ("halfev-report", ["{truncated}"], "halfev-bag recover"),
    ("halfev-report", [], "required: bag"),
    # halfev-report: options that do not fit the bag
    ("halfev-report", [SAMPLE, "--namespace", "/nonexist"], "--namespace '/nonexist'"),
    ("halfev-report", [SAMPLE, "--window", "100:200"], "--window 100:200: outside the log"),
    ("halfev-report", [SAMPLE, "--window", "-5:-1"], "--window -5:-1: outside the log"),
    ("halfev-report", [SAMPLE, "--window=-5:-1"], "--window -5:-1: outside the log"),
    ("halfev-report", [SAMPLE, "--layout", "motor_bench"], "recorded with plant.vehicle_layout"),
    ("halfev-report", [SAMPLE, "--layout", "three_wheeler"], "normal_load_rear_left"),
    ("halfev-report", [SAMPLE, "--csv", "nosuch"], "'nosuch'"),
    ("halfev-report", [SAMPLE, "--csv", "/car1/duty"], "'/car1/duty'"),
    # halfev-report: malformed options
    ("halfev-report", [SAMPLE, "--window", "abc"], "--window 'abc'"),
    ("halfev-report", [SAMPLE, "--window", "5:1"], "T0 < T1"),
    ("halfev-report", [SAMPLE, "--window", "0:inf"], "finite times"),
    ("halfev-report", [SAMPLE, "--window", "1:2:3"], "expected T0:T1"),
    ("halfev-report", [SAMPLE, "--layout", "car"], "--layout"),
    ("halfev-report", [SAMPLE, "--csv", ","], "--csv"),
    ("halfev-report", [SAMPLE, "--bogus"], "--bogus"),
    ("halfev-report", [SAMPLE, "--out", "{text_file}"], "is not a directory"),
    ("halfev-report", [SAMPLE, "--out", "{text_file}/sub"], "--out"),
    # halfev-statics
    ("halfev-statics", ["--slope", "95"], "--slope"),
    ("halfev-statics", ["--slope", "x"], "--slope"),
    ("halfev-statics", ["--slope", "nan"], "--slope"),
    ("halfev-statics", ["--friction", "-1"], "--friction"),
    ("halfev-statics", ["--friction", "inf"], "--friction"),
    ("halfev-statics", ["--vehicle", "nosuch"], "'nosuch'"),
    ("halfev-statics", ["--vehicle", "{missing}.yaml"], "does not exist"),
    ("halfev-statics", ["--vehicle", "{text_file}"], "invalid YAML"),
    ("halfev-statics", ["--vehicle", "half_ev"], "three_wheeler"),
    ("halfev-statics", ["--bogus"], "--bogus"),
    # halfev-sim (offline)
    ("halfev-sim", ["--out", "{text_file}"], "--out"),
    ("halfev-sim", ["--scenario", "nosuch"], "'nosuch'"),
    ("halfev-sim", ["--vehicle", "nosuch"], "'nosuch'"),
    ("halfev-sim", ["--scenario", "{text_file}"], "YAML"),
    ("halfev-sim", ["--duration", "-1"], "--duration"),
    ("halfev-sim", ["--duration", "0"], "--duration"),
    ("halfev-sim", ["--duration", "abc"], "--duration"),
    ("halfev-sim", ["--set", "speed_pi.kp=abc"], "kp"),
    ("halfev-sim", ["--set", "speed_pi.kpp=1"], "kpp"),
    ("halfev-sim", ["--set", "kp=1"], "node.key=value"),
    ("halfev-sim", ["--set", "nosuchnode.kp=1"], "'nosuchnode'"),
    ("halfev-sim", ["--set", "plant.mass=-1"], "mass"),
    ("halfev-sim", ["--set", "current_pi.duty_limit=2"], "duty_limit"),
    ("halfev-sim", ["--set", "plant.tire_model=foo"], "tire_model"),
    ("halfev-sim", ["--set", "plant.integration_step=1e-3"], "integration_step"),
    ("halfev-sim", ["--params", "{missing}.yaml"], "no such file"),
    ("halfev-sim", ["--scenario", "short_test", "--vehicle", "bldc_drive_paper2"],
     "short_test"),
]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("mistakes")
    text = d / "notes.txt"
    text.write_text("# not a bag\nplain: [text\n", encoding="utf-8")
    (d / "empty").mkdir()
    mcap = next((ROOT / "bags" / "paper_2022_sample").glob("*.mcap"))
    (d / "cut.mcap").write_bytes(mcap.read_bytes()[:100_000])
    return {"missing": str(d / "nonexistent"), "text_file": str(text),
            "empty_dir": str(d / "empty"), "truncated": str(d / "cut.mcap"), "dir": d}


def _run(tool, argv, cwd):
    return subprocess.run([str(BIN / tool), *argv], cwd=cwd, capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("tool, argv, fragment", MISTAKES,
                         ids=[f"{t} {' '.join(a)}" for t, a, _ in MISTAKES])
def test_mistake_is_one_line_and_exit_2(tool, argv, fragment, files, tmp_path):
    args = [a.format(**files) for a in argv]
    proc = _run(tool, args, tmp_path)
    err = proc.stderr
    assert "Traceback" not in err + proc.stdout, err
    assert proc.returncode == 2, f"exit {proc.returncode}: {err}"
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{tool}: ") and fragment in lines[0], lines[0]


@pytest.mark.parametrize("tool, argv", [
    ("halfev-report", [SAMPLE, "--no-figures", "--json", "--out", "out"]),
    ("halfev-statics", ["--json"]),
])
def test_a_reader_that_stops_early_is_no_error(tool, argv, tmp_path):
    """``tool ... | head``: the pipe closes before the tool prints; no BrokenPipe traceback."""
    proc = subprocess.Popen([str(BIN / tool), *argv], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()             # the reader is gone before the first line
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err


def test_a_negative_window_start_is_a_value(tmp_path):
    """``--window -0.01:0.05`` is a window starting before the log, not an option."""
    proc = _run("halfev-report", [SAMPLE, "--no-figures", "--window", "-0.01:0.05", "--csv",
                                  "duty", "--out", "out"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    rows = (tmp_path / "out" / "duty.csv").read_text().splitlines()
    assert 400 < len(rows) < 700        # 0 to 0.05 s at 10 kHz, plus the header


def test_tools_exist():
    for tool in {t for t, _, _ in MISTAKES}:
        assert shutil.which(tool, path=str(BIN)), tool
