# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The tools never destroy data (issue 21 item 6): ``halfev-bag recover`` locks its bag,
``halfev-sim --out`` checks the folder before it writes, replaces an earlier run's outputs
as a whole and keeps them on Ctrl-C, and node processes end with a killed launcher.

Every tool runs as its console script; the checks read files with numpy and the
standard library only.
"""

import fcntl
import hashlib
import json
import os
import pty
import select
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import tool

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(tool("halfev-sim")).parent
SAMPLE = ROOT / "bags" / "paper_2022_sample"


def _cli(tool, *args, timeout=300):
    return subprocess.run([str(BIN / tool), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def _digest(folder):
    """{relative path: sha256} of every file under ``folder``."""
    out = {}
    for path in sorted(Path(folder).rglob("*")):
        if path.is_file():
            out[str(path.relative_to(folder))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def _killed_recording(tmp_path, name="run"):
    """A copy of the sample bag cut at 60 % of its MCAP file, as a killed recorder leaves it."""
    folder = tmp_path / name
    shutil.copytree(SAMPLE, folder)
    mcap = folder / "paper_2022_sample_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(0.6 * len(data))])
    return folder, mcap.read_bytes()


def test_recover_refuses_while_another_recover_holds_the_bag(tmp_path):
    folder, cut = _killed_recording(tmp_path)
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)   # as a recover in progress holds it
        before = _digest(folder)
        proc = _cli("halfev-bag", "recover", folder)
        assert proc.returncode == 2, proc.stdout + proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and "another recover is working on this bag" in lines[0], lines
        assert _digest(folder) == before
    finally:
        os.close(fd)
    proc = _cli("halfev-bag", "recover", folder)
    assert proc.returncode == 0, proc.stderr
    assert (folder / "paper_2022_sample_0.mcap.truncated").read_bytes() == cut


@pytest.mark.parametrize("trial", range(3))
def test_two_recovers_at_once_keep_the_original(tmp_path, trial):
    """Two recovers started together: one recovers, the other refuses or finds the bag
    complete; the cut original survives byte for byte and every printed path exists."""
    folder, cut = _killed_recording(tmp_path)
    procs = [subprocess.Popen([str(BIN / "halfev-bag"), "recover", str(folder)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    results = [(p.wait(timeout=300), *p.communicate()) for p in procs]
    codes = sorted(code for code, _, _ in results)
    assert codes in ([0, 0], [0, 2]), results
    for code, out, err in results:
        if code == 2:
            assert len(err.strip().splitlines()) == 1 and "another recover" in err, err
        for line in out.splitlines():
            if line.startswith("original kept as "):
                assert os.path.isfile(line[len("original kept as "):]), line
    assert (folder / "paper_2022_sample_0.mcap.truncated").read_bytes() == cut
    info = _cli("halfev-bag", "info", folder)
    assert info.returncode == 0, info.stderr


class _Unmatched:
    """A publisher of /ev/duty that no reader matches (nor a tap in this process)."""
    topic_name = "/ev/duty"

    def get_subscription_count(self):
        return 0


class _StoppingNode:
    """As a node process's signal handler leaves its node: ``finished`` set from outside."""
    finished = False

    def get_namespace(self):
        return "/ev"


def test_activation_wait_ends_when_the_node_is_stopped():
    """A controller waiting in its activate transition for readers that never come (their
    processes died with the launcher) gives up as soon as SIGTERM stopped it, instead of
    holding its process for the whole activate_timeout."""
    import threading

    from halfev_ros.nodes.base import TransitionError
    from halfev_ros.nodes.ready import OutputsMatched
    node = _StoppingNode()
    wait = OutputsMatched(node, {"duty": _Unmatched()}, extra=1)
    timer = threading.Timer(0.3, setattr, (node, "finished", True))
    timer.start()
    try:
        with pytest.raises(TransitionError, match="activation abandoned"):
            wait.wait(timeout=20.0)
    finally:
        timer.cancel()


def _children(pid):
    try:
        with open(f"/proc/{pid}/task/{pid}/children", encoding="ascii") as fh:
            return [int(x) for x in fh.read().split()]
    except OSError:
        return []


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().split(") ", 1)[1][0] != "Z"
    except OSError:
        return False


# The nodes end within 2 s of a SIGKILLed launcher (about 0.2 s measured on an idle machine;
# about 30 s without the parent-death signal, until the DDS leases ran out); the bound
# allows a machine 3x slower than that target.
KILLED_LAUNCHER_BOUND = 2.0 * 3


@pytest.mark.graph
@pytest.mark.parametrize("extra", [[], ["--record", "{tmp}/rec"]])
def test_nodes_end_with_a_killed_launcher(ros_env, tmp_path, extra):
    """SIGKILL of halfev-launch --processes mid-run: every node process ends within 2 s."""
    args = [a.replace("{tmp}", str(tmp_path)) for a in extra]
    launcher = subprocess.Popen([str(BIN / "halfev-launch"), "--scenario", "paper_2022",
                                 "--processes", *args], env=ros_env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    nodes = []
    try:
        end = time.monotonic() + 90
        want = 6 if args else 5
        while time.monotonic() < end and len(nodes) < want:
            time.sleep(0.2)
            nodes = _children(launcher.pid)
        assert len(nodes) == want, nodes
        time.sleep(3.0)   # the graph is up and running
        assert launcher.poll() is None
        launcher.kill()
        launcher.wait(timeout=10)
        killed = time.monotonic()
        while time.monotonic() - killed < 30 and any(_alive(p) for p in nodes):
            time.sleep(0.05)
        lasted = time.monotonic() - killed
    finally:
        if launcher.poll() is None:
            launcher.kill()
        for pid in nodes:   # only the processes this test started
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    print(f"node processes outlived the killed launcher by {lasted:.2f} s")
    assert lasted < KILLED_LAUNCHER_BOUND, \
        f"node processes outlived the launcher by {lasted:.1f} s"


def _sim(out, *args, duration="0.05"):
    return _cli("halfev-sim", "--scenario", "short_test", "--duration", duration, "--out", out,
                *args)


def test_sim_out_is_checked_before_anything_is_written(tmp_path):
    """A folder holding anything but an earlier run's outputs is refused, untouched; so is a
    trajectory.npz without its summary.json (not known to be a halfev-sim run)."""
    out = tmp_path / "used"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "trajectory.npz").write_bytes(b"not yours")
    before = _digest(out)
    proc = _sim(out)
    assert proc.returncode == 2, proc.stderr
    assert "notes.txt" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert _digest(out) == before and sorted(os.listdir(out)) == ["notes.txt", "trajectory.npz"]
    (out / "notes.txt").unlink()
    proc = _sim(out)
    assert proc.returncode == 2 and "summary.json" in proc.stderr, proc.stderr
    assert (out / "trajectory.npz").read_bytes() == b"not yours"


@pytest.mark.timeout(400)
def test_sim_rerun_replaces_the_earlier_outputs_as_a_whole(tmp_path):
    """The rule: a re-run into its own --out replaces every output of the earlier run; what the
    new run does not write (the bag of a --format npz re-run) does not stay behind."""
    out = tmp_path / "run"
    assert _sim(out, "--format", "both").returncode == 0
    assert sorted(p for p in os.listdir(out) if not p.startswith(".")) == [
        "bag", "summary.json", "trajectory.npz"]
    (out / ".halfev-partial-1-trajectory.npz").write_bytes(b"left by a killed run")
    proc = _sim(out, "--format", "both", duration="0.1")
    assert proc.returncode == 0, proc.stderr
    assert not [p for p in os.listdir(out) if p.startswith(".halfev-partial")]
    with np.load(out / "trajectory.npz") as z:
        assert z["t"][-1] == pytest.approx(0.099, abs=1e-9)
    assert json.loads((out / "summary.json").read_text())
    info = _cli("halfev-bag", "info", out / "bag", "--json")
    assert info.returncode == 0, info.stderr
    assert json.loads(info.stdout)["end_ns"] == pytest.approx(0.1e9, abs=2e6)
    proc = _sim(out, "--format", "npz", duration="0.05")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p for p in os.listdir(out) if not p.startswith(".")) == [
        "summary.json", "trajectory.npz"]


def test_sim_refuses_a_second_run_on_the_same_out(tmp_path):
    out = tmp_path / "run"
    assert _sim(out).returncode == 0
    before = _digest(out)
    fd = os.open(out / ".halfev-sim.lock", os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)   # as a running halfev-sim holds it
        proc = _sim(out)
    finally:
        os.close(fd)
    assert proc.returncode == 2 and "another halfev-sim is writing to it" in proc.stderr
    assert _digest(out) == before


def _read_until(fd, needle, timeout):
    """Bytes read from ``fd`` until ``needle`` appears (or the time runs out)."""
    data = b""
    end = time.monotonic() + timeout
    while needle not in data and time.monotonic() < end:
        ready, _, _ = select.select([fd], [], [], 0.5)
        if ready:
            try:
                chunk = os.read(fd, 4096)
            except OSError:
                break
            if not chunk:
                break
            data += chunk
    return data


@pytest.mark.timeout(400)
def test_sim_ctrl_c_keeps_the_earlier_outputs(tmp_path):
    """Ctrl-C during a run: exit 130, one line and no traceback, the earlier run's files as
    they were and nothing half-written left."""
    out = tmp_path / "run"
    assert _sim(out, "--format", "both").returncode == 0
    before = _digest(out)
    master, slave = pty.openpty()   # stderr on a terminal: the progress line shows the run
    # Ctrl-C as at a terminal: SIGINT at its default (a test runner may start us ignoring it)
    proc = subprocess.Popen([str(BIN / "halfev-sim"), "--scenario", "paper_2022", "--out",
                             str(out)], stdout=subprocess.PIPE, stderr=slave,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    os.close(slave)
    try:
        seen = _read_until(master, b"%),", 120)
        assert b"halfev-sim: t " in seen, seen
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
        err = (seen + _read_until(master, b"\x00", 2)).decode(errors="replace")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err, err
    assert _digest(out) == before
    assert not [p for p in os.listdir(out) if p.startswith(".halfev-partial")]
