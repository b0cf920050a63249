# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-sweep report DIR``: figures and the best points of a sweep; ``--verify-graph K``.

Writes into ``DIR/report`` (or ``--out``): ``metric_vs_<axis>.png`` for every
numeric axis, ``heatmap.png`` over two axes, ``pareto.png`` of two metrics,
``best.csv`` and ``report.md``; prints the best points with their parameters.
``--verify-graph K`` re-runs the K best points through the ROS graph in
lockstep and checks each equals the offline run bit for bit (exit 1 if not).
"""

import argparse
import csv
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

import halfev_ros.tools.sweep.figures as figures
from halfev_ros.errors import UserError
from halfev_ros.io.atomic import atomic_file
from halfev_ros.sim.sweep.executor import SPEC_COPY
from halfev_ros.sim.sweep.point import OK
from halfev_ros.sim.sweep.spec import MAX_POINTS, load_spec
from halfev_ros.sim.sweep.table import HEAD_COLUMNS, TAIL_COLUMNS, read_results

# the ranking metric when --metric is not given, the first of these the table has
DEFAULT_METRICS = ("mean_abs_speed_error_kmh", "Wh_per_km", "energy_net_Wh")


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="halfev-sweep report",
                                 description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("dir", help="output folder of a sweep")
    ap.add_argument("--out", default=None, help="folder of the figures (default DIR/report)")
    ap.add_argument("--metric", default=None,
                    help="metric that ranks the points (lower is better; default "
                         "mean_abs_speed_error_kmh)")
    ap.add_argument("--axes", nargs=2, metavar=("A", "B"), default=None,
                    help="the heatmap's two axes (default the first two numeric axes)")
    ap.add_argument("--pareto", nargs=2, metavar=("M1", "M2"), default=None,
                    help="the two metrics of the Pareto front (default METRIC and Wh_per_km)")
    ap.add_argument("--best", type=int, default=5, help="how many best points to name")
    ap.add_argument("--verify-graph", type=int, default=0, metavar="K",
                    help="re-run the K best points through the ROS graph in lockstep")
    ap.add_argument("--verify-duration", type=float, default=None, metavar="S",
                    help="sim time [s] of each graph run (default the sweep's)")
    return ap.parse_args(argv)


def _metric_columns(table, axes):
    return [c for c in table if c not in HEAD_COLUMNS + TAIL_COLUMNS and c not in axes]


def _choose(args, table, axes):
    metrics = _metric_columns(table, axes)
    for name in [args.metric] + list(args.pareto or ()):
        if name is not None and name not in metrics:
            raise UserError(f"report: metric {name!r} not in the table, expected one of {metrics}")
    metric = args.metric or next((m for m in DEFAULT_METRICS if m in metrics), metrics[0])
    second = next((m for m in DEFAULT_METRICS[1:] if m in metrics and m != metric),
                  next((m for m in metrics if m != metric), metric))
    pair = tuple(args.pareto or (metric, second))
    num_axes = [a for a in axes if figures.numeric(table[a]) is not None]
    if args.axes:
        for a in args.axes:
            if a not in num_axes:
                raise UserError(f"report: --axes {a!r}: expected one of the numeric axes "
                                f"{num_axes}")
    heat = tuple(args.axes) if args.axes else tuple(num_axes[:2])
    return metric, pair, num_axes, heat


def _numbers(table: Mapping[str, Sequence[Any]], name: str) -> figures.FloatArray:
    """Column ``name`` as floats; UserError when it holds something else."""
    y = figures.numeric(table[name])
    if y is None:
        raise UserError(f"report: column {name!r} holds values that are not numbers")
    return y


def best_points(table: Mapping[str, Sequence[Any]], metric: str, k: int) -> list[int]:
    """Row indices of the ``k`` successful points with the lowest finite ``metric``."""
    y = _numbers(table, metric)
    ok = np.array([s == OK for s in table["status"]]) & np.isfinite(y)
    idx = np.flatnonzero(ok)
    return [int(i) for i in idx[np.argsort(y[idx], kind="stable")][:k]]


def _describe(table, i, axes):
    return ", ".join(f"{a}={table[a][i]:g}" if isinstance(table[a][i], float)
                     else f"{a}={table[a][i]}" for a in axes)


def _figures(out, table, axes, metric, pair, num_axes, heat, labels):
    ok = np.array([s == OK for s in table["status"]])
    y = _numbers(table, metric)
    made = []
    for a in num_axes:
        name = f"metric_vs_{a}.png"
        figures.metric_vs_axis(os.path.join(out, name), _numbers(table, a), y, ok, a,
                               metric)
        made.append(name)
    if len(heat) == 2:
        figures.heatmap(os.path.join(out, "heatmap.png"), _numbers(table, heat[0]),
                        _numbers(table, heat[1]), y, ok, heat[0], heat[1], metric)
        made.append("heatmap.png")
    front = figures.pareto(os.path.join(out, "pareto.png"), _numbers(table, pair[0]),
                           _numbers(table, pair[1]), ok, pair[0], pair[1], labels)
    made.append("pareto.png")
    return made, front


def _write_best(path, table, best, axes, columns):
    with atomic_file(path, "w") as fh:
        w = csv.writer(fh)
        w.writerow(["rank", "point"] + list(axes) + columns)
        for rank, i in enumerate(best, 1):
            w.writerow([rank, table["point"][i]] + [table[a][i] for a in axes]
                       + [table[c][i] for c in columns])


def _markdown(table, axes, metric, pair, best, front, made):
    n = len(table["point"])
    bad = [i for i in range(n) if table["status"][i] != OK]
    lines = [f"# Sweep report: {n} points, {n - len(bad)} ok, {len(bad)} failed or diverged",
             "", f"Ranking metric: `{metric}` (lower is better).", "", "## Best points", ""]
    for rank, i in enumerate(best, 1):
        lines.append(f"{rank}. point {table['point'][i]}: {_describe(table, i, axes)}: "
                     f"{metric} = {table[metric][i]:.6g}")
    lines += ["", f"## Pareto front of `{pair[0]}` and `{pair[1]}`: {len(front)} points", ""]
    for i in front:
        lines.append(f"- point {table['point'][i]}: {_describe(table, i, axes)}: "
                     f"{table[pair[0]][i]:.6g}, {table[pair[1]][i]:.6g}")
    if bad:
        lines += ["", "## Failed points", ""]
        lines += [f"- point {table['point'][i]} ({table['status'][i]}): "
                  f"{_describe(table, i, axes)}: {table['error'][i]}" for i in bad[:20]]
    lines += ["", "## Figures", ""] + [f"![{m}]({m})" for m in made]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """``halfev-sweep report DIR``: figures, best points and a markdown report; exit status."""
    args = _parse(argv)
    if args.best < 1 or args.verify_graph < 0:
        raise UserError("report: --best must be >= 1 and --verify-graph >= 0")
    spec_path = os.path.join(args.dir, SPEC_COPY)
    if not os.path.isfile(spec_path):
        raise UserError(f"report: {args.dir}: no {SPEC_COPY} (not a halfev-sweep output folder)")
    table = read_results(args.dir)
    # the folder's own spec ran with its --max-points: allow at least the rows it holds
    spec = load_spec(spec_path, max(MAX_POINTS, len(table.get("point") or ())))
    if not table.get("point"):
        raise UserError(f"report: {args.dir}: the results table has no rows yet")
    axes = [a for a in spec.axes if a in table]
    metric, pair, num_axes, heat = _choose(args, table, axes)
    best = best_points(table, metric, max(args.best, args.verify_graph))
    out = args.out or os.path.join(args.dir, "report")
    os.makedirs(out, exist_ok=True)
    labels = {i: f"#{table['point'][i]}" for i in best[:args.best]}
    made, front = _figures(out, table, axes, metric, pair, num_axes, heat, labels)
    _write_best(os.path.join(out, "best.csv"), table, best[:args.best], axes,
                sorted({metric, *pair}))
    with atomic_file(os.path.join(out, "report.md")) as fh:
        fh.write(_markdown(table, axes, metric, pair, best[:args.best], front, made))
    print(f"best points by {metric} (lower is better):")
    for rank, i in enumerate(best[:args.best], 1):
        print(f"  {rank}. point {table['point'][i]}: {_describe(table, i, axes)}: "
              f"{metric} = {table[metric][i]:.6g}")
    print(f"report: {os.path.join(out, 'report.md')} ({len(made)} figures)")
    if args.verify_graph:
        from halfev_ros.tools.sweep.verify import verify_rows
        rows = [{c: table[c][i] for c in table} for i in best[:args.verify_graph]]
        return verify_rows(spec, rows, args.verify_duration)
    return 0
