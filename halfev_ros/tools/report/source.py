# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Opening a bag for the report: checks with a fix in the message, and topic lookup."""

import os
from collections.abc import Mapping
from typing import Literal, overload

from halfev_ros.io import bag
from halfev_ros.tools.report.common import ReportError


def check_bag(path: str | os.PathLike[str]) -> str:
    """The bag's MCAP file path; :class:`ReportError` if it is missing, not a bag or truncated."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise ReportError(f"bag {path!r}: no such file or directory"
                          f"{bag.sim_run_without_bag(os.path.dirname(path) or '.')}")
    try:
        mcap = bag.mcap_path(path)
    except bag.BagError as exc:
        raise ReportError(f"{exc}; expected a bag directory (metadata.yaml and a .mcap file) "
                          "or an .mcap file") from None
    with open(mcap, "rb") as f:
        head = f.read(len(bag.MAGIC))
        f.seek(0, os.SEEK_END)
        size = f.tell()
        tail = b""
        if size >= 2 * len(bag.MAGIC):
            f.seek(-len(bag.MAGIC), os.SEEK_END)
            tail = f.read()
    if head != bag.MAGIC:
        raise ReportError(f"{mcap!r} is not an MCAP file (wrong magic bytes); "
                          "expected a rosbag2 bag in MCAP storage")
    if tail != bag.MAGIC:
        raise ReportError(f"{mcap!r} is truncated (the writer did not finish, e.g. a killed "
                          f"recording); make it readable with: halfev-bag recover {path}")
    return mcap


class Topics:
    """Finds a contract topic (``plant_state``) among the bag's topics (``/car1/plant_state``)."""

    def __init__(self, types: Mapping[str, str], namespace: str | None = None) -> None:
        self.types = dict(types)
        self.namespace = (namespace or "").rstrip("/")

    def check_namespace(self, option: str = "--namespace") -> None:
        """:class:`ReportError` unless some topic of the bag lies under the namespace (a
        namespace given by the user must not silently fall back to another one)."""
        prefix = self.namespace + "/"
        if any(t.startswith(prefix) for t in self.types):
            return
        spaces = sorted({t.rsplit("/", 1)[0] or "/" for t in self.types})
        raise ReportError(f"{option} {self.namespace or '/'!r}: the bag has no topic under it; "
                          f"its namespaces: {', '.join(spaces) or 'none'}")

    @overload
    def find(self, name: str, required: Literal[True]) -> str: ...
    @overload
    def find(self, name: str, required: bool = False) -> str | None: ...
    def find(self, name: str, required: bool = False) -> str | None:
        """Full name of topic ``name`` (relative or absolute), or ``None`` if absent."""
        if name.startswith("/") and name in self.types:
            return name
        base = name.strip("/")
        for candidate in (f"{self.namespace}/{base}" if self.namespace else None, "/" + base):
            if candidate in self.types:
                return candidate
        hits = sorted(t for t in self.types if t.endswith("/" + base))
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise ReportError(f"topic {name!r} is in several namespaces ({', '.join(hits)}); "
                              "choose one with --namespace")
        if required:
            raise ReportError(f"the bag has no {name!r} topic (needed for the report); "
                              f"its topics: {', '.join(sorted(self.types)) or 'none'}")
        return None
