# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Shared test set-up: a DDS-safe, private ROS environment for every test.

Set at import time, before any test module can load rclpy:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the caller chose a range,
  so test nodes never talk to other hosts;
* ``ROS_DOMAIN_ID`` (unless set) derived from the process id, so two test
  sessions on one machine are unlikely to see each other's topics (pytest-xdist
  worker ``gwN``: the N-th domain after it);
* ``ROS_HOME`` always replaced by a fresh temporary directory for this test
  session, with ``ROS_LOG_DIR`` inside it, so ROS log files never land in the
  user's home and are removed afterwards;
* ``AMENT_PREFIX_PATH`` starting with the install prefix of the halfev_ros these
  tests import: the directory above its ``lib/python3.X/site-packages`` that holds
  its ament index marker (``sys.prefix`` after ``pip install``, ``install/halfev_ros``
  of a colcon workspace), so the index and the imported code agree even when the
  interpreter's own prefix holds another copy; ``sys.prefix`` when no such prefix
  exists (a develop or editable install: its prefix is already on the path).

Fixtures: ``ros_env`` (environment for child processes) and
``rclpy_context`` (an initialised private rclpy context for in-process nodes).

Marker: tests that start ROS nodes, DDS participants or processes of the
package carry the ``graph`` marker (registered in setup.cfg), set by their module, so
that ``pytest -m "not graph"`` runs the fast unit tests alone; a test that asks for a
fixture above without it stops the session at collection.
"""

import atexit
import contextlib
import os
import shutil
import sys
import tempfile

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# Domains 1..100 are valid on Linux for many participants; 0 (the default)
# is left to interactive use.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
# pytest-xdist's workers inherit the controller's domain; worker gwN takes the N-th next
# one, so tests running side by side never see each other's graphs.
if os.environ.get('PYTEST_XDIST_WORKER', '').startswith('gw'):
    os.environ['ROS_DOMAIN_ID'] = str(
        1 + (int(os.environ['ROS_DOMAIN_ID']) - 1 + int(os.environ['PYTEST_XDIST_WORKER'][2:]))
        % 100)

_SESSION_ROS_HOME = tempfile.mkdtemp(prefix='halfev_ros_test_home_')
os.environ['ROS_HOME'] = _SESSION_ROS_HOME
os.environ['ROS_LOG_DIR'] = os.path.join(_SESSION_ROS_HOME, 'log')
atexit.register(shutil.rmtree, _SESSION_ROS_HOME, ignore_errors=True)


def _prepend_path(value, entry):
    """Return ``value`` (an os.pathsep list) with ``entry`` first, once."""
    parts = [p for p in (value or '').split(os.pathsep) if p]
    parts = [p for p in parts if os.path.realpath(p) != os.path.realpath(entry)]
    return os.pathsep.join([entry] + parts)


def _package_prefix():
    """The install prefix of the halfev_ros that is imported, else ``sys.prefix``."""
    import importlib.util
    spec = importlib.util.find_spec('halfev_ros')
    if spec is not None and spec.origin:
        marker = os.path.join('share', 'ament_index', 'resource_index', 'packages',
                              'halfev_ros')
        here = os.path.dirname(os.path.dirname(os.path.abspath(spec.origin)))
        for _ in range(4):   # <prefix>/lib/python3.X/site-packages
            if os.path.isfile(os.path.join(here, marker)):
                return here
            here = os.path.dirname(here)
    if any(os.path.isfile(os.path.join(p, 'share', 'ament_index', 'resource_index',
                                       'packages', 'halfev_ros'))
           for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p):
        return None   # a develop install, found through the path it was given
    return sys.prefix


PACKAGE_PREFIX = _package_prefix()


def _install_prefix():
    """The tested install's prefix: the imported package's, else the one the ament index
    names (colcon test imports the source tree, the install is on AMENT_PREFIX_PATH)."""
    if PACKAGE_PREFIX is not None:
        return PACKAGE_PREFIX
    try:
        from ament_index_python.packages import get_package_prefix
        return get_package_prefix('halfev_ros')
    except Exception:  # noqa: BLE001 - not indexed: the interpreter's own prefix
        return sys.prefix


def _tools_dir():
    """Where the tested install's ``halfev-*`` console scripts are when that is not the
    interpreter's ``bin``: ``<prefix>/lib/halfev_ros`` of a colcon install."""
    prefix = _install_prefix()
    if os.path.isfile(os.path.join(prefix, 'bin', 'halfev-sim')):
        return None
    lib = os.path.join(prefix, 'lib', 'halfev_ros')
    return lib if os.path.isfile(os.path.join(lib, 'halfev-sim')) else None


TOOLS_DIR = _tools_dir()


def tool(name):
    """The console script ``name`` (``halfev-sim``, ...) of the tested install: in its
    prefix's ``bin`` (a venv) or ``lib/halfev_ros`` (colcon), else the interpreter's."""
    prefix = _install_prefix()
    for where in (os.path.join(prefix, 'bin'), os.path.join(prefix, 'lib', 'halfev_ros')):
        if os.path.isfile(os.path.join(where, name)):
            return os.path.join(where, name)
    return os.path.join(os.path.dirname(sys.executable), name)


def node_executable(name):
    """The node executable ``name`` of the tested install (what ``ros2 run halfev_ros
    <name>`` starts): ``<prefix>/lib/halfev_ros/<name>``."""
    return os.path.join(_install_prefix(), 'lib', 'halfev_ros', name)


if PACKAGE_PREFIX is not None:
    os.environ['AMENT_PREFIX_PATH'] = _prepend_path(
        os.environ.get('AMENT_PREFIX_PATH'), PACKAGE_PREFIX)


@pytest.fixture
def ros_env():
    """Return a dict of environment variables for ROS child processes.

    A copy of this process's environment with the safe settings above:
    loopback discovery, this session's domain id and temporary ``ROS_HOME``,
    ``AMENT_PREFIX_PATH`` starting with the package's install prefix, and the
    interpreter's ``bin`` directory first on ``PATH`` so console scripts of this
    install are found. Tests may modify the returned dict freely.
    """
    env = dict(os.environ)
    if PACKAGE_PREFIX is not None:
        env['AMENT_PREFIX_PATH'] = _prepend_path(env.get('AMENT_PREFIX_PATH'), PACKAGE_PREFIX)
    env['PATH'] = _prepend_path(env.get('PATH'), os.path.join(sys.prefix, 'bin'))
    if TOOLS_DIR is not None:   # colcon: the tools are console scripts in lib/halfev_ros
        env['PATH'] = _prepend_path(env['PATH'], TOOLS_DIR)
    env['PYTHONUNBUFFERED'] = '1'  # child output arrives while it runs
    return env


@pytest.fixture
def rclpy_context():
    """Yield an initialised, private ``rclpy.context.Context``.

    Create nodes with ``context=rclpy_context`` and spin them with an
    executor built with the same context. The context is shut down after the
    test. rclpy's own SIGINT handling is disabled so that Ctrl-C still
    interrupts pytest.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(args=[], context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


# A test that requests one of these fixtures starts DDS participants or processes: it must
# carry the ``graph`` marker, set by its module (``pytestmark = pytest.mark.graph``, or
# ``@pytest.mark.graph`` on the test in a module of mostly unit tests).
GRAPH_FIXTURES = frozenset({'ros_env', 'rclpy_context', 'halfev_graph'})


@pytest.hookimpl(tryfirst=True)  # before `-m` deselects by marker
def pytest_collection_modifyitems(config, items):
    """Refuse the session when a test asks for a graph fixture without the ``graph`` marker:
    ``-m "not graph"`` would start ROS processes otherwise."""
    unmarked = [item.nodeid for item in items
                if GRAPH_FIXTURES.intersection(getattr(item, 'fixturenames', ()))
                and item.get_closest_marker('graph') is None]
    if unmarked:
        raise pytest.UsageError(
            'tests that use ' + ', '.join(sorted(GRAPH_FIXTURES)) + ' need the graph marker '
            '(pytestmark = pytest.mark.graph in the module, or @pytest.mark.graph): '
            + ', '.join(unmarked[:10]) + (' ...' if len(unmarked) > 10 else ''))


# --- no test leaves a process behind ----------------------------------------------------
# A child process of this test session alive after its test would go on publishing (a
# /clock of a replay that never ends) into the next tests' graphs. This session becomes a
# child subreaper (Linux), so a grandchild orphaned by its parent (``ros2 run`` killed on a
# timeout leaves its node running) is re-parented here and still seen.
PR_SET_CHILD_SUBREAPER = 36
# A test's children get this long to finish exiting after the test [s].
LEFTOVER_GRACE = 5.0
# Processes of the interpreter's own machinery that live for the session by design.
SESSION_HELPERS = ('multiprocessing.resource_tracker', 'multiprocessing.forkserver')


def _become_subreaper():
    try:
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_CHILD_SUBREAPER, 1)
    except (OSError, AttributeError):  # not Linux: only direct children are seen
        pass


def _descendants(root):
    """{pid: command line} of the live (not zombie) descendants of ``root`` (from /proc)."""
    children = {}
    for entry in os.listdir('/proc') if os.path.isdir('/proc') else ():
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat', encoding='ascii', errors='replace') as fh:
                fields = fh.read().rsplit(')', 1)[1].split()
            with open(f'/proc/{entry}/cmdline', 'rb') as fh:
                cmd = fh.read().replace(b'\0', b' ').decode(errors='replace').strip()
        except (OSError, IndexError):
            continue   # gone meanwhile
        if fields[0] not in ('Z', 'X'):
            children.setdefault(int(fields[1]), []).append((int(entry), cmd))
    out, todo = {}, [root]
    while todo:
        for pid, cmd in children.get(todo.pop(), ()):
            if not any(h in cmd for h in SESSION_HELPERS):
                out[pid] = cmd
            todo.append(pid)
    return out


@pytest.fixture(scope='session', autouse=True)
def _subreaper():
    """The session's part of ``no_leftover_processes``: orphans come back to this process."""
    _become_subreaper()
    yield


@pytest.fixture(autouse=True)
def no_leftover_processes(_subreaper):
    """Fail the test (an error at its teardown, so the run fails) when a process it started
    outlives it; the leftovers are killed so the next tests run in a clean graph."""
    import signal
    import time
    before = set(_descendants(os.getpid()))
    yield
    deadline = time.monotonic() + LEFTOVER_GRACE
    while True:
        left = {p: c for p, c in _descendants(os.getpid()).items() if p not in before}
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    for pid in left:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    if left:
        pytest.fail('process(es) started by this test outlived it (killed now): '
                    + '; '.join(f'pid {p}: {c[:200]}' for p, c in sorted(left.items())),
                    pytrace=False)
