# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Drawing long series on a time axis: window slices, gaps, min/max envelopes, marks."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from halfev_ros.tools.report.common import FloatArray, Window, coverage

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from halfev_ros.tools.report.log import Log

MAX_POINTS = 6000                   # points per drawn line before drawing the envelope


def window_slice(t: FloatArray, window: Window | None) -> slice:
    """Index slice of sorted ``t`` covering ``window`` plus one sample either side."""
    if window is None:
        return slice(0, t.size)
    i0 = max(int(np.searchsorted(t, window[0], side="left")) - 1, 0)
    i1 = min(int(np.searchsorted(t, window[1], side="right")) + 1, t.size)
    return slice(i0, i1)


def pieces(t: FloatArray) -> list[slice]:
    """Slices of ``t`` split at gaps longer than ten typical steps (e.g. between the
    full-rate windows of a sample log)."""
    if t.size < 3:
        return [slice(0, t.size)]
    dt = np.diff(t)
    cut = np.flatnonzero(dt > 10.0 * np.median(dt)) + 1
    edges = [0, *cut.tolist(), t.size]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=False)]


def _windowed(t: npt.ArrayLike, y: npt.ArrayLike,
              window: Window | None) -> tuple[FloatArray, FloatArray]:
    """``t`` and ``y`` as floats, sliced to ``window`` (:func:`window_slice`)."""
    tf = np.asarray(t, dtype=np.float64)
    yf = np.asarray(y, dtype=np.float64)
    sl = window_slice(tf, window)
    return tf[sl], yf[sl]


def _envelope(t: FloatArray, y: FloatArray, points: int) -> tuple[FloatArray, FloatArray]:
    """Min/max of ``y`` per time bin (``points // 2`` bins), as a drawable zig-zag."""
    nb = max(points // 2, 1)
    span = t[-1] - t[0]
    if span <= 0 or t.size <= points:
        return t, y
    idx = np.minimum(((t - t[0]) / span * nb).astype(np.int64), nb - 1)
    starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
    lo = np.minimum.reduceat(y, starts)
    hi = np.maximum.reduceat(y, starts)
    tb = t[starts]
    return np.repeat(tb, 2), np.column_stack([lo, hi]).reshape(-1)


def drawable(t: npt.ArrayLike, y: npt.ArrayLike, window: Window | None = None,
             points: int = MAX_POINTS) -> tuple[FloatArray, FloatArray]:
    """``(t, y)`` to draw for ``window``: sliced, NaN between sample windows, and the
    min/max envelope when there are more than ``points`` samples."""
    t, y = _windowed(t, y, window)
    if not t.size:
        return t, y
    parts = pieces(t)
    share = max(points // max(len(parts), 1), 64)
    nan = np.full(1, np.nan)
    ts: list[FloatArray] = []
    ys: list[FloatArray] = []
    for p in parts:
        a, b = _envelope(t[p], y[p], share)
        ts += [a, nan]
        ys += [b, nan]
    return np.concatenate(ts[:-1]), np.concatenate(ys[:-1])


def plot(ax: Axes, t: npt.ArrayLike, y: npt.ArrayLike, window: Window | None, label: str | None,
         **kw: Any) -> int:
    """Draw ``y(t)`` (:func:`drawable`) on ``ax``; returns the number of points drawn."""
    tt, yy = drawable(t, y, window)
    if tt.size:
        ax.plot(tt, yy, label=label, linewidth=kw.pop("linewidth", 1.0), **kw)
    return tt.size


def no_data(ax: Axes, text: str) -> None:
    """Write ``text`` in the middle of an empty panel."""
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")


def partial(log: Log, name: str, window: Window | None) -> bool:
    """True when the current-loop series ``name`` covers under half of the shown time span."""
    t = log.fast[name][0]
    lo, hi = window if window is not None else (log.t[0], log.t[-1])
    inside = t[(t >= lo) & (t <= hi)]
    return inside.size > 1 and coverage(inside) < 0.5 * (hi - lo)


def partial_note(ax: Axes, top: bool = True) -> None:
    """Say that the current-loop series covers part of the span only (upper right, or lower
    right when an inset takes the upper right)."""
    ax.text(0.99, 0.98 if top else 0.02,
            "current-loop data in parts of this span only;\nzoom with --window T0:T1",
            transform=ax.transAxes, fontsize=7, color="0.35", ha="right",
            va="top" if top else "bottom")


def segment_marks(ax: Axes, log: Log, window: Window | None, names: bool = False) -> None:
    """A vertical line at the start of every scenario segment in ``window`` (and its name)."""
    for name, start, *_ in log.segments():
        if window is not None and not (window[0] <= start <= window[1]):
            continue
        if start > log.t[0]:
            ax.axvline(start, color="0.75", linewidth=0.8, zorder=0)
        if names:
            ax.text(start, 1.0, " " + name, transform=ax.get_xaxis_transform(), fontsize=7,
                    va="top", ha="left", color="0.35", rotation=0)


def binned_mean(t: npt.ArrayLike, y: npt.ArrayLike, window: Window | None = None,
                points: int = MAX_POINTS // 4) -> tuple[FloatArray, FloatArray]:
    """``(t, mean)`` of ``y`` per time bin (about ``points`` bins over the shown span; NaN
    between sample windows), for a dense series whose envelope is a solid band."""
    t, y = _windowed(t, y, window)
    if t.size <= points:
        return np.zeros(0), np.zeros(0)
    parts = pieces(t)
    nb = max(points // max(len(parts), 1), 16)
    nan = np.full(1, np.nan)
    ts: list[FloatArray] = []
    ys: list[FloatArray] = []
    for p in parts:
        tp, yp = t[p], y[p]
        span = tp[-1] - tp[0]
        if span <= 0:
            continue
        idx = np.minimum(((tp - tp[0]) / span * nb).astype(np.int64), nb - 1)
        starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
        counts = np.diff(np.r_[starts, tp.size])
        ends = np.r_[tp[starts[1:]], tp[-1]]
        ts += [0.5 * (tp[starts] + ends), nan]
        ys += [np.add.reduceat(yp, starts) / counts, nan]
    if not ts:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(ts[:-1]), np.concatenate(ys[:-1])


def plot_with_mean(ax: Axes, t: npt.ArrayLike, y: npt.ArrayLike, window: Window | None,
                   label: str, color: str, **kw: Any) -> int:
    """``y`` as a line; when it is dense enough to be drawn as its min/max envelope (a
    band, e.g. the commutation ripple of a current), the band pale and the mean per time
    bin as the line."""
    tm, ym = binned_mean(t, y, window)
    if not tm.size:
        return plot(ax, t, y, window, label, color=color, **kw)
    n = plot(ax, t, y, window, f"{label} (range)", color=color, alpha=0.3, linewidth=0.6)
    ax.plot(tm, ym, color=color, linewidth=kw.get("linewidth", 1.2), label=f"{label}, mean")
    return n
