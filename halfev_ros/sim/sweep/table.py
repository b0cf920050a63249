# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The results table of a sweep: ``results.csv`` and ``results.parquet`` in the output folder.

``results.csv`` is appended and flushed as each point finishes, so a crash
loses no finished point; it is also what a resumed sweep reads back. The
Parquet file is rewritten whole (to a temporary file, then renamed) every few
seconds and at the end; the last write sorts the rows by point and drops any
row whose inputs the spec no longer yields.
"""

import csv
import math
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, TextIO

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from halfev_ros.sim.sweep.spec import SpecError

CSV_NAME = "results.csv"
PARQUET_NAME = "results.parquet"
HEAD_COLUMNS = ("point", "hash", "status", "error")
TAIL_COLUMNS = ("wall_time_s", "bag")
_ARROW = {float: pa.float64(), int: pa.int64(), str: pa.string(), bool: pa.bool_()}
# seconds between two rewrites of the Parquet file while a sweep runs
PARQUET_INTERVAL = 2.0


def _parse(kind, text):
    if kind is float:
        return float(text) if text != "" else math.nan
    if kind is int:
        return int(text)
    if kind is bool:
        return text == "True"
    return text


class ResultsTable:
    """Rows of one sweep, keyed by point hash (the latest row of a hash wins)."""

    def __init__(self, out_dir: str, axis_types: Mapping[str, type], metrics: Sequence[str]):
        """:param axis_types: {"node.key": python type of the parameter}, in column order"""
        self.out_dir = out_dir
        self.types = {"point": int, "hash": str, "status": str, "error": str}
        self.types.update(axis_types)
        self.types.update({m: float for m in metrics})
        self.types.update({"wall_time_s": float, "bag": str})
        self.columns = list(self.types)
        self.by_hash: dict[str, dict[str, Any]] = {}
        self._fh: TextIO | None = None
        self._writer: Any = None   # a csv writer on _fh while open
        self._parquet_at = 0.0
        self._dirty = False

    @property
    def csv_path(self) -> str:
        return os.path.join(self.out_dir, CSV_NAME)

    @property
    def parquet_path(self) -> str:
        return os.path.join(self.out_dir, PARQUET_NAME)

    def open(self) -> "ResultsTable":
        """Read back the rows of an earlier run, then open the CSV for appending."""
        os.makedirs(self.out_dir, exist_ok=True)
        path = self.csv_path
        if os.path.isfile(path):
            self._read_existing(path)
        fh = open(path, "a", encoding="utf-8", newline="")  # noqa: SIM115 - closed by its owner
        self._fh, self._writer = fh, csv.writer(fh)
        # a new file, or one a run left before its header line was complete
        if os.path.getsize(path) == 0:
            self._writer.writerow(self.columns)
            fh.flush()
        return self

    def _read_existing(self, path):
        with open(path, "rb+") as fh:
            data = fh.read()
            # a crash in the middle of a row leaves a partial last line: drop it
            if data and not data.endswith(b"\n"):
                fh.truncate(data.rfind(b"\n") + 1)
        with open(path, encoding="utf-8", newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                return
            if header != self.columns:
                raise SpecError(f"{path}: holds a table with other columns ({header}); use "
                                f"another --out")
            for fields in reader:
                if len(fields) != len(self.columns):
                    continue
                try:
                    row = {c: _parse(self.types[c], f)
                           for c, f in zip(self.columns, fields, strict=False)}
                except ValueError:
                    continue
                self.by_hash[row["hash"]] = row

    def add(self, row: dict[str, Any]) -> None:
        """Append one finished row (a dict with every column); the table is open."""
        if self._fh is None:
            raise RuntimeError("ResultsTable.add before open()")
        self._writer.writerow([row.get(c, "") for c in self.columns])
        self._fh.flush()
        self.by_hash[row["hash"]] = row
        self._dirty = True
        now = time.monotonic()
        if now - self._parquet_at >= PARQUET_INTERVAL:
            self._write_parquet(sorted(self.by_hash.values(), key=lambda r: r["point"]))
            self._parquet_at = now

    def _arrow_table(self, rows):
        schema = pa.schema([(c, _ARROW[self.types[c]]) for c in self.columns])
        return pa.Table.from_pydict({c: [r.get(c) for r in rows] for c in self.columns}, schema)

    def _write_parquet(self, rows):
        tmp = self.parquet_path + ".tmp"
        pq.write_table(self._arrow_table(rows), tmp)
        os.replace(tmp, self.parquet_path)
        self._dirty = False

    def close(self, points: Iterable[Any]) -> list[dict[str, Any]]:
        """Final write of both files: one row per point of ``points`` that has one, in order."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        rows: list[dict[str, Any]] = []
        for p in points:
            row = self.by_hash.get(p.hash)
            if row is not None:
                rows.append({**row, "point": p.index})
        tmp = self.csv_path + ".tmp"
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(self.columns)
            writer.writerows([r.get(c, "") for c in self.columns] for r in rows)
        os.replace(tmp, self.csv_path)
        self._write_parquet(rows)
        return rows


def read_results(out_dir: str) -> dict[str, list[Any]]:
    """{column: list of values} of a sweep's results (the Parquet file, else the CSV)."""
    parquet = os.path.join(out_dir, PARQUET_NAME)
    if os.path.isfile(parquet):
        return pq.read_table(parquet).to_pydict()
    path = os.path.join(out_dir, CSV_NAME)
    if not os.path.isfile(path):
        raise SpecError(f"{out_dir}: no {PARQUET_NAME} or {CSV_NAME} (not a sweep output folder)")
    return pacsv.read_csv(path).to_pydict()
