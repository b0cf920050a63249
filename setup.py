# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Packaging of halfev_ros as an ament_python package.

Two ways of installing are supported and give the same layout under the
install prefix (``share/halfev_ros/...``, ``lib/halfev_ros/<node>``), so that
``ros2 run halfev_ros <node>`` and ``ament_index_python`` work after either:

* colcon (``colcon build``): it runs ``setup.py install`` or ``develop`` and
  setup.cfg sends the console scripts to ``<prefix>/lib/halfev_ros``;
* pip (``pip install .``): pip ignores setup.cfg's script directory and puts
  console scripts in ``<prefix>/bin``, on PATH. Node names (``plant``,
  ``driver``, ``replay``...) are too generic for PATH, so a wheel has console
  scripts for the ``halfev-*`` tools only and carries a small shell launcher
  per node in ``lib/halfev_ros`` instead. Those launchers are added only when a
  wheel is built, because under colcon the real console scripts already occupy
  ``lib/halfev_ros``.
"""

import os
import sys
import xml.etree.ElementTree as ET

from setuptools import find_packages, setup

try:  # setuptools >= 70.1 ships bdist_wheel itself
    from setuptools.command.bdist_wheel import bdist_wheel as _bdist_wheel
except ImportError:  # older setuptools: the 'wheel' distribution provides it
    try:
        from wheel.bdist_wheel import bdist_wheel as _bdist_wheel
    except ImportError:
        _bdist_wheel = None

PACKAGE_NAME = 'halfev_ros'
HERE = os.path.dirname(os.path.abspath(__file__))

# ROS nodes: each name is a module (or package) halfev_ros/nodes/<name> with a main().
# This is the only list of nodes; adding a node is one line here.
NODES = (
    'plant',
    'commutation',
    'current_pi',
    'speed_pi',
    'traction',
    'driver',
    'recorder',
    'replay',
)

# Command-line tools (not ROS nodes), installed as console scripts.
TOOLS = (
    ('halfev-sim', 'halfev_ros.tools.sim:main'),
    ('halfev-launch', 'halfev_ros.tools.launch:main'),
    ('halfev-bag', 'halfev_ros.tools.bag:main'),
    ('halfev-replay', 'halfev_ros.tools.replay:main'),
    ('halfev-report', 'halfev_ros.tools.report:main'),
    ('halfev-statics', 'halfev_ros.tools.statics:main'),
    ('halfev-bench', 'halfev_ros.tools.bench:main'),
    ('halfev-soak', 'halfev_ros.tools.soak:main'),
    ('halfev-sweep', 'halfev_ros.tools.sweep:main'),
    ('halfev-ctl', 'halfev_ros.tools.ctl:main'),
)

# Directories under bags/ whose name contains this are outputs of local runs
# (see .gitignore), not sample logs, and are not installed.
RUN_OUTPUT_MARKER = '_run'

# Launcher placed in <prefix>/lib/halfev_ros/<node> by pip installs. It finds
# the prefix from its own location, so the installed tree may be relocated,
# and runs the node with that prefix's Python, passing every argument on.
SHIM_TEMPLATE = """\
#!/bin/sh
# Launcher of the halfev_ros ROS node '{node}' (used by `ros2 run halfev_ros {node}`).
# Runs {module}:main with the Python interpreter of this install prefix.
here=$(CDPATH= cd -- "$(dirname -- "$0")" && pwd -P) || exit 1
prefix=${{here%/lib/halfev_ros}}
python="$prefix/bin/python3"
if [ ! -x "$python" ]; then
    echo "halfev_ros: no Python interpreter at '$python'" \\
         "(expected beside the install prefix '$prefix')" >&2
    exit 127
fi
exec "$python" -c \\
    'import sys; sys.argv[0] = "{node}"; from {module} import main; sys.exit(main())' "$@"
"""


def read_version():
    """Return the version from package.xml, the single source of it."""
    root = ET.parse(os.path.join(HERE, 'package.xml')).getroot()
    return root.findtext('version').strip()


def relative_files(top, skip_dir=None):
    """Group the files under ``top`` (relative to this file) by directory.

    Returns ``[(directory, [file, ...]), ...]`` with paths relative to the
    package root, as setuptools' ``data_files`` wants them. ``skip_dir`` is a
    predicate on a directory name; matching directories are not descended.
    """
    groups = []
    root = os.path.join(HERE, top)
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(
            d for d in dirnames if d != '__pycache__' and not (skip_dir and skip_dir(d))
        )
        files = sorted(
            os.path.relpath(os.path.join(dirpath, f), HERE)
            for f in filenames
            if not f.endswith(('.pyc', '~'))
        )
        if files:
            groups.append((os.path.relpath(dirpath, HERE), files))
    return groups


def data_files():
    """List what goes into share/: index marker, manifest, config, launch files, sample
    bags."""
    share = os.path.join('share', PACKAGE_NAME)
    result = [
        ('share/ament_index/resource_index/packages', [os.path.join('resource', PACKAGE_NAME)]),
        (share, ['package.xml', 'LICENSE']),
    ]
    # config/ keeps its subfolders: config/scenarios/*.yaml, config/cycles/*.csv
    for directory, files in relative_files('config'):
        result.append((os.path.join(share, directory), files))
    # launch files: ros2 launch halfev_ros graph.launch.py
    for directory, files in relative_files('launch'):
        result.append((os.path.join(share, directory), files))
    # Sample logs are rosbag2 directories (metadata.yaml + .mcap files).
    for directory, files in relative_files(
        'bags', skip_dir=lambda name: RUN_OUTPUT_MARKER in name
    ):
        result.append((os.path.join(share, directory), files))
    return result


# The setup.py commands colcon runs; their console scripts go to lib/halfev_ros (setup.cfg).
COLCON_COMMANDS = ('develop', 'install')


def console_scripts(argv=None):
    """Entry points: the command-line tools, plus one per node when colcon installs (setup.cfg
    puts them in lib/halfev_ros); a wheel's would land on PATH, so it has none for nodes."""
    args = sys.argv[1:] if argv is None else argv
    tools = [f'{name} = {target}' for name, target in TOOLS]
    if not any(cmd in args for cmd in COLCON_COMMANDS):
        return tools
    nodes = [f'{node} = {PACKAGE_NAME}.nodes.{node}:main' for node in NODES]
    return nodes + tools


cmdclass = {}
if _bdist_wheel is not None:

    class bdist_wheel_with_node_launchers(_bdist_wheel):
        """Build a wheel that also carries ``lib/halfev_ros/<node>`` launchers."""

        def run(self):
            build_base = self.get_finalized_command('build').build_base
            shim_dir = os.path.join(build_base, 'halfev_ros_node_launchers')
            os.makedirs(shim_dir, exist_ok=True)
            shims = []
            for node in NODES:
                path = os.path.join(shim_dir, node)
                with open(path, 'w', encoding='utf-8') as f:
                    f.write(SHIM_TEMPLATE.format(node=node, module=f'{PACKAGE_NAME}.nodes.{node}'))
                os.chmod(path, 0o755)  # the wheel keeps the executable bit
                shims.append(os.path.relpath(path, HERE))
            self.distribution.data_files.append((os.path.join('lib', PACKAGE_NAME), shims))
            super().run()

    cmdclass['bdist_wheel'] = bdist_wheel_with_node_launchers


setup(
    name=PACKAGE_NAME,
    version=read_version(),
    packages=find_packages(include=[PACKAGE_NAME, PACKAGE_NAME + '.*']),
    data_files=data_files(),
    # Runtime dependencies (rclpy, message packages, numpy, ...) come from
    # package.xml under ROS or from requirements.txt in a venv.
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='halfev_ros maintainers',
    maintainer_email='halfev_ros@example.invalid',
    description='ROS 2 simulation of an electric-vehicle drive ECU closing its '
    'control loops over ROS 2 topics.',
    license='Apache-2.0',
    extras_require={'test': ['pytest', 'pytest-timeout']},
    # the pytest plugin (fixture halfev_graph) of halfev_ros.testing, found by any pytest run
    entry_points={'console_scripts': console_scripts(),
                  'pytest11': [f'{PACKAGE_NAME} = {PACKAGE_NAME}.testing.plugin']},
    cmdclass=cmdclass,
)
