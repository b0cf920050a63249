# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-ctl param ...`` and ``halfev-ctl lifecycle ...`` against a running node process,
with the output lines of ``ros2 param`` / ``ros2 lifecycle``; refusals are one line, exit 2."""

import io
import shutil
import subprocess

import pytest
import yaml

from halfev_ros.config import params as P
from halfev_ros.graph.processes import executable
from halfev_ros.tools import ctl

NS = "/ctl_test"
NODE = f"{NS}/speed_pi"


def _ctl(env, *args):
    exe = shutil.which("halfev-ctl", path=env["PATH"])
    assert exe, "halfev-ctl is not on PATH"
    proc = subprocess.run([exe, "--timeout", "20", *args], env=env, capture_output=True,
                          text=True, timeout=120)
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


def _refused(proc, *words):
    """Exit status 2 and one stderr line holding ``words``."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("halfev-ctl: "), proc.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])


@pytest.mark.graph
def test_param_and_lifecycle_verbs_on_a_node_process(ros_env, tmp_path):
    log = open(tmp_path / "node.log", "w")  # noqa: SIM115 - closed by its owner
    node = subprocess.Popen(executable("speed_pi") + ["--ros-args", "-r", f"__ns:={NS}"],
                            env=ros_env, stdout=log, stderr=subprocess.STDOUT)
    try:
        kp = P.node_schema("speed_pi")["kp"].default
        listed = _ctl(ros_env, "param", "list", NODE)
        assert listed.returncode == 0, listed.stderr
        names = [line.strip() for line in listed.stdout.splitlines()]
        assert "kp" in names and "autostart" in names and names == sorted(names)
        assert all(line.startswith("  ") for line in listed.stdout.splitlines())
        typed = _ctl(ros_env, "param", "list", NODE, "--param-type").stdout
        assert "  kp (type: double)\n" in typed and "  autostart (type: boolean)\n" in typed

        got = _ctl(ros_env, "param", "get", NODE, "kp")
        assert got.returncode == 0 and got.stdout == f"Double value is: {kp}\n", got
        # an integer for a double parameter is taken as that double (ros2 param refuses it)
        done = _ctl(ros_env, "param", "set", NODE, "kp", "41")
        assert done.returncode == 0 and done.stdout == "Set parameter successful\n", done
        assert _ctl(ros_env, "param", "get", NODE, "kp", "--hide-type").stdout == "41.0\n"

        dumped = yaml.safe_load(_ctl(ros_env, "param", "dump", NODE).stdout)
        section = dumped[NODE]["ros__parameters"]
        assert section["kp"] == 41.0 and section["use_sim_time"] is False

        _refused(_ctl(ros_env, "param", "set", NODE, "kpp", "1"),
                 "node /ctl_test/speed_pi has no parameter 'kpp'", "did you mean 'kp'?")
        _refused(_ctl(ros_env, "param", "get", NODE, "nothing_like_it"), "no parameter")
        _refused(_ctl(ros_env, "param", "set", NODE, "kp", "fast"),
                 "'kp' is a double", "'fast'")
        # the node's own range check (the schema's message) comes back as the reason
        _refused(_ctl(ros_env, "param", "set", NODE, "kp", "-5.0"),
                 "Setting parameter failed", "kp")
        _refused(_ctl(ros_env, "param", "get", "/ctl_test/nobody", "kp"),
                 "node /ctl_test/nobody not found")

        assert _ctl(ros_env, "lifecycle", "get", NODE).stdout == "unconfigured [1]\n"
        listing = _ctl(ros_env, "lifecycle", "list", NODE).stdout
        assert "- configure [1]\n\tStart: unconfigured\n\tGoal: configuring\n" in listing
        _refused(_ctl(ros_env, "lifecycle", "set", NODE, "activate"),
                 "unknown transition 'activate' from state unconfigured", "configure [1]")
        changed = _ctl(ros_env, "lifecycle", "set", NODE, "configure")
        assert changed.returncode == 0 and changed.stdout == "Transitioning successful\n", changed
        assert _ctl(ros_env, "lifecycle", "get", NODE).stdout == "inactive [2]\n"
        every = _ctl(ros_env, "lifecycle", "get").stdout
        assert f"{NODE}: inactive [2]\n" in every
    finally:
        node.terminate()
        node.wait(timeout=30)
        log.close()


def test_values_are_typed_like_the_declared_parameter():
    assert ctl.typed_value("40", 3, "kp").double_value == 40.0
    assert ctl.typed_value("true", 1, "autostart").bool_value is True
    assert ctl.typed_value("1.0", 4, "scenario").string_value == "1.0"
    assert list(ctl.typed_value("[1, 2.5]", 8, "x").double_array_value) == [1.0, 2.5]
    assert list(ctl.typed_value("[a, b]", 9, "x").string_array_value) == ["a", "b"]
    assert ctl.typed_value("3", 0, "undeclared").integer_value == 3
    for text, type_id in (("yes please", 1), ("1.5", 2), ("[1, x]", 8)):
        try:
            ctl.typed_value(text, type_id, "p")
        except ctl.UserError as exc:
            assert "'p' is a" in str(exc)
        else:
            raise AssertionError(f"{text!r} accepted as type {type_id}")
    assert ctl.nested([("a.b", 1), ("a.c", 2), ("d", 3)]) == {"a": {"b": 1, "c": 2}, "d": 3}


def test_bad_arguments_are_one_line():
    import contextlib
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            ctl.main(["param", "frobnicate", "/x"])
        except SystemExit as exc:
            assert exc.code == 2
    assert err.getvalue().count("\n") == 1 and err.getvalue().startswith("halfev-ctl: ")
