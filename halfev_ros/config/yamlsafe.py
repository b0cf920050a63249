# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The one YAML loader of the package: ``yaml.safe_load`` with bounds on size and expansion.

Every YAML the package reads (vehicle, scenario, params and sweep files, a bag's
metadata and stored records, ``--set`` values) goes through :func:`load_yaml`.
A small file can still describe a huge document: aliases (``*a``) repeat an
anchored node, and nine levels of ten repeats each ("billion laughs") make
10**9 nodes out of 1 kB. Python shares the repeated objects, but every later
walk over the data (checks, copies, dumps) pays for the full expansion. The
loader counts each node with the size it has once its aliases are expanded and
refuses a document above :data:`MAX_NODES` while composing it, before any
object is built; the text itself is refused above :data:`MAX_BYTES`.
"""

from typing import IO, Any

import yaml

# Bytes of YAML text accepted (the shipped files are a few kB; a bag's metadata some 100 kB).
MAX_BYTES = 8 * 1024 * 1024
# Nodes (scalars, lists, mappings) a document may hold once its aliases are expanded.
MAX_NODES = 500_000


class YAMLLimitError(yaml.YAMLError):
    """A YAML document over the bounds; a YAMLError, so every caller's handler reports it."""


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that weighs each composed node by its expanded size (aliases included)."""

    def __init__(self, stream, max_nodes):
        super().__init__(stream)
        self._max_nodes = max_nodes
        self._weight = {}        # id(node) -> expanded size; an alias returns its anchor's node
        self._nodes = []         # keeps the weighed nodes alive, so their ids stay unique

    def compose_node(self, parent, index):
        node = super().compose_node(parent, index)
        # None: nothing to compose; an alias: its size was counted with its anchor
        if node is None or id(node) in self._weight:
            return node
        weight = 1
        if isinstance(node, yaml.SequenceNode):
            weight += sum(self._weight.get(id(child), 1) for child in node.value)
        elif isinstance(node, yaml.MappingNode):
            weight += sum(self._weight.get(id(k), 1) + self._weight.get(id(v), 1)
                          for k, v in node.value)
        if weight > self._max_nodes:
            raise YAMLLimitError(
                f"YAML refused: its aliases expand it to more than {self._max_nodes} nodes "
                f"(at line {node.start_mark.line + 1}; the package's files hold a few hundred)")
        self._weight[id(node)] = weight
        self._nodes.append(node)
        return node


def load_yaml(source: str | bytes | IO[str], max_bytes: int = MAX_BYTES,
              max_nodes: int = MAX_NODES) -> Any:
    """The Python data of YAML ``source`` (str, bytes or a text file), bounded.

    Raises :class:`YAMLLimitError` (a ``yaml.YAMLError``) for text over ``max_bytes``,
    a document over ``max_nodes`` expanded nodes, or nesting too deep to compose.
    """
    if hasattr(source, "read"):
        source = source.read(max_bytes + 1)
    if len(source) > max_bytes:
        raise YAMLLimitError(f"YAML refused: larger than {max_bytes // (1024 * 1024)} MiB")
    loader = _BoundedLoader(source, max_nodes)
    try:
        return loader.get_single_data()
    except RecursionError:
        raise YAMLLimitError("YAML refused: nested too deeply") from None
    finally:
        loader.dispose()
