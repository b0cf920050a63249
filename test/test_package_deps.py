# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""package.xml against the code: every ROS package the package uses is an exec_depend, every
library of requirements.txt has its rosdep key in package.xml, and the keys rosdep does not
know are the documented skip-keys (package.xml comment and docs/install.md)."""

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# PyPI distribution -> rosdep key (ros/rosdistro rosdep/python.yaml and base.yaml).
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "numba": "python3-numba",
    "matplotlib": "python3-matplotlib",
    "pyyaml": "python3-yaml",
    "mcap-ros2-support": "mcap-ros2-support",
    "rosbags": "python3-rosbags-pip",
    "pytest": "python3-pytest",
    "pytest-timeout": "python3-pytest-timeout",
    "pytest-xdist": "python3-pytest-xdist",
    "ruff": "python3-ruff-pip",
    "mypy": "python3-mypy",
    "setuptools": "python3-setuptools",
    # no key in the rosdistro index: listed under these names, skipped (SKIP_KEYS)
    "mcap": "python3-mcap",
    "zstandard": "python3-zstandard",
    "lz4": "python3-lz4",
    "dask": "python3-dask",
    "distributed": "python3-distributed",
    "pyarrow": "python3-pyarrow",
    "foxglove-sdk": "python3-foxglove-sdk",
    "websockets": "python3-websockets",
}
SKIP_KEYS = ("python3-mcap", "python3-zstandard", "python3-lz4", "python3-dask",
             "python3-distributed", "python3-pyarrow", "python3-foxglove-sdk",
             "python3-pytest-xdist")
# rosdep keys of the ROS packages come as ros-kilted-<name> wheels in requirements.txt
ROS_WHEEL = re.compile(r"^ros-kilted-([a-z0-9-]+)")


def _manifest():
    root = ET.parse(REPO / "package.xml").getroot()
    deps = {}
    for tag in ("exec_depend", "test_depend", "buildtool_depend", "depend"):
        for e in root.findall(tag):
            deps[e.text.strip()] = tag
    return root, deps


def _imports():
    """Top-level module names imported anywhere in halfev_ros/."""
    names = set()
    for path in (REPO / "halfev_ros").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"halfev_ros"}


def _is_ros_package(name):
    """An installed ROS package: it has an ament index entry (the message and client library
    wheels install one, as a ROS distribution does)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        get_package_prefix(name)
    except PackageNotFoundError:
        return False
    return True


def _message_packages():
    """Packages of the message types the package names as strings (contract, recorder)."""
    from halfev_ros import contract
    types = [t.type for t in contract.TOPIC_BY_NAME.values()]
    src = (REPO / "halfev_ros").rglob("*.py")
    found = set()
    for path in src:
        found.update(re.findall(r"['\"]([a-z_]+)/msg/[A-Z]\w*['\"]", path.read_text()))
    return found | {t.split("/")[0] for t in types}


def _requirements():
    out = []
    for line in (REPO / "requirements.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            out.append(re.split(r"[\[=<>!~;]", line)[0].strip().lower())
    return out


def test_every_ros_package_used_is_an_exec_depend():
    _, deps = _manifest()
    used = {n for n in _imports() if _is_ros_package(n)} | _message_packages()
    # the nested message packages (nav_msgs/Odometry holds geometry_msgs, stamps are
    # builtin_interfaces): their .msg files go into the bags' full definitions
    used |= {"geometry_msgs", "builtin_interfaces"}
    missing = sorted(n for n in used if deps.get(n) != "exec_depend")
    assert not missing, f"package.xml lacks exec_depend for ROS packages {missing}"
    assert "rclpy" in used and "rcl_interfaces" in used


def test_every_python_library_imported_has_a_key():
    from importlib.metadata import packages_distributions
    dists = packages_distributions()
    _, deps = _manifest()
    for name in sorted(_imports()):
        if _is_ros_package(name):
            continue
        dist = dists.get(name, [name])[0].lower()
        key = ROSDEP_KEYS.get(dist)
        assert key is not None, f"import {name} ({dist}): no rosdep key known to this test"
        assert deps.get(key) == "exec_depend", f"import {name}: package.xml lacks {key}"


def test_every_requirement_has_a_package_xml_entry():
    _, deps = _manifest()
    for req in _requirements():
        wheel = ROS_WHEEL.match(req)
        if wheel:
            key = wheel.group(1).replace("-", "_")
        else:
            key = ROSDEP_KEYS.get(req)
            assert key is not None, f"requirements.txt {req}: no rosdep key known to this test"
        assert key in deps, f"requirements.txt {req}: package.xml has no {key}"
    _, deps = _manifest()
    assert deps["python3-ruff-pip"] == "test_depend"
    assert deps["python3-pytest"] == "exec_depend"   # halfev_ros.testing's pytest plugin


def test_keys_without_a_rosdep_rule_are_the_documented_skip_keys():
    text = (REPO / "package.xml").read_text()
    comment = re.search(r"SKIP-KEYS:([^>]*)-->", text)
    assert comment, "package.xml: the SKIP-KEYS comment is missing"
    assert tuple(comment.group(1).split()) == SKIP_KEYS
    readme = (REPO / "docs" / "install.md").read_text()
    command = re.search(r'--skip-keys "([^"]*)"', readme)
    assert command, "docs/install.md: no rosdep --skip-keys command"
    assert tuple(command.group(1).split()) == SKIP_KEYS
    _, deps = _manifest()
    assert all(k in deps for k in SKIP_KEYS)
