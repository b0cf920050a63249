# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Drive cycles (speed schedules) shipped as CSV files in ``config/cycles/``.

File format: a header line naming at least the columns ``time_s`` (time, s)
and ``speed_mps`` (vehicle speed, m/s), then one row per sample. Time must
increase strictly; speeds must be finite and >= 0. Blank lines and lines
starting with ``#`` are ignored. The shipped cycles are sampled at 1 Hz as
published; see ``config/cycles/README.md`` for their sources and licences.
"""

import csv
import math
import os
from pathlib import Path

import numpy as np
import numpy.typing as npt

from halfev_ros.errors import UserError
from halfev_ros.resources import config_dir

TIME_COLUMN = "time_s"
SPEED_COLUMN = "speed_mps"


class CycleError(UserError, ValueError):
    """A drive cycle file is missing or malformed; the message names file and line."""


def cycle_dirs() -> list[Path]:
    """The directory of the shipped drive cycles (``config/cycles``)."""
    return [Path(config_dir("cycles"))]


def available_cycles() -> list[str]:
    """Sorted names of the shipped drive cycles (file stems of ``*.csv``)."""
    names: set[str] = set()
    for d in cycle_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.csv"))
    return sorted(names)


def cycle_path(name_or_path: str | os.PathLike[str]) -> Path:
    """Path of a cycle given by name (``"udds"``) or by a path to a CSV file."""
    path = Path(name_or_path)
    if path.suffix == ".csv" or len(path.parts) > 1:
        if not path.is_file():
            raise CycleError(f"drive cycle file {path} does not exist")
        return path
    for d in cycle_dirs():
        candidate = d / f"{name_or_path}.csv"
        if candidate.is_file():
            return candidate
    known = ", ".join(available_cycles()) or "none found"
    raise CycleError(f"unknown drive cycle {str(name_or_path)!r}: expected one of {known} "
                     f"or a path to a .csv file")


def _parse_float(path, lineno, column, text):
    try:
        return float(text)
    except ValueError:
        raise CycleError(f"{path}:{lineno}: column {column!r}: expected a number, "
                         f"got {text!r}") from None


Cycle = tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]   # (t [s], v [m/s])


def load_cycle(name_or_path: str | os.PathLike[str]) -> Cycle:
    """Load a drive cycle.

    Args:
        name_or_path: a shipped cycle name (see :func:`available_cycles`) or a
            path to a CSV file with columns ``time_s`` and ``speed_mps``.

    Returns:
        ``(t, v)``: float numpy arrays of time, s, and speed, m/s.

    Raises:
        CycleError: the file is missing, or a line is malformed (missing
            column, non-numeric or non-finite value, time not strictly
            increasing, negative speed, fewer than two samples); the message
            gives ``file:line``.
    """
    path = cycle_path(name_or_path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            # line_num is the editor line (from 1) where the row ends.
            rows = [(reader.line_num, row) for row in reader]
    except OSError as exc:
        raise CycleError(f"{path}: cannot read: {exc.strerror}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise CycleError(f"{path}: not a readable CSV text file: {exc}") from None
    content = [(lineno, row) for lineno, row in rows
               if any(c.strip() for c in row) and not row[0].lstrip().startswith("#")]
    if not content:
        raise CycleError(f"{path}: empty file, expected a header with columns "
                         f"{TIME_COLUMN},{SPEED_COLUMN}")
    header_line, header = content[0]
    header = [c.strip() for c in header]
    for column in (TIME_COLUMN, SPEED_COLUMN):
        if column not in header:
            raise CycleError(f"{path}:{header_line}: header has no column {column!r} "
                             f"(found {','.join(header)}; expected {TIME_COLUMN},{SPEED_COLUMN})")
    it, iv = header.index(TIME_COLUMN), header.index(SPEED_COLUMN)
    t: list[float] = []
    v: list[float] = []
    for lineno, row in content[1:]:
        if len(row) != len(header):
            raise CycleError(f"{path}:{lineno}: expected {len(header)} columns "
                             f"({','.join(header)}), got {len(row)}")
        ti = _parse_float(path, lineno, TIME_COLUMN, row[it])
        vi = _parse_float(path, lineno, SPEED_COLUMN, row[iv])
        if not math.isfinite(ti):
            raise CycleError(f"{path}:{lineno}: {TIME_COLUMN} must be finite, got {row[it]!r}")
        if not math.isfinite(vi):
            raise CycleError(f"{path}:{lineno}: {SPEED_COLUMN} must be finite, got {row[iv]!r}")
        if vi < 0.0:
            raise CycleError(f"{path}:{lineno}: {SPEED_COLUMN} must be >= 0 m/s, got {vi!r}")
        if t and ti <= t[-1]:
            raise CycleError(f"{path}:{lineno}: {TIME_COLUMN} must increase strictly, "
                             f"got {ti!r} after {t[-1]!r}")
        t.append(ti)
        v.append(vi)
    if len(t) < 2:
        raise CycleError(f"{path}: expected at least two samples, got {len(t)}")
    return np.asarray(t, dtype=float), np.asarray(v, dtype=float)


def cycle_speed(t_query: float | npt.NDArray[np.float64], t: npt.NDArray[np.float64],
                v: npt.NDArray[np.float64]) -> float | npt.NDArray[np.float64]:
    """Speed of the cycle at time(s) ``t_query``, m/s, by linear interpolation.

    Before the first sample the first speed holds, after the last sample the
    last speed (zero for the shipped cycles, which end at rest). A scalar
    query returns a float, an array query an array of the same shape.
    """
    result = np.interp(t_query, t, v)
    return float(result) if np.ndim(result) == 0 else result


def cycle_distance(t: npt.ArrayLike, v: npt.ArrayLike) -> float:
    """Distance driven over the cycle, m (trapezoidal integral of v over t)."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)))


# The phases of the shipped cycles as their regulations define them: (name, start s, end s)
# of the cycle's own time. WLTC class 3b: UN GTR No. 15 Annex 1; UDDS: the two "bags" of
# the FTP (40 CFR 86.137), the first 505 s (cold-start transient) and the rest (stabilized).
CYCLE_PHASES = {
    "wltc_class3b": (("Low", 0.0, 589.0), ("Medium", 589.0, 1022.0),
                     ("High", 1022.0, 1477.0), ("Extra High", 1477.0, 1800.0)),
    "udds": (("Phase 1 (transient, 0-505 s)", 0.0, 505.0),
             ("Phase 2 (stabilized, 505-1369 s)", 505.0, 1369.0)),
}


def cycle_phases(name_or_path: str | os.PathLike[str]) -> tuple[tuple[str, float, float], ...]:
    """The phases ``((name, start s, end s), ...)`` of a shipped cycle named (or whose file
    stem is) ``name_or_path``; empty for a cycle without defined phases."""
    return CYCLE_PHASES.get(Path(str(name_or_path)).stem, ())
