# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""AC waveforms over long spans: the phase currents and the back-EMF.

Over a span of many electrical periods three phase waveforms drawn one over the
other become a solid block (the last one hides the others). There the report
draws instead the range of the phases per time bin as a light band, their RMS
(currents) or amplitude (EMF) as a line, and an inset of one electrical period
with each phase on its own line. Zoomed in (``--window``) to a few periods the
phases are drawn as lines, as before.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from halfev_ros.tools.report.draw import MAX_POINTS, pieces, window_slice

if TYPE_CHECKING:
    from collections.abc import Sequence
    from typing import Any

    import numpy.typing as npt
    from matplotlib.axes import Axes

    from halfev_ros.tools.report.common import FloatArray, Window

MAX_PERIODS = 30        # electrical periods in a span above which the span is summarized
# inset axes, fraction of the panel (x, y, w, h): right of the panel, below its legend, so
# the y axis keeps the data's range and the inset covers none of it
INSET_BOUNDS = (1.09, 0.0, 0.24, 0.52)
INSET_SEARCH = 2000     # samples either side of the middle searched for the inset's period


def rising_edges(y: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """Indices where ``y`` goes above half its typical amplitude after having been below
    minus half of it: one per electrical period of a phase waveform (six-step currents
    rest at zero for a third of the period, so plain zero crossings would count twice).
    The typical amplitude is the 90th percentile of ``|y|``: a short fault transient
    does not raise it above what the rest of the span reaches."""
    y = np.asarray(y, dtype=np.float64)
    if y.size < 3:
        return np.zeros(0, dtype=np.int64)
    h = 0.5 * float(np.percentile(np.abs(y), 90))
    if not h > 0:
        return np.zeros(0, dtype=np.int64)
    level = np.where(y > h, 1, np.where(y < -h, -1, 0))
    idx = np.flatnonzero(level)
    if idx.size < 2:
        return np.zeros(0, dtype=np.int64)
    lv = level[idx]
    return idx[1:][(lv[1:] == 1) & (lv[:-1] == -1)]


def many_periods(t: npt.ArrayLike, y: npt.ArrayLike, window: Window | None) -> bool:
    """True when phase ``y`` sampled at ``t`` goes through more than :data:`MAX_PERIODS`
    electrical periods in ``window`` (None: all of ``t``)."""
    sl = window_slice(np.asarray(t, dtype=np.float64), window)
    return rising_edges(np.asarray(y)[sl]).size > MAX_PERIODS


def _bins(t: FloatArray, y: FloatArray, window: Window | None,
          points: int = MAX_POINTS) -> tuple[FloatArray, ...]:
    """Per time bin of ``y`` (rows: samples, columns: phases), all phases together: the
    bin start times, the low and the high, the RMS and the amplitude (largest ``|y|``);
    NaN between the pieces of a gapped series."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64).reshape(t.size, -1)
    sl = window_slice(t, window)
    t, y = t[sl], y[sl]
    per_sample = (y.min(axis=1), y.max(axis=1), np.mean(np.square(y), axis=1),
                  np.max(np.abs(y), axis=1))
    reducers = (np.minimum.reduceat, np.maximum.reduceat, np.add.reduceat, np.maximum.reduceat)
    parts = pieces(t) if t.size else []
    nb = max(points // (2 * max(len(parts), 1)), 16)
    cols: list[list[FloatArray]] = [[] for _ in range(5)]
    for p in parts:
        tp = t[p]
        span = tp[-1] - tp[0]
        idx = (np.minimum(((tp - tp[0]) / span * nb).astype(np.int64), nb - 1) if span > 0
               else np.zeros(tp.size, dtype=np.int64))
        starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
        counts = np.diff(np.r_[starts, tp.size])
        values = [tp[starts]] + [f(x[p], starts)
                                 for f, x in zip(reducers, per_sample, strict=True)]
        values[3] = np.sqrt(values[3] / counts)
        for col, v in zip(cols, values, strict=False):
            col += [v, np.full(1, np.nan)]
    if not parts:
        return (t,) * 5
    return tuple(np.concatenate(col[:-1]) for col in cols)


def summarized_phases(ax: Axes, t: FloatArray, y: FloatArray, window: Window | None,
                      names: Sequence[str], level: str) -> int:
    """Over a long span: the range of the phases ``y`` per time bin as a band, and their
    ``level`` per bin as a line, ``"rms"`` (currents) or ``"amplitude"`` (EMF: largest
    ``|y|``); returns the bins drawn."""
    tb, lo, hi, rms, amp = _bins(t, y, window)
    if tb.size:
        ax.fill_between(tb, lo, hi, linewidth=0, step="post", color="tab:blue", alpha=0.22,
                        label=f"range of {names}")
        if level == "rms":
            ax.step(tb, rms, where="post", color="tab:blue", linewidth=1.0,
                    label=f"RMS of {names}")
        else:
            ax.step(tb, amp, where="post", color="tab:blue", linewidth=1.0,
                    label=f"amplitude max |{names}|")
    return tb.size


def _finest_run(t: FloatArray) -> slice:
    """Slice of the longest run of ``t`` sampled at its finest step (a sample log is
    decimated between its full-rate windows; a period there would be aliased)."""
    dt = np.diff(t)
    fine = np.r_[False, dt <= 1.5 * float(np.min(dt)), False]
    edges = np.flatnonzero(np.diff(fine.astype(np.int8)))
    starts, stops = edges[::2], edges[1::2]
    k = int(np.argmax(stops - starts))
    return slice(int(starts[k]), int(stops[k]) + 1)


def _search_span(t: FloatArray, window: Window | None) -> tuple[int, int] | None:
    """Samples ``[a, b)`` searched for one period: up to :data:`INSET_SEARCH` either side of
    the middle of the longest finest-sampled run in ``window`` (the amplitude there sets
    the threshold); None with fewer than 3 samples in ``window``."""
    sl = window_slice(t, window)
    if sl.stop - sl.start < 3:
        return None
    run = _finest_run(t[sl])
    a, b = sl.start + run.start, sl.start + run.stop
    mid = (a + b) // 2
    return max(a, mid - INSET_SEARCH), min(b, mid + INSET_SEARCH)


def _one_period(t: FloatArray, y: FloatArray, window: Window | None) -> slice | None:
    """Slice of one electrical period of phase column 0 of ``y``, in the middle of the
    longest finest-sampled run of ``window``; None when there is no whole period."""
    t = np.asarray(t, dtype=np.float64)
    span = _search_span(t, window)
    if span is None:
        return None
    a, b = span
    edges = rising_edges(y[a:b, 0]) + a
    if edges.size < 2:
        return None
    k = min(int(np.searchsorted(edges, (a + b) // 2)), edges.size - 2)
    return slice(int(edges[k]), int(edges[k + 1]) + 1)


def period_inset(ax: Axes, t: FloatArray, y: FloatArray, window: Window | None,
                 names: Sequence[str], unit: str, colors: Sequence[str] | None = None,
                 marker: str | None = None, period: slice | None = None,
                 note: str | None = None) -> Axes | None:
    """Inset of one electrical period of the phases ``y`` (columns named ``names``) in
    ``window`` with each phase as a line; nothing when no whole period is found.
    ``period``: the slice of that period when the caller found it; ``note``: what the
    samples are, under the title."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64).reshape(t.size, -1)
    sl = _one_period(t, y, window) if period is None else period
    if sl is None:
        return None
    inset = ax.inset_axes(INSET_BOUNDS)
    tt = (t[sl] - t[sl][0]) * 1e3
    for i, name in enumerate(names):
        kw: dict[str, Any] = {"color": colors[i]} if colors else {}
        inset.plot(tt, y[sl, i], linewidth=0.9, label=name, marker=marker, markersize=2, **kw)
    inset.set_title(f"one electrical period at t = {t[sl][0]:.3f} s"
                    + (f"\n{note}" if note else ""), fontsize=7)
    inset.set_xlabel("ms", fontsize=7, labelpad=1)
    inset.set_ylabel(unit, fontsize=7, labelpad=1)
    inset.tick_params(labelsize=6)
    inset.grid(True, alpha=0.3)
    inset.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.28), frameon=False,
                 ncol=len(names))
    return inset


# sector index (0..5, theta_e + hall_offset in [k*60, (k+1)*60) deg) of each Hall code
_SECTOR_OF = np.full(8, -1, dtype=np.int64)
for _k, _code in enumerate((0b100, 0b110, 0b010, 0b011, 0b001, 0b101)):
    _SECTOR_OF[_code] = _k
del _k, _code


def hall_angle(t: FloatArray, codes: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Electrical angle ``theta_e + hall_offset`` [rad, unwrapped] at the Hall edges:
    ``(edge times, angles)``; an edge is placed halfway between the last sample of a
    sector and the first of the next (forward or backward by one sector; an invalid code
    or a jump of more sectors breaks the count and starts it again)."""
    sector = _SECTOR_OF[np.asarray(codes, dtype=np.int64)]
    change = np.flatnonzero(sector[1:] != sector[:-1]) + 1
    times, angles = [], []
    angle = None
    for i in change.tolist():
        a, b = int(sector[i - 1]), int(sector[i])
        step = (b - a) % 6
        if a < 0 or b < 0 or step not in (1, 5):
            angle = None
            continue
        edge = (b if step == 1 else a) * (np.pi / 3.0)
        # the same edge crossed back (a reversal) keeps its angle
        angle = edge if angle is None else edge + 2 * np.pi * round((angle - edge) / (2 * np.pi))
        times.append(0.5 * (t[i - 1] + t[i]))
        angles.append(angle)
    return np.asarray(times), np.asarray(angles)


def hall_emf_period(th: npt.ArrayLike, codes: npt.ArrayLike, t_speed: FloatArray,
                    w_m: FloatArray, ke: float, hall_offset: float,
                    window: Window | None) -> tuple[FloatArray, FloatArray] | None:
    """One electrical period of the back-EMF at the current-loop samples, from the Hall
    edges (current loop) and the rotor speed: ``(t, columns Eab and ea [V])`` or None.

    Between two edges the angle runs linearly in time; ``e_k = Ke*w_m*F(theta_e -
    k*2pi/3)`` with the model's trapezoid F (:mod:`halfev_ros.model.plant.motor`), ``w_m``
    [rad/s] the speed-loop rotor speed interpolated.
    """
    from halfev_ros.model.plant.motor import trapezoid

    th = np.asarray(th, dtype=np.float64)
    span = _search_span(th, window)
    if span is None:
        return None
    a, b = span
    te, ang = hall_angle(th[a:b], np.asarray(codes)[a:b])
    if te.size < 8:
        return None
    # a whole period: from an edge to the edge six sectors further, about the middle
    k = min(max(int(np.searchsorted(te, th[(a + b) // 2])) - 3, 0), te.size - 7)
    if abs(ang[k + 6] - ang[k]) < 2 * np.pi - 1e-9:
        return None
    m = (th >= te[k]) & (th <= te[k + 6])
    t = th[m]
    theta = np.interp(t, te[k:k + 7], ang[k:k + 7]) - hall_offset
    w = np.interp(t, t_speed, w_m)
    f = np.vectorize(trapezoid, otypes=[float])
    ea = ke * w * f(theta)
    eb = ke * w * f(theta - 2.0 * np.pi / 3.0)
    return t, np.column_stack([ea - eb, ea])


def headroom(ax: Axes, share: float = 0.75) -> None:
    """Raise the top of the y axis so that an inset in the upper part of the panel clears
    the data."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + share * (hi - lo))
