# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Numeric topics of a bag to CSV, one row per distinct log time (sample and hold)."""

import csv
import os
from collections.abc import Iterable

import numpy as np

from halfev_ros.io.atomic import atomic_file
from halfev_ros.io.bag.arrays import TopicArrays, read_arrays
from halfev_ros.io.bag.base import BagError, BagPath


def csv_columns(topic: str, arrays: TopicArrays) -> list[str]:
    """CSV column names of one topic's ``TopicArrays`` (labels where the layout has them)."""
    if arrays.data.ndim == 1:
        return [topic]
    if arrays.labels and len(arrays.labels) == arrays.data.shape[1]:
        return [f"{topic}.{label}" for label in arrays.labels]
    return [f"{topic}[{i}]" for i in range(arrays.data.shape[1])]


def export_csv(bag: BagPath, topics: Iterable[str], out: str | os.PathLike[str]) -> int:
    """Write the numeric topics to a CSV file, one row per distinct log time.

    Each column holds the latest value of its topic at or before the row's time
    (sample and hold, as a subscriber sees it); empty before the first message.
    Column names: ``time`` (s), then ``topic`` for scalars, ``topic.label`` or
    ``topic[i]`` for multi-arrays. Returns the number of rows written.
    """
    series = [(topic, read_arrays(bag, topic)) for topic in topics]
    if not series:
        raise BagError("export_csv: no topics given")
    times = np.unique(np.concatenate([a.time_ns for _, a in series]))
    header = ["time"]
    blocks = []
    for topic, a in series:
        header += csv_columns(topic, a)
        values = a.data.reshape(a.data.shape[0], -1).astype(np.float64)
        idx = np.searchsorted(a.time_ns, times, side="right") - 1
        block = np.full((times.shape[0], values.shape[1]), np.nan)
        ok = idx >= 0
        block[ok] = values[idx[ok]]
        blocks.append(block)
    table = np.hstack(blocks) if blocks else np.zeros((times.shape[0], 0))
    with atomic_file(out, "w") as f:   # the file appears whole or not at all
        w = csv.writer(f)
        w.writerow(header)
        for t, row in zip(times, table, strict=False):
            w.writerow([f"{t / 1e9:.9f}"] + ["" if np.isnan(v) else repr(float(v)) for v in row])
    return int(times.shape[0])
