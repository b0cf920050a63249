# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Figures of a sweep's results table: metric vs an axis, heatmap, Pareto front.

Every metric counts lower as better (errors, overshoot, settling, slip,
currents, saturation, energy). Failed and diverged points are left out of the
statistics and counted in the titles.
"""

import math
import os
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from halfev_ros.io.atomic import atomic_path

# an axis with at most this many distinct values is grouped by value, else binned
FloatArray = npt.NDArray[np.float64]
MAX_LEVELS = 15
# bins of an axis with more distinct values (equal counts: quantile edges)
BINS = 10
# an axis of positive values spanning this ratio or more is drawn on a log scale
LOG_SPAN = 30.0
# cells of a heatmap up to which every cell is annotated with its value
ANNOTATE_CELLS = 144


# unit of a metric column by the end of its name (sim.sweep.metrics names them so)
_METRIC_UNITS = (("_kmh", "km/h"), ("_Wh", "Wh"), ("_Nm", "N m"), ("_A", "A"), ("_s", "s"),
                 ("_m", "m"), ("_pct", "%"), ("Wh_per_km", "Wh/km"), ("_share", "1"),
                 ("slip", "1"))


def metric_label(name: str) -> str:
    """``name [unit]`` of a metric column (``max_abs_speed_error_kmh [km/h]``)."""
    for suffix, unit in _METRIC_UNITS:
        if name.endswith(suffix):
            return f"{name} [{unit}]"
    return name


def axis_label(key: str) -> str:
    """``key [unit]`` of a sweep axis ``node.parameter`` (the parameter's unit, ``1`` for a
    number without one), else ``key``."""
    from halfev_ros.config.params import NODE_SPECS, SHARED
    node, _, name = key.partition(".")
    spec = NODE_SPECS.get(node, {}).get(name) or SHARED.get(name)
    if spec is None or spec.type not in (int, float):
        return key
    return f"{key} [{spec.unit or '1'}]"


def _save(plt: Any, fig: Any, path: str) -> None:
    """Lay ``fig`` out, write it to ``path`` (temp name + rename) and close it."""
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format=os.path.splitext(path)[1][1:] or None)
    plt.close(fig)


def _plt() -> Any:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def numeric(values: Iterable[Any]) -> FloatArray | None:
    """A float array of ``values``, or None when they are not numbers (e.g. a string axis)."""
    try:
        return np.array([math.nan if v is None else float(v) for v in values])
    except (TypeError, ValueError):
        return None


def levels(x: FloatArray) -> tuple[FloatArray, list[str], npt.NDArray[np.int64]]:
    """(centres, labels, group index per point) of an axis: its values, or quantile bins."""
    finite = x[np.isfinite(x)]
    uniq = np.unique(finite)
    if uniq.size <= MAX_LEVELS:
        index = np.searchsorted(uniq, x)
        index[~np.isfinite(x)] = -1
        return uniq, [f"{u:g}" for u in uniq], index
    edges = np.unique(np.quantile(finite, np.linspace(0.0, 1.0, BINS + 1)))
    index = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
    index[~np.isfinite(x)] = -1
    centres = np.array([np.median(x[index == i]) if np.any(index == i) else math.nan
                        for i in range(edges.size - 1)])
    labels = [f"{a:.3g}-{b:.3g}" for a, b in zip(edges[:-1], edges[1:], strict=False)]
    return centres, labels, index


def metric_vs_axis(path: str, x: FloatArray, y: FloatArray, ok: npt.NDArray[np.bool_],
                   axis: str, metric: str) -> None:
    """Median of ``metric`` per value (or bin) of ``axis``, with the spread over the others:
    the inter-quartile band and the min-max band."""
    plt = _plt()
    centres, _, index = levels(x)
    stats = []
    for i, c in enumerate(centres):
        v = y[(index == i) & ok & np.isfinite(y)]
        if v.size:
            stats.append((c, np.min(v), np.percentile(v, 25), np.median(v),
                          np.percentile(v, 75), np.max(v)))
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(x[ok], y[ok], ".", color="0.6", ms=3, label="points")
    if stats:
        s = np.array(stats)
        ax.fill_between(s[:, 0], s[:, 1], s[:, 5], alpha=0.15, color="C0", label="min-max")
        ax.fill_between(s[:, 0], s[:, 2], s[:, 4], alpha=0.3, color="C0", label="25-75 %")
        ax.plot(s[:, 0], s[:, 3], "o-", color="C0", label="median")
    n_bad = int(np.sum(~ok))
    ax.set_title(f"{metric} vs {axis}\n(spread over the other axes; {int(np.sum(ok))} points"
                 + (f", {n_bad} failed" if n_bad else "") + ")", fontsize=10)
    finite = x[np.isfinite(x)]
    if finite.size and np.all(finite > 0) and finite.max() >= LOG_SPAN * finite.min():
        ax.set_xscale("log")
    ax.set_xlabel(axis_label(axis))
    ax.set_ylabel(metric_label(metric))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(plt, fig, path)


def _cells(xa: FloatArray, xb: FloatArray, y: FloatArray, ok: npt.NDArray[np.bool_]) -> Any:
    """Median of ``y`` per (a, b) cell; NaN where no point of the cell succeeded."""
    ca, la, ia = levels(xa)
    cb, lb, ib = levels(xb)
    grid = np.full((len(cb), len(ca)), math.nan)
    tried = np.zeros_like(grid, dtype=bool)
    for i in range(len(ca)):
        for j in range(len(cb)):
            m = (ia == i) & (ib == j)
            tried[j, i] = m.any()
            v = y[m & ok & np.isfinite(y)]
            if v.size:
                grid[j, i] = np.median(v)
    return grid, tried, la, lb


def heatmap(path: str, xa: FloatArray, xb: FloatArray, y: FloatArray, ok: npt.NDArray[np.bool_],
            axis_a: str, axis_b: str, metric: str) -> None:
    """Median of ``metric`` over the other axes in each cell of (``axis_a``, ``axis_b``);
    an 'x' marks a cell where every point failed."""
    plt = _plt()
    grid, tried, la, lb = _cells(xa, xb, y, ok)
    fig, ax = plt.subplots(figsize=(7, 5.5))
    im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap="viridis")
    fig.colorbar(im, ax=ax, label=f"{metric_label(metric)} (median)")
    ax.set_xticks(range(len(la)), la, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(len(lb)), lb, fontsize=8)
    for j in range(grid.shape[0]):
        for i in range(grid.shape[1]):
            if tried[j, i] and not np.isfinite(grid[j, i]):
                ax.text(i, j, "x", ha="center", va="center", color="red", fontsize=12)
            elif grid.size <= ANNOTATE_CELLS and np.isfinite(grid[j, i]):
                # dark text on the bright end of the colour map
                colour = "k" if im.norm(grid[j, i]) > 0.6 else "w"
                ax.text(i, j, f"{grid[j, i]:.3g}", ha="center", va="center", color=colour,
                        fontsize=7)
    ax.set_xlabel(axis_label(axis_a))
    ax.set_ylabel(axis_label(axis_b))
    ax.set_title(f"{metric} over {axis_a} and {axis_b}\n(x: every point of the cell failed)",
                 fontsize=10)
    _save(plt, fig, path)


def pareto_front(a: FloatArray, b: FloatArray) -> npt.NDArray[np.int_]:
    """Indices of the points no other point beats in both ``a`` and ``b`` (lower is better),
    sorted by ``a``."""
    idx = np.flatnonzero(np.isfinite(a) & np.isfinite(b))
    order = idx[np.lexsort((b[idx], a[idx]))]
    front, best_b = [], math.inf
    for i in order:
        if b[i] < best_b:
            front.append(i)
            best_b = b[i]
    return np.array(front, dtype=int)


def pareto(path: str, a: FloatArray, b: FloatArray, ok: npt.NDArray[np.bool_], metric_a: str,
           metric_b: str, labels: Mapping[int, str]) -> npt.NDArray[np.int_]:
    """All successful points in (``metric_a``, ``metric_b``), the Pareto front highlighted
    and ``labels`` ({point index: text}) written beside their points."""
    plt = _plt()
    a = np.where(ok, a, math.nan)
    b = np.where(ok, b, math.nan)
    front = pareto_front(a, b)
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.plot(a, b, ".", color="0.6", ms=4, label="points")
    if front.size:
        ax.plot(a[front], b[front], "o-", color="C3", ms=5, label="Pareto front")
    for i, text in labels.items():
        if np.isfinite(a[i]) and np.isfinite(b[i]):
            ax.annotate(text, (a[i], b[i]), fontsize=7, xytext=(4, 4),
                        textcoords="offset points")
    ax.set_xlabel(f"{metric_label(metric_a)} (lower is better)")
    ax.set_ylabel(f"{metric_label(metric_b)} (lower is better)")
    ax.set_title(f"Pareto front: {front.size} of {int(np.sum(np.isfinite(a)))} points",
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(plt, fig, path)
    return front
