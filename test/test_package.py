# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Checks of the installed halfev_ros package layout and its packaging metadata.

These run against the installed package (``make test`` reinstalls the source
tree into the venv first) and compare it with the source tree and with the
layout ROS expects: the ament index marker, ``share/halfev_ros`` and one
executable per node in ``<prefix>/lib/halfev_ros`` for ``ros2 run``.
"""

import ast
import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'halfev_ros'

# The ROS nodes of the package and the command-line tools, as specified for it.
EXPECTED_NODES = ('plant', 'commutation', 'current_pi', 'speed_pi', 'traction', 'driver',
                  'recorder', 'replay')
EXPECTED_TOOLS = {
    'halfev-sim': 'halfev_ros.tools.sim:main',
    'halfev-launch': 'halfev_ros.tools.launch:main',
    'halfev-bag': 'halfev_ros.tools.bag:main',
    'halfev-replay': 'halfev_ros.tools.replay:main',
    'halfev-report': 'halfev_ros.tools.report:main',
    'halfev-statics': 'halfev_ros.tools.statics:main',
    'halfev-bench': 'halfev_ros.tools.bench:main',
    'halfev-soak': 'halfev_ros.tools.soak:main',
    'halfev-sweep': 'halfev_ros.tools.sweep:main',
    'halfev-ctl': 'halfev_ros.tools.ctl:main',
}
REQUIRED_EXEC_DEPENDS = {
    'rclpy', 'std_msgs', 'sensor_msgs', 'rosgraph_msgs', 'ament_index_python',
    'python3-numpy', 'python3-scipy', 'python3-yaml', 'python3-matplotlib',
}
SHIM_MARKER = '#!/bin/sh'


def _files_under(top, skip=lambda rel: False):
    """Return {relative path: absolute Path} of the regular files below ``top``."""
    found = {}
    for path in sorted(Path(top).rglob('*')):
        rel = path.relative_to(top).as_posix()
        if '__pycache__' in path.parts or path.suffix == '.pyc' or skip(rel):
            continue
        if path.is_file():
            found[rel] = path
    return found


def _setup_py_constant(name):
    """Evaluate the literal assigned to ``name`` at the top level of setup.py."""
    tree = ast.parse((REPO / 'setup.py').read_text(encoding='utf-8'))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f'setup.py has no top-level literal {name} = ...')


@pytest.fixture(scope='module')
def prefix():
    """Install prefix of halfev_ros according to the ament index."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        return Path(get_package_prefix(PACKAGE))
    except (OSError, PackageNotFoundError) as exc:
        pytest.fail(
            f'{PACKAGE} is not in the ament index ({exc}); AMENT_PREFIX_PATH='
            f"{os.environ.get('AMENT_PREFIX_PATH')!r}. Install it first: "
            '`make test` reinstalls the source tree into .venv.')


@pytest.fixture(scope='module')
def share(prefix):
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(PACKAGE))


def _node_executable(prefix, node):
    return prefix / 'lib' / PACKAGE / node


def _is_shim(path):
    with open(path, encoding='utf-8', errors='replace') as f:
        return f.readline().rstrip('\n') == SHIM_MARKER


# --- ament index and share/ ----------------------------------------------------

def test_prefix_is_where_the_package_is_installed(prefix):
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file(), f'ament index marker missing: {marker}'
    import halfev_ros
    module_dir = Path(halfev_ros.__file__).resolve().parent
    if Path(sys.prefix).resolve() in module_dir.parents:
        # pip install into this interpreter's environment: index and code agree
        assert prefix.resolve() == Path(sys.prefix).resolve()


def test_share_holds_the_manifest(share):
    installed = share / 'package.xml'
    assert installed.is_file(), f'{installed} missing'
    assert installed.read_bytes() == (REPO / 'package.xml').read_bytes(), (
        f'{installed} differs from the source package.xml: stale install?')


def test_share_holds_every_config_file(share):
    source = _files_under(REPO / 'config')
    if not source:
        pytest.skip('config/ in the source tree has no files yet')
    installed = _files_under(share / 'config')
    missing = sorted(set(source) - set(installed))
    assert not missing, f'config files not installed under {share / "config"}: {missing}'
    for rel, path in source.items():
        assert installed[rel].read_bytes() == path.read_bytes(), (
            f'installed config/{rel} differs from the source tree: stale install?')


def test_sample_bags_are_installed_and_run_outputs_are_not(share):
    bags = REPO / 'bags'
    samples = [d for d in sorted(bags.iterdir()) if d.is_dir()
               and (d / 'metadata.yaml').is_file() and '_run' not in d.name] \
        if bags.is_dir() else []
    for sample in samples:
        source = _files_under(sample)
        installed = _files_under(share / 'bags' / sample.name)
        assert set(source) <= set(installed), (
            f'sample log {sample.name} not fully installed: '
            f'{sorted(set(source) - set(installed))}')
    if (share / 'bags').is_dir():
        leaked = [d.name for d in (share / 'bags').iterdir() if '_run' in d.name]
        assert not leaked, f'run outputs must not be installed: {leaked}'
    if not samples:
        pytest.skip('bags/ holds no sample logs (directories with metadata.yaml) yet')


# --- node executables for `ros2 run` ---------------------------------------------

@pytest.mark.parametrize('node', EXPECTED_NODES)
def test_node_executable_exists(prefix, node):
    path = _node_executable(prefix, node)
    assert path.is_file(), f'`ros2 run {PACKAGE} {node}` needs {path}'
    assert os.access(path, os.X_OK), f'{path} is not executable'


@pytest.mark.parametrize('node', EXPECTED_NODES)
def test_node_executable_targets_its_module(prefix, node):
    path = _node_executable(prefix, node)
    text = path.read_text(encoding='utf-8')
    if _is_shim(path):
        assert f'from halfev_ros.nodes.{node} import main' in text
        assert 'sys.exit(main())' in text
        assert 'exec "$python" -c' in text and text.rstrip().endswith('"$@"'), (
            f'{path} must exec the interpreter and pass all arguments on')
        assert 'python="$prefix/bin/python3"' in text
        subprocess.run(['sh', '-n', str(path)], check=True)  # syntax only
    else:
        # console script written by setuptools (colcon install)
        interpreter = text.splitlines()[0][2:].strip().split()[0]
        assert os.access(interpreter, os.X_OK), f'{path}: no interpreter {interpreter}'
        assert node in text


def _fake_node_site(tmp_path, node, exit_code):
    """Write a sitecustomize that replaces halfev_ros.nodes.<node> by a probe.

    The probe's main() prints argv, interpreter and prefix as JSON and returns
    ``exit_code``; the real node module is never imported.
    """
    site = tmp_path / 'site'
    site.mkdir()
    (site / 'sitecustomize.py').write_text(textwrap.dedent(f"""\
        import json, sys, types
        probe = types.ModuleType('halfev_ros.nodes.{node}')
        def main(args=None):
            print(json.dumps({{'argv': sys.argv, 'prefix': sys.prefix,
                               'executable': sys.executable}}))
            return {exit_code}
        probe.main = main
        sys.modules['halfev_ros.nodes.{node}'] = probe
        """), encoding='utf-8')
    return site


@pytest.mark.graph
def test_node_executable_runs_main_with_all_arguments(prefix, ros_env, tmp_path):
    node = 'plant'
    path = _node_executable(prefix, node)
    env = dict(ros_env)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(_fake_node_site(tmp_path, node, exit_code=3))]
        + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    args = ['--ros-args', '-p', 'x:=1', '--params-file', 'f with space.yaml', '']
    result = subprocess.run([str(path)] + args, env=env, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 3, (
        f'exit status of main() must come back; stderr:\n{result.stderr}')
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report['argv'][1:] == args
    if _is_shim(path):
        assert report['argv'][0] == node
        assert Path(report['prefix']).resolve() == prefix.resolve(), (
            'the launcher must use the Python of its own install prefix')


@pytest.mark.graph
def test_shim_reports_a_missing_interpreter(prefix, ros_env, tmp_path):
    path = _node_executable(prefix, 'plant')
    if not _is_shim(path):
        pytest.skip(f'{path} is a console script (colcon install), not a launcher')
    fake = tmp_path / 'prefix' / 'lib' / PACKAGE
    fake.mkdir(parents=True)
    shutil.copy2(path, fake / 'plant')
    result = subprocess.run([str(fake / 'plant')], env=ros_env,
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 127
    assert 'no Python interpreter' in result.stderr
    assert str(tmp_path / 'prefix' / 'bin' / 'python3') in result.stderr


def test_existing_node_modules_have_main():
    present = [n for n in EXPECTED_NODES
               if (REPO / 'halfev_ros' / 'nodes' / f'{n}.py').is_file()
               or (REPO / 'halfev_ros' / 'nodes' / n / '__init__.py').is_file()]
    if not present:
        pytest.skip('no node module (halfev_ros/nodes/<node>.py) exists yet')
    import importlib
    for node in present:
        module = importlib.import_module(f'halfev_ros.nodes.{node}')
        assert callable(getattr(module, 'main', None)), f'{module.__name__} lacks main()'


# --- console scripts and packaging metadata -------------------------------------

def test_console_scripts_match_the_nodes_and_tools(prefix):
    """colcon: node console scripts in lib/halfev_ros (setup.cfg) and the tools; pip: the
    halfev-* tools alone on PATH, the nodes only as lib/halfev_ros launchers."""
    dist = importlib.metadata.distribution(PACKAGE)
    scripts = {ep.name: ep.value for ep in dist.entry_points
               if ep.group == 'console_scripts'}
    # the prefix of the imported install: a tool's main() run in this process may have put
    # sys.prefix (a venv with a pip-installed copy) first on AMENT_PREFIX_PATH meanwhile
    from conftest import PACKAGE_PREFIX
    if PACKAGE_PREFIX is not None:
        prefix = Path(PACKAGE_PREFIX)
    plant = _node_executable(prefix, 'plant')
    colcon = plant.is_file() and not _is_shim(plant)
    expected = dict(EXPECTED_TOOLS)
    if colcon:
        expected.update({n: f'halfev_ros.nodes.{n}:main' for n in EXPECTED_NODES})
    assert scripts == expected
    if not colcon:
        # pip install: console scripts land in the environment's bin/, on PATH
        bindir = Path(sys.prefix) / 'bin'
        missing = [name for name in EXPECTED_TOOLS if not (bindir / name).is_file()]
        assert not missing, f'console scripts missing from {bindir}: {missing}'
        on_path = [name for name in EXPECTED_NODES if (bindir / name).exists()]
        assert not on_path, f'node launchers must not be on PATH ({bindir}): {on_path}'


def test_setup_py_node_list_matches_the_ros_nodes():
    nodes = _setup_py_constant('NODES')
    assert len(set(nodes)) == len(nodes), f'duplicate names in setup.py NODES: {nodes}'
    assert set(nodes) == set(EXPECTED_NODES)
    # a node module has a main(); the others (common, guard, wire) are shared helpers
    modules = {p.stem for p in (REPO / 'halfev_ros' / 'nodes').glob('*.py')
               if not p.stem.startswith('_') and '\ndef main(' in p.read_text()}
    # processes the tools start with python -m, not ROS nodes of the package
    unlisted = sorted(modules - set(nodes) - {'foxglove_bridge'})
    assert not unlisted, f'node modules not listed in setup.py NODES: {unlisted}'
    assert dict(_setup_py_constant('TOOLS')) == EXPECTED_TOOLS


def test_package_xml_is_format_3_with_the_dependencies():
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == PACKAGE
    exec_depends = {e.text.strip() for e in root.findall('exec_depend')}
    missing = sorted(REQUIRED_EXEC_DEPENDS - exec_depends)
    assert not missing, f'package.xml lacks exec_depend: {missing}'
    assert any('mcap' in d for d in exec_depends), 'package.xml lacks the mcap libraries'
    # halfev_ros.testing is a pytest plugin: pytest runs with the package
    assert 'python3-pytest' in {e.text.strip() for e in root.findall('exec_depend')}
    assert root.findtext('export/build_type') == 'ament_python'


def test_versions_agree():
    import halfev_ros
    manifest = ET.parse(REPO / 'package.xml').getroot().findtext('version').strip()
    assert halfev_ros.__version__ == manifest
    assert importlib.metadata.version(PACKAGE) == manifest


# --- halfev_ros.rosenv -------------------------------------------------------------

def test_rosenv_sets_localhost_and_prefix_when_unset(tmp_path):
    from halfev_ros.rosenv import apply_safe_defaults
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': '', 'ROS_HOME': str(tmp_path)}
    assert apply_safe_defaults(env, prefix='/opt/x') is env
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['AMENT_PREFIX_PATH'] == '/opt/x'
    assert env['ROS_HOME'] == str(tmp_path)


def test_rosenv_keeps_user_choices(tmp_path):
    from halfev_ros.rosenv import apply_safe_defaults
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
           'AMENT_PREFIX_PATH': os.pathsep.join(['/a', str(tmp_path)]),
           'ROS_LOG_DIR': '/somewhere'}
    apply_safe_defaults(env, prefix=str(tmp_path))
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert env['AMENT_PREFIX_PATH'] == os.pathsep.join(['/a', str(tmp_path)])
    assert 'ROS_HOME' not in env
    legacy = {'ROS_LOCALHOST_ONLY': '0', 'ROS_HOME': '/h'}
    apply_safe_defaults(legacy, prefix='/p')
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in legacy
    assert legacy['AMENT_PREFIX_PATH'] == '/p'


def test_rosenv_prepends_sys_prefix_and_sets_a_private_ros_home():
    from halfev_ros.rosenv import apply_safe_defaults
    env = {'AMENT_PREFIX_PATH': '/other'}
    apply_safe_defaults(env)
    assert env['AMENT_PREFIX_PATH'].split(os.pathsep) == [sys.prefix, '/other']
    home = Path(env['ROS_HOME'])
    assert home.is_dir() and home.stat().st_uid == os.getuid()


@pytest.mark.graph
def test_rosenv_does_not_load_rclpy(ros_env):
    code = 'import sys, halfev_ros.rosenv; print("rclpy" in sys.modules)'
    out = subprocess.run([sys.executable, '-c', code], env=ros_env,
                         capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == 'False'
