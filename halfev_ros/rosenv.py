# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Environment defaults that keep halfev_ros processes on this machine.

The tools and the launcher call :func:`apply_safe_defaults` before rclpy or node processes start:

* DDS discovery stays on the loopback interface unless the user chose a
  discovery range, and simulations of several users on one host or subnet do
  not see each other's topics;
* ``ament_index_python`` finds the package when it is installed in a Python
  virtual environment that was not "sourced" like a ROS workspace: pip puts the
  ament resource index under ``sys.prefix``;
* ROS's log files go to a private temporary directory unless ``ROS_HOME`` or
  ``ROS_LOG_DIR`` says otherwise.

It must not import rclpy: the environment has to be right before rclpy loads.
"""

import os
import sys
import tempfile

DISCOVERY_RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
# Older spelling of a discovery choice; setting it also counts as a choice.
LEGACY_LOCALHOST_ONLY = 'ROS_LOCALHOST_ONLY'
AMENT_PREFIX_PATH = 'AMENT_PREFIX_PATH'


def _same_path(a, b):
    return os.path.realpath(a) == os.path.realpath(b)


def default_ros_home():
    """Return a per-user directory under the system temp dir for ROS_HOME.

    The directory is created with mode 0700 when missing; if the shared name
    belongs to another user a fresh private directory is used instead.
    """
    uid = os.getuid() if hasattr(os, 'getuid') else None
    base = os.path.join(tempfile.gettempdir(), f'halfev_ros-{uid}')
    os.makedirs(base, mode=0o700, exist_ok=True)
    if uid is not None and os.stat(base).st_uid != uid:
        # Someone else owns the shared name: use a fresh private directory.
        base = tempfile.mkdtemp(prefix='halfev_ros-')
    path = os.path.join(base, 'ros_home')
    os.makedirs(path, mode=0o700, exist_ok=True)
    return path


def apply_safe_defaults(env=os.environ, prefix=None, ros_home=True):
    """Fill in DDS-safe and venv-friendly ROS variables in ``env``.

    Parameters
    ----------
    env : MutableMapping[str, str]
        Environment to update in place, ``os.environ`` by default; pass a
        copy (``dict(os.environ)``) to prepare the environment of a child
        process.
    prefix : str, optional
        Install prefix to make visible to ament_index (default ``sys.prefix``,
        where ``pip install`` puts ``share/ament_index``).
    ros_home : bool
        Also set ``ROS_HOME`` to :func:`default_ros_home` when neither
        ``ROS_HOME`` nor ``ROS_LOG_DIR`` is set.

    Returns
    -------
    MutableMapping[str, str]
        ``env`` itself, for chaining into ``subprocess`` calls.

    Variables the user already set are respected: the discovery range is only
    set to ``LOCALHOST`` when neither ``ROS_AUTOMATIC_DISCOVERY_RANGE`` nor
    ``ROS_LOCALHOST_ONLY`` is set to a non-empty value.
    """
    if not env.get(DISCOVERY_RANGE) and not env.get(LEGACY_LOCALHOST_ONLY):
        env[DISCOVERY_RANGE] = 'LOCALHOST'

    prefix = sys.prefix if prefix is None else prefix
    entries = [p for p in env.get(AMENT_PREFIX_PATH, '').split(os.pathsep) if p]
    if not any(_same_path(p, prefix) for p in entries):
        env[AMENT_PREFIX_PATH] = os.pathsep.join([prefix] + entries)

    if ros_home and not env.get('ROS_HOME') and not env.get('ROS_LOG_DIR'):
        env['ROS_HOME'] = default_ros_home()
    return env
