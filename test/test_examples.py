# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The example package examples/my_speed_controller works as docs/testing.md shows it: its
node imports nothing of halfev_ros, its tests pass with the halfev_graph fixture (the
pytest11 plugin of the installed package), its law runs in halfev-sim --controller."""

import ast
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from conftest import tool

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "my_speed_controller"
NAME = "my_speed_controller"
BIN = Path(tool("halfev-sim")).parent
# The example's own suite runs two graph runs (1.5 s and 1.2 s of sim time) in a child.
EXAMPLE_TIMEOUT = 300


def _imports(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            yield node.module or ""


def _env(ros_env):
    env = dict(ros_env)
    env["PYTHONPATH"] = os.pathsep.join([str(EXAMPLE)] + [p for p in env.get(
        "PYTHONPATH", "").split(os.pathsep) if p])
    return env


def test_the_example_is_an_ament_python_package_whose_node_imports_nothing_of_ours():
    root = ET.parse(EXAMPLE / "package.xml").getroot()
    assert root.findtext("name") == NAME
    assert root.find("export").findtext("build_type") == "ament_python"
    assert (EXAMPLE / "resource" / NAME).is_file()
    assert f"PACKAGE_NAME = '{NAME}'" in (EXAMPLE / "setup.py").read_text()
    for module in ("speed_controller.py", "law.py"):
        found = [m for m in _imports(EXAMPLE / NAME / module) if m.split(".")[0] == "halfev_ros"]
        assert not found, f"{module} imports {found}"


@pytest.mark.graph
@pytest.mark.timeout(EXAMPLE_TIMEOUT)
def test_the_examples_tests_pass_with_the_fixture_of_the_installed_plugin(ros_env):
    pytest_script = Path(sys.executable).parent / "pytest"
    proc = subprocess.run([str(pytest_script), "-q", "-p", "no:cacheprovider", "test"],
                          cwd=EXAMPLE, env=_env(ros_env), capture_output=True, text=True,
                          timeout=EXAMPLE_TIMEOUT - 10)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert "2 passed" in out, out[-2000:]


@pytest.mark.graph
def test_the_examples_law_runs_offline_in_halfev_sim(ros_env, tmp_path):
    proc = subprocess.run([str(BIN / "halfev-sim"), "--scenario", "short_test", "--duration",
                           "0.2", "--controller", f"speed_pi={NAME}.law:SpeedPI", "--json"],
                          env=_env(ros_env), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert '"segments"' in proc.stdout and "Traceback" not in proc.stderr
