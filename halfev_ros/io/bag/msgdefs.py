# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Message definitions (rosbag2's ``ros2msg`` full text) and RIHS01 type hashes.

The text is that of the ``.msg`` files rosidl installs under
``<prefix>/share/<pkg>/msg``, concatenated as rosbag2's definition cache does
(root first, then every dependency once, depth first in sorted order, each
after a line of 80 ``=`` and ``MSG: pkg/Name``). rosbags parses the files for
the dependencies and computes the type hash from the same definitions, so the
hash is that of the installed interfaces and no ROS installation is needed.

rosbags' own ``generate_msgdef`` is not used for the text: it drops the
comments and blank lines of the ``.msg`` files, while rosbag2 stores them.
"""

import functools
import importlib.util
import os
import sys

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import Nodetype

from halfev_ros.io.bag.base import BagError

_DELIMITER = "=" * 80 + "\n"
_MAX_DEPTH = 50


def _share_dirs(package):
    """Candidate ``share/<package>`` directories, in ament search order."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        # <prefix>/lib/pythonX.Y/site-packages/<package>/__init__.py
        prefixes.append(os.path.normpath(os.path.join(os.path.dirname(spec.origin), *[".."] * 4)))
    return [os.path.join(p, "share", package) for p in prefixes]


def _full_name(type_name):
    """``pkg/msg/Name`` of ``pkg/Name`` or ``pkg/msg/Name``."""
    parts = type_name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3:
        return type_name
    raise BagError(f"message type {type_name!r} is not of the form pkg/msg/Name")


@functools.cache
def _load(type_name):
    """``(.msg text, {type: field descriptions})`` of one type, parsed by rosbags."""
    pkg, kind, name = type_name.split("/")
    for share in _share_dirs(pkg):
        path = os.path.join(share, kind, name + ".msg")
        if os.path.isfile(path):
            break
    else:
        raise BagError(f"no .msg file for {type_name!r} (looked in share/<pkg>/msg under "
                       f"AMENT_PREFIX_PATH and {sys.prefix}); install the message package")
    with open(path, encoding="utf-8") as f:
        text = f.read()
    try:
        types = get_types_from_msg(text, type_name)
    except Exception as exc:  # noqa: BLE001 - rosbags raises its own parser errors
        raise BagError(f"{path}: cannot parse the message definition ({exc})") from None
    return text, types


def _dependencies(type_name):
    """Sorted ``pkg/msg/Name`` of the message types the fields of ``type_name`` use."""
    _, types = _load(type_name)
    _, fields = types[type_name]
    deps = set()
    for _, (node, desc) in fields:
        if node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            node, desc = desc[0]
        if node == Nodetype.NAME:
            deps.add(desc)
    return sorted(deps)


def message_definition(type_name: str) -> str:
    """Full ``ros2msg`` text of ``type_name`` with its dependencies, as rosbag2 stores it."""
    root = _full_name(type_name)
    seen = set()

    def append(name, depth):
        if depth <= 0:
            raise BagError(f"message definition of {type_name!r} nests too deeply")
        out = _load(name)[0]
        for dep in _dependencies(name):
            if dep not in seen:
                seen.add(dep)
                short = dep.replace("/msg/", "/")
                out += "\n" + _DELIMITER + "MSG: " + short + "\n" + append(dep, depth - 1)
        return out

    return append(root, _MAX_DEPTH)


def _closure(root):
    """``{type: field descriptions}`` of ``root`` and every type it uses."""
    todo, types = [root], {}
    while todo:
        name = todo.pop()
        if name not in types:
            types.update(_load(name)[1])
            todo.extend(_dependencies(name))
    return types


def type_description_hash(type_name: str) -> str:
    """``RIHS01_...`` hash of ``type_name`` from its installed ``.msg`` files, or ``""``."""
    root = _full_name(type_name)
    try:
        types = _closure(root)
    except BagError:
        return ""
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store.hash_rihs01(root)
