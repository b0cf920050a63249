# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The options of ``halfev-report`` checked against the bag's summary, before any message is
read: a wrong ``--window``, ``--csv`` topic or ``--out`` is refused in a second, not after
the half minute a long bag takes to decode, and before anything is written.

The report's outputs in ``--out`` replace those of the earlier report there: the files it
wrote are listed in ``.halfev-report-files``, and those this report does not write again
are removed once it is complete (other files of the folder are left alone).
"""

import os
from collections.abc import Iterable, Sequence

from halfev_ros.io import bag
from halfev_ros.io.atomic import atomic_file
from halfev_ros.tools.report.common import ReportError
from halfev_ros.tools.report.source import Topics, check_bag
from halfev_ros.tools.report.tables import DECODED_TYPES

# The list of the files the last report wrote into its --out folder.
MANIFEST = ".halfev-report-files"


def check_options(path: str | os.PathLike[str], namespace: str | None,
                  window: tuple[float, float] | None, csv_topics: Sequence[str], out: str) -> None:
    """:class:`ReportError` for an option the bag or the file system cannot satisfy."""
    path = os.fspath(path)
    if os.path.exists(out) and not os.path.isdir(out):
        raise ReportError(f"--out {out!r} exists and is not a directory")
    check_bag(path)
    summary, f = bag.read_summary(path)
    f.close()
    types = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    ns = namespace if namespace is not None else bag.custom_data(path).get("halfev.namespace")
    topics = Topics(types, ns)
    if namespace is not None:
        topics.check_namespace()
    for name in csv_topics:
        topic = topics.find(name)
        if topic is None:
            raise ReportError(f"--csv: topic {name!r} is not in the bag; its topics: "
                              f"{', '.join(sorted(types))}")
        if types[topic] not in bag.ARRAY_TYPES + DECODED_TYPES:
            raise ReportError(f"--csv: topic {topic!r} has type {types[topic]}; supported: "
                              f"{', '.join(bag.ARRAY_TYPES + DECODED_TYPES)}")
    stats = summary.statistics
    if window is not None and stats is not None and stats.message_count:
        t0, t1 = stats.message_start_time / 1e9, stats.message_end_time / 1e9
        if window[1] < t0 or window[0] > t1:
            raise ReportError(f"--window {window[0]:g}:{window[1]:g}: outside the log, which "
                              f"spans {t0:.3f} to {t1:.3f} s")


def remove_stale(out: str, written: Iterable[str]) -> None:
    """Remove the files of the earlier report in ``out`` that this one did not write (paths
    ``written``), and list this report's files for the next one."""
    names = {os.path.basename(p) for p in written}
    manifest = os.path.join(out, MANIFEST)
    try:
        with open(manifest, encoding="utf-8") as fh:
            earlier = {line.strip() for line in fh if line.strip()}
    except FileNotFoundError:
        earlier = set()
    for name in sorted(earlier - names):
        target = os.path.join(out, name)
        if os.path.basename(name) == name and os.path.isfile(target):   # own files only
            os.unlink(target)
    with atomic_file(manifest) as fh:
        fh.write("".join(f"{name}\n" for name in sorted(names)))
