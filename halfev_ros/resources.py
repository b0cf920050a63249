# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Where the package's data lives: ``share/halfev_ros`` (config, cycles, sample bags).

One resolver for every layer. Run from a source checkout (the package
imported from a tree that has ``package.xml`` and ``config/`` beside it),
the checkout's own files are used, so code and data always match; otherwise
the installed share directory found through the ament index (colcon, or pip
into a venv whose prefix is on ``AMENT_PREFIX_PATH``), and failing that
``<sys.prefix>/share/halfev_ros``, where ``pip install`` puts it.
"""

import functools
import os
import sys

PACKAGE = "halfev_ros"


def _source_tree():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if os.path.isfile(os.path.join(root, "package.xml")) and os.path.isdir(
        os.path.join(root, "config")
    ):
        return root
    return None


@functools.cache
def share_dir():
    """The directory holding ``package.xml``, ``config/`` and ``bags/`` of this package."""
    src = _source_tree()
    if src is not None:
        return src
    try:
        from ament_index_python.packages import get_package_share_directory

        return get_package_share_directory(PACKAGE)
    except Exception:  # noqa: BLE001 - no ament index, or the package is not registered in it
        return os.path.join(sys.prefix, "share", PACKAGE)


def config_dir(*parts):
    """``share/halfev_ros/config[/parts...]``: vehicles, ``scenarios/``, ``cycles/``."""
    return os.path.join(share_dir(), "config", *parts)


def bags_dir(*parts):
    """``share/halfev_ros/bags[/parts...]``: the sample logs."""
    return os.path.join(share_dir(), "bags", *parts)


def known_names(folder, suffix):
    """Sorted file stems in ``folder`` ending in ``suffix`` (empty when it does not exist)."""
    if not os.path.isdir(folder):
        return []
    return sorted(f[: -len(suffix)] for f in os.listdir(folder) if f.endswith(suffix))
