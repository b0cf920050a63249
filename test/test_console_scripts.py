# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Every console script of the installed distribution runs once, for real, without a traceback.

The scripts are read from the installed metadata (group ``console_scripts`` of
the ``halfev_ros`` distribution), so a script renamed in setup.py without its
entry in ``CASES`` fails here, and so does an entry whose script went away.
Each case is one short invocation (a fraction of a second of sim time, or the
sample bag); ``--help`` only where nothing shorter exercises the tool.

The node executables are not console scripts on PATH (their names are too
generic): they are run as ``ros2 run`` runs them, ``<prefix>/lib/halfev_ros/<node>``
(an editable install has none: those cases are skipped).

The lockstep nodes cannot run alone: they start together as one vehicle's
graph from the params file ``halfev-bench --write-params`` writes (the way
``ros2 run`` starts them), with the recorder. The plant ends the run after its
duration; the controllers, the driver and the recorder serve until SIGINT.
"""

import contextlib
import dataclasses
import shutil
import signal
import subprocess
from importlib.metadata import distribution
from pathlib import Path

import pytest

pytestmark = pytest.mark.graph  # every case starts processes, most of them DDS participants

REPO = Path(__file__).resolve().parents[1]
SAMPLE_BAG = REPO / "bags" / "paper_2022_sample"
GRAPH_NS = "/cs_graph"  # a namespace of its own: no cross-talk with the other tests' graphs
# Replays start this far into the sample bag's log (0 to 71.99 s) [s]: its last few messages.
SAMPLE_TAIL = "71.9"
# Wall time one invocation may take [s]: a process may first compile the numba kernels.
RUN_TIMEOUT = 240
SCRIPT_TIMEOUT = 2 * RUN_TIMEOUT + 60  # per test (pytest-timeout), above the setup.cfg default


@dataclasses.dataclass(frozen=True)
class Case:
    """One invocation: ``args`` after the script name, ``{tmp}``, ``{bag}``, ``{ns}`` and
    ``{params}`` filled in (a fresh directory, the sample bag, ``GRAPH_NS``, the graph's
    params file)."""

    args: tuple
    status: int = 0      # expected exit status
    creates: tuple = ()  # paths under {tmp} the run leaves behind
    says: str = ""       # text the run prints (stdout or stderr)
    files: tuple = ()    # (name, text) pairs written into {tmp} before the run
    graph: bool = False  # a node of the one-vehicle graph, started with the others
    until_sigint: bool = False  # a graph node that runs until SIGINT, sent once the plant ends


NODE_ARGS = ("--ros-args", "-r", "__ns:={ns}", "--params-file", "{params}")
SERVES = dict(graph=True, until_sigint=True)
ONE_POINT_SWEEP = "base: {scenario: short_test, duration: 0.02}\ngrid: {speed_pi.kp: [40]}\n"
CASES = {
    "halfev-sim": Case(("--scenario", "short_test", "--duration", "0.02", "--out", "{tmp}/sim",
                        "--json"), creates=("sim/summary.json", "sim/trajectory.npz"),
                       says='"peak_phase_current_A"'),
    "halfev-launch": Case(("--scenario", "short_test", "--duration", "0.01", "--namespace",
                           "/cs_launch", "--record", "{tmp}/launch_bag", "--wall-limit", "200"),
                          creates=("launch_bag/metadata.yaml",)),
    "halfev-bag": Case(("info", "{bag}"), says="/phase_currents"),
    "halfev-replay": Case(("{bag}", "--topics", "/speed_ref", "--start-offset", SAMPLE_TAIL,
                           "--rate", "10", "--remap", "/speed_ref:=/cs_replay/speed_ref"),
                          says="published"),
    "halfev-report": Case(("{bag}", "--out", "{tmp}/report", "--no-figures", "--window",
                           "0:0.05", "--csv", "speed_ref"),
                          creates=("report/summary.json", "report/speed_ref.csv")),
    "halfev-statics": Case(("--json",), says='"gradeability'),
    "halfev-bench": Case(("--write-params", "{tmp}/params.yaml", "--namespace", "{ns}",
                          "--duration", "0.02", "--record"), creates=("params.yaml",)),
    # paced: a scheduling stall may make a controller drop an input as older than its
    # validity and answer no command that tick; the bag still holds every message published
    "halfev-soak": Case(("--duration", "2", "--rate", "0.005", "--sample", "1"),
                        says="bag complete; plant completed"),
    "halfev-sweep": Case(("{tmp}/one_point.yaml", "--out", "{tmp}/sweep", "--workers", "1"),
                         files=(("one_point.yaml", ONE_POINT_SWEEP),),
                         creates=("sweep/results.csv",), says="1 run, 0 skipped, 0 failed"),
    # no graph in this namespace: the one-line refusal (a graph's nodes: test_ctl.py)
    "halfev-ctl": Case(("--timeout", "1", "lifecycle", "get", "/cs_ctl/nobody"), status=2,
                       says="node /cs_ctl/nobody not found"),
    "plant": Case(NODE_ARGS, says="run complete", graph=True),
    "commutation": Case(NODE_ARGS, **SERVES),
    "current_pi": Case(NODE_ARGS, **SERVES),
    "speed_pi": Case(NODE_ARGS, **SERVES),
    "traction": Case(NODE_ARGS, **SERVES),
    "driver": Case(NODE_ARGS, **SERVES),
    "recorder": Case(("--ros-args", "-r", "__ns:={ns}", "-p", "output:={tmp}/node_bag"),
                     creates=("node_bag/metadata.yaml",), says="closed", **SERVES),
    "replay": Case(("--ros-args", "-p", "bag:={bag}", "-p", "topics:=[/speed_ref]",
                    "-p", f"start_offset:={SAMPLE_TAIL}", "-p", "rate:=10.0",
                    "-p", "remap:=['/speed_ref:=/cs_replay/speed_ref']"), says="published"),
}


def _installed_scripts():
    """Console script names of the installed halfev_ros distribution."""
    eps = distribution("halfev_ros").entry_points.select(group="console_scripts")
    return {ep.name for ep in eps}


def _is_tool(name):
    return name.startswith("halfev-")


INSTALLED = {name for name in _installed_scripts() if _is_tool(name)}
GRAPH_NODES = sorted(name for name, case in CASES.items() if case.graph)
ALONE = sorted((INSTALLED | set(CASES)) - set(GRAPH_NODES))


def _check_known(name):
    assert name in CASES, f"console script {name!r} has no invocation in CASES"
    if _is_tool(name):
        assert name in INSTALLED, f"CASES names {name!r}, which is no installed console script"


def _node_executable(name):
    """``ros2 run halfev_ros <name>``'s executable; skips where the install has none."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        path = Path(get_package_prefix("halfev_ros")) / "lib" / "halfev_ros" / name
    except PackageNotFoundError:
        pytest.skip("halfev_ros is not in the ament index (an editable install)")
    if not path.is_file():
        pytest.skip(f"{path} is missing (an editable install has no node launchers)")
    return str(path)


def _executable(name, env):
    if not _is_tool(name):
        return _node_executable(name)
    path = shutil.which(name, path=env["PATH"])
    assert path, f"console script {name!r} not found on PATH={env['PATH']!r}"
    return path


def _command(name, env, tmp, params=""):
    fill = {"tmp": tmp, "bag": SAMPLE_BAG, "ns": GRAPH_NS, "params": params}
    return [_executable(name, env)] + [arg.format(**fill) for arg in CASES[name].args]


def _check_result(name, status, out, err, tmp):
    case = CASES[name]
    tail = f"\n--- stdout:\n{out[-3000:]}\n--- stderr:\n{err[-3000:]}"
    assert "Traceback" not in err and "Traceback" not in out, f"{name}: traceback{tail}"
    assert status == case.status, f"{name}: exit status {status}, expected {case.status}{tail}"
    assert case.says in out + err, f"{name}: output lacks {case.says!r}{tail}"
    missing = [p for p in case.creates if not (Path(tmp) / p).exists()]
    assert not missing, f"{name}: did not write {missing}{tail}"


def _run(name, env, tmp, params=""):
    for file_name, text in CASES[name].files:
        (Path(tmp) / file_name).write_text(text, encoding="utf-8")
    proc = subprocess.run(_command(name, env, tmp, params), env=env, cwd=tmp,
                          capture_output=True, text=True, timeout=RUN_TIMEOUT)
    _check_result(name, proc.returncode, proc.stdout, proc.stderr, tmp)


@pytest.mark.timeout(SCRIPT_TIMEOUT)
@pytest.mark.parametrize("name", ALONE)
def test_console_script_runs(name, ros_env, tmp_path):
    _check_known(name)
    _run(name, ros_env, tmp_path)


def _start(name, env, tmp, params):
    out = open(tmp / f"{name}.out", "w+", encoding="utf-8")  # noqa: SIM115 - closed by its owner
    err = open(tmp / f"{name}.err", "w+", encoding="utf-8")  # noqa: SIM115 - closed by its owner
    proc = subprocess.Popen(_command(name, env, tmp, params), env=env, cwd=tmp,
                            stdout=out, stderr=err, text=True)
    return proc, out, err


def _wait(proc, timeout):
    with contextlib.suppress(subprocess.TimeoutExpired):  # the caller kills it
        proc.wait(timeout=timeout)


def _output(files):
    texts = []
    for f in files:
        f.seek(0)
        texts.append(f.read())
        f.close()
    return texts


@pytest.mark.timeout(SCRIPT_TIMEOUT)
def test_node_scripts_run_together_as_one_vehicle_graph(ros_env, tmp_path):
    for name in GRAPH_NODES:
        _check_known(name)
    _run("halfev-bench", ros_env, tmp_path)  # writes {tmp}/params.yaml for namespace {ns}
    params = str(tmp_path / "params.yaml")
    # The serving nodes first, so that their subscriptions are up when the plant starts.
    order = sorted(GRAPH_NODES, key=lambda n: not CASES[n].until_sigint)
    running = {}
    try:
        for name in order:
            running[name] = _start(name, ros_env, tmp_path, params)
        for name, (proc, _, _) in running.items():
            if not CASES[name].until_sigint:
                _wait(proc, RUN_TIMEOUT)
        serving = [proc for name, (proc, _, _) in running.items() if CASES[name].until_sigint]
        for proc in serving:
            proc.send_signal(signal.SIGINT)
        for proc in serving:
            _wait(proc, 60)
    finally:
        for proc, _, _ in running.values():
            if proc.poll() is None:  # hung: killed, and reported below with its output
                proc.kill()
                proc.wait()
        results = {name: (proc.returncode, *_output(files))
                   for name, (proc, *files) in running.items()}
    for name in order:
        _check_result(name, *results[name], tmp_path)


def test_cases_and_installed_scripts_agree():
    # Also covered by the tests above; this one names every difference at once.
    tools = {name for name in CASES if _is_tool(name)}
    assert tools == INSTALLED, (
        f"without a case: {sorted(INSTALLED - tools)}; "
        f"not installed: {sorted(tools - INSTALLED)}")
    nodes = {name for name in CASES if not _is_tool(name)}
    assert nodes == set(_installed_node_names()), "CASES and setup.py NODES differ"


def _installed_node_names():
    import ast
    tree = ast.parse((REPO / "setup.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "NODES":
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py has no NODES")

