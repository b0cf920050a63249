# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-report A B [C ...]``: runs side by side (gains before and after, a road, a fault).

Every run is a bag (graph or ``halfev-sim --out``). The runs must be of one scenario
(the stored ``halfev.scenario`` name) and one vehicle layout, else the comparison is
refused (:class:`~.common.ReportError`) unless ``force``: then each run is drawn on its
own time axis, aligned on time, and segments are matched by name.

What differs between the runs is read from the bags' metadata: the stored parameters
(``halfev.params_yaml``: ``speed_pi.kp``, a ``/**`` key by its name) and the stored
scenario's keys (``scenario.road``, ``scenario.segments.2.hold_kmh``); each run's legend
entry names its values of those keys. Figures overlay the runs, one colour per run;
the summary table lists the per-segment figures of every run and their differences to
the first run (text, ``comparison.json``, ``comparison.csv``).
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import partial
from typing import TYPE_CHECKING, Any, Protocol, TypeGuard

import numpy as np
import yaml

from halfev_ros.io import bag
from halfev_ros.tools.report import stored
from halfev_ros.tools.report.common import (
    FloatArray,
    Progress,
    ReportError,
    Summary,
    Window,
    step_of,
)
from halfev_ros.tools.report.draw import binned_mean, plot, segment_marks
from halfev_ros.tools.report.drive import tracked_reference
from halfev_ros.tools.report.faults import fault_marks
from halfev_ros.tools.report.log import Log
from halfev_ros.tools.report.markers import draw_marks
from halfev_ros.tools.report.render import Job, render_all
from halfev_ros.units import KMH_PER_MPS, RPM_PER_RAD_S

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure as FigureType

COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
          "tab:pink", "tab:gray", "tab:olive", "tab:cyan")
MAX_LEGEND_KEYS = 4             # differing keys named in a legend entry, then "+N more"
SEGMENT_SKIP = ("start_s", "end_s", "slope_deg")   # span fields, not figures
Keys = dict[str, Any]           # stored parameter and scenario values by dotted key
# (segment, metric, [value per run], [value - first run's, per later run])
Row = tuple[str, str, list[Any], list[Any]]
Series = tuple[FloatArray, FloatArray]


class Panel(Protocol):
    """Draws one overlay panel of all runs on ``ax``."""

    def __call__(self, ax: Axes, runs: list[Run], window: Window | None) -> None: ...


def run_letter(i: int) -> str:
    """``A``, ``B``, ... ``Z``, ``AA``: the name of the i-th run (from 0)."""
    s = ""
    i += 1
    while i:
        i, r = divmod(i - 1, 26)
        s = chr(ord("A") + r) + s
    return s


def _flatten(data: object, prefix: str, out: Keys) -> None:
    if isinstance(data, dict):
        for k, v in data.items():
            _flatten(v, f"{prefix}{k}.", out)
    elif isinstance(data, list):
        for i, v in enumerate(data, 1):
            _flatten(v, f"{prefix}{i}.", out)
    else:
        out[prefix[:-1]] = data


def stored_keys(custom: Mapping[str, str]) -> Keys:
    """``{key: value}`` of a bag's stored parameters (``node.parameter``; a ``/**`` key by
    its name) and scenario (``scenario.…``, list items numbered from 1)."""
    out: Keys = {}
    try:
        params = yaml.safe_load(custom.get(stored.PARAMS_KEY, "") or "null")
    except yaml.YAMLError:
        params = None
    if isinstance(params, dict):
        for section, values in params.items():
            values = values.get("ros__parameters") if isinstance(values, dict) else None
            if isinstance(values, dict):
                prefix = "" if section == "/**" else f"{str(section).strip('/')}."
                _flatten(values, prefix, out)
    try:
        scenario = yaml.safe_load(custom.get(bag.SCENARIO_TEXT_KEY, "") or "null")
    except yaml.YAMLError:
        scenario = None
    if isinstance(scenario, dict):
        _flatten(scenario.get("scenario", scenario), "scenario.", out)
    return out


def differing_keys(key_sets: Sequence[Keys]) -> list[str]:
    """The keys whose values differ between the runs' ``{key: value}`` mappings (a key a
    run lacks counts as a difference), sorted; descriptions are left out."""
    keys = sorted(set[str]().union(*key_sets))
    missing = object()
    return [k for k in keys if not k.endswith("description")
            and len({repr(ks.get(k, missing)) for ks in key_sets}) > 1]


def _value_text(v: object) -> str:
    if v is None:
        return "(unset)"
    return f"{v:g}" if isinstance(v, float) else str(v)


class Run:
    """One run of a comparison: its letter, log, summary and its values of the keys that
    differ between the runs."""

    def __init__(self, index: int, log: Log, summary: Summary) -> None:
        self.letter = run_letter(index)
        self.log = log
        self.summary = summary
        self.color = COLORS[index % len(COLORS)]
        self.keys = stored_keys(log.custom)
        self.differs: Keys = {}
        self.name = os.path.basename(os.path.normpath(log.path))

    def label(self) -> str:
        """Legend entry: ``A: speed_pi.kp = 40`` (the first keys that differ)."""
        items = [f"{k} = {_value_text(v)}" for k, v in self.differs.items()]
        if len(items) > MAX_LEGEND_KEYS:
            items = items[:MAX_LEGEND_KEYS] + [f"+{len(items) - MAX_LEGEND_KEYS} more"]
        return f"{self.letter}: " + (", ".join(items) if items else self.name)


def check_comparable(logs: Sequence[Log], force: bool) -> None:
    """:class:`ReportError` unless the logs are of one scenario and one layout (or
    ``force``)."""
    first = logs[0]
    for log in logs[1:]:
        what = []
        if (log.scenario_name or None) != (first.scenario_name or None):
            what.append(f"scenario {log.scenario_name or '(none stored)'} (first run: "
                        f"{first.scenario_name or '(none stored)'})")
        if log.layout != first.layout:
            what.append(f"layout {log.layout} (first run: {first.layout})")
        if what and not force:
            raise ReportError(f"{log.path!r} is a run of another {' and '.join(what)}; "
                              "compare runs of one scenario and layout, or add --force "
                              "to align them on time")


def make_runs(logs: Sequence[Log], summaries: Iterable[Summary]) -> tuple[list[Run], list[str]]:
    """The :class:`Run` of each log and the keys whose values differ between them."""
    runs = [Run(i, log, s) for i, (log, s) in enumerate(zip(logs, summaries, strict=False))]
    keys = differing_keys([r.keys for r in runs])
    for r in runs:
        r.differs = {k: r.keys.get(k) for k in keys}
    return runs, keys


# ---- the summary table ---------------------------------------------------------------------
def _number(v: object) -> TypeGuard[float]:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _rows_of(summary: Summary) -> dict[tuple[str, str], Any]:
    """``{(segment, metric): value}`` of a summary: per segment its figures, per cycle
    phase (``segment / phase``) its figures, and the whole run's (segment ``run``)."""
    out: dict[tuple[str, str], Any] = {}
    for g in summary.get("segments", []):
        for k, v in g.items():
            if k not in SEGMENT_SKIP and (v is None or _number(v)):
                out[(g["name"], k)] = v
        for p in g.get("phases") or []:
            for k, v in p.items():
                if k not in SEGMENT_SKIP and (v is None or _number(v)):
                    out[(f"{g['name']} / {p['name']}", k)] = v
    for k, v in summary.items():
        if k not in ("start_s", "end_s", "speed_loop_samples", "current_loop_samples",
                     "wheel_radius_m") and _number(v):
            out[("run", k)] = v
    return out


def comparison_table(runs: Sequence[Run]) -> list[Row]:
    """``[(segment, metric, [value per run], [value - first run's, per later run])]``; a
    value is None where a run lacks it."""
    per_run = [_rows_of(r.summary) for r in runs]
    order: list[tuple[str, str]] = []
    for rows in per_run:
        for key in rows:
            if key not in order:
                order.append(key)
    table = []
    for seg, metric in order:
        values = [rows.get((seg, metric)) for rows in per_run]
        base = values[0]
        diffs = [v - base if _number(v) and _number(base) else None for v in values[1:]]
        table.append((seg, metric, values, diffs))
    return table


def comparison_dict(runs: Sequence[Run], keys: list[str], table: list[Row],
                    force: bool) -> Summary:
    """The comparison as JSON data (``comparison.json``, ``--json``)."""
    return {
        "runs": [{"run": r.letter, "bag": r.log.path, "scenario": r.log.scenario_name or None,
                  "layout": r.log.layout, "differs": r.differs,
                  "parameter_changes": [{"t": t, "change": text}
                                        for t, text in r.log.marks["parameters"]],
                  "lifecycle_transitions": [{"t": t, "transition": text}
                                            for t, text in r.log.marks["lifecycle"]]}
                 for r in runs],
        "differing_keys": keys,
        "aligned_on_time": bool(force),
        "rows": [{"segment": seg, "metric": metric,
                  "values": dict(zip([r.letter for r in runs], values, strict=False)),
                  "differences": {f"{r.letter}-{runs[0].letter}": d
                                  for r, d in zip(runs[1:], diffs, strict=False)}}
                 for seg, metric, values, diffs in table],
    }


def _cell(v: object) -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def format_comparison(runs: Sequence[Run], keys: list[str], table: list[Row]) -> str:
    """The comparison as text: the runs and what differs, then the per-segment table."""
    lines = [f"comparison of {len(runs)} runs of {runs[0].log.scenario_name or '(no scenario)'}"
             f" (layout {runs[0].log.layout})"]
    for r in runs:
        lines.append(f"  {r.letter}: {r.log.path}")
    if keys:
        lines.append("differing keys: " + "; ".join(
            f"{k}: " + ", ".join(f"{r.letter} {_value_text(r.differs[k])}" for r in runs)
            for k in keys))
    else:
        lines.append("differing keys: none (same stored parameters and scenario)")
    head = ["segment", "metric"] + [r.letter for r in runs] + [
        f"{r.letter}-{runs[0].letter}" for r in runs[1:]]
    body = [[seg, metric] + [_cell(v) for v in values] + [_cell(d) for d in diffs]
            for seg, metric, values, diffs in table]
    widths = [max(len(row[i]) for row in [head] + body) for i in range(len(head))]
    widths[0] = min(widths[0], 40)
    for row in [head] + body:
        lines.append("  ".join(c[:widths[0]].ljust(widths[0]) if i == 0 else
                               c.ljust(w) if i == 1 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(row, widths, strict=True))).rstrip())
    return "\n".join(lines)


def write_table(out_dir: str, runs: Sequence[Run], keys: list[str], table: list[Row],
                force: bool) -> list[str]:
    """``comparison.json`` and ``comparison.csv`` into ``out_dir``; returns their paths."""
    data = comparison_dict(runs, keys, table, force)
    paths = []
    path = os.path.join(out_dir, "comparison.json")
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2)
    os.replace(tmp, path)
    paths.append(path)
    path = os.path.join(out_dir, "comparison.csv")
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8", newline="") as f:
        w = csv.writer(f)
        w.writerow(["segment", "metric"] + [r.letter for r in runs]
                   + [f"{r.letter}-{runs[0].letter}" for r in runs[1:]])
        for seg, metric, values, diffs in table:
            w.writerow([seg, metric] + ["" if v is None else repr(v) for v in values]
                       + ["" if d is None else repr(d) for d in diffs])
    os.replace(tmp, path)
    paths.append(path)
    return paths


# ---- the overlay figures -------------------------------------------------------------------
def _span(runs: Sequence[Run], window: Window | None) -> Window:
    if window is not None:
        return window
    lo = min(float(r.log.t[0]) for r in runs)
    hi = max(float(r.log.t[-1]) for r in runs)
    return lo, hi


def plot_mean(ax: Axes, t: FloatArray, y: FloatArray, window: Window | None, label: str,
              color: str, **kw: Any) -> int:
    """``y`` as a line, or its mean per time bin when it is dense (the envelopes of a
    rippling series of two runs would cover each other)."""
    tm, ym = binned_mean(t, y, window)
    if not tm.size:
        return plot(ax, t, y, window, label, color=color, **kw)
    ax.plot(tm, ym, color=color, label=f"{label} (mean per bin)",
            linewidth=kw.get("linewidth", 1.0), linestyle=kw.get("linestyle", "-"))
    return tm.size


def _overlay(quantity: Callable[[Log], Series | None], ylabel: str, title: str,
             mean: bool = False) -> Panel:
    """A panel drawing ``quantity(log) -> (t, y) or None`` of every run in its colour
    (``mean``: a rippling series, drawn as its mean per time bin)."""
    def panel(ax: Axes, runs: list[Run], window: Window | None) -> None:
        for r in runs:
            got = quantity(r.log)
            if got is not None:
                (plot_mean if mean else _plot_line)(ax, got[0], got[1], window, r.label(),
                                                    r.color)
        ax.set_ylabel(ylabel)
        ax.set_title(title)
    return panel


def _plot_line(ax: Axes, t: FloatArray, y: FloatArray, window: Window | None, label: str,
               color: str) -> int:
    return plot(ax, t, y, window, label, color=color)


def _speed(ax: Axes, runs: list[Run], window: Window | None) -> None:
    for r in runs:
        plot(ax, r.log.t, r.log.column("vehicle_speed") * KMH_PER_MPS, window, r.label(),
             color=r.color)
    ref = runs[0].log.speed_ref
    if ref is not None:
        plot(ax, runs[0].log.t, ref * KMH_PER_MPS, window, f"reference ({runs[0].letter})",
             color="k", linestyle=":", linewidth=1.2)
    ax.set_ylabel("vehicle speed [km/h]")
    ax.set_title("Vehicle speed")


def _speed_error(log: Log) -> Series | None:
    if log.speed_ref is None:
        return None
    return log.t, (log.column("vehicle_speed") - log.speed_ref) * KMH_PER_MPS


def _current(ax: Axes, runs: list[Run], window: Window | None) -> None:
    for r in runs:
        plot_mean(ax, r.log.t, r.log.column("pair_current"), window, r.label(), r.color)
        ref = tracked_reference(r.log)
        if ref is not None:
            plot(ax, r.log.t, ref[1], window, f"{r.letter}: reference {ref[0]}",
                 color=r.color, linestyle=":", linewidth=1.0)
    ax.set_ylabel("pair current [A]")
    ax.set_title("Measured pair current (solid, mean per bin) and its reference (dotted)")


def _duty(ax: Axes, runs: list[Run], window: Window | None) -> None:
    for r in runs:
        if "duty" not in r.log.fast:
            continue
        td, u = r.log.fast["duty"]
        tm, um = binned_mean(td, u.reshape(-1), window)
        if not tm.size:   # few samples: the samples themselves
            plot(ax, td, u.reshape(-1), window, r.label(), color=r.color)
        else:
            ax.plot(tm, um, color=r.color, linewidth=1.0, label=f"{r.label()} (mean per bin)")
    ax.set_ylabel("duty u [1]")
    ax.set_title("Current-PI command (duty)")


def _dc_voltage(log: Log) -> Series | None:
    return log.dc_voltage


def _energy(log: Log) -> Series:
    p = log.column("dc_power")
    t = log.t
    e = np.concatenate(([0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))) / 3600.0
    return t, e


PANELS: dict[str, list[Panel]] = {
    "speed": [_speed, _overlay(_speed_error, "v - v_ref [km/h]",
                               "Speed error (positive: faster than the reference)")],
    "slip": [_overlay(lambda log: (log.t, log.column("slip")), "slip ratio [1]",
                      "Longitudinal slip of the driven wheel")],
    "torque": [_overlay(lambda log: (log.t, log.column("motor_torque")), "torque [N m]",
                        "Motor torque", mean=True)],
    "currents": [_current, _overlay(lambda log: (log.t, log.column("dc_current")),
                                    "DC-link current [A]", "DC-link current", mean=True)],
    "duty": [_duty],
    "dc_bus": [_overlay(_dc_voltage, "voltage [V]", "DC-bus voltage (dc_bus.voltage)"),
               _overlay(lambda log: (log.t, log.column("dc_power") / 1e3), "DC power [kW]",
                        "DC-bus power (positive: drawn from the bus)", mean=True)],
    "energy": [_overlay(_energy, "energy [Wh]", "Cumulative net DC energy")],
    "loads": [_overlay(lambda log: (log.t, log.column("normal_load_front") / 1e3),
                       "normal load [kN]", "Normal load of the driven (front) axle"),
              _overlay(lambda log: (log.t, log.column("tire_force")), "tire force Fx [N]",
                       "Tire force of the driven wheel")],
}


def _finish(ax: Axes, runs: list[Run], window: Window | None, names: bool = False) -> None:
    from halfev_ros.tools.report.figures import place_legend
    lo, hi = _span(runs, window)
    first = runs[0].log
    segment_marks(ax, first, window, names=names and window is None)
    fault_marks(ax, first, window)
    for r in runs:
        draw_marks(ax, r.log.marks, window, lo, hi, label=False, color=r.color,
                   prefix=f"{r.letter}: ")
    ax.grid(True, alpha=0.3)
    pad = 0.0 if window is not None else 0.02 * (hi - lo)
    ax.set_xlim(lo - pad, hi + pad)
    place_legend(ax)


def _overlays(runs: list[Run], window: Window | None, panels: list[Panel], title: str
              ) -> FigureType:
    """The runs' ``panels`` one below the other on a shared time axis."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=(13, 3.6 * len(panels) + 0.5), layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for i, (ax, panel) in enumerate(zip(axes, panels, strict=False)):
        panel(ax, runs, window)
        _finish(ax, runs, window, names=i == 0)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    return fig


def write_overlays(runs: list[Run], out_dir: str, window: Window | None = None,
                   progress: Progress | None = None, force: bool = False,
                   workers: int | None = None) -> list[str]:
    """The overlay PNG files into ``out_dir``; returns their paths. ``workers``: processes
    drawing them (:func:`~.render.render_all`; default one per core)."""
    import matplotlib
    matplotlib.use("Agg")

    step = step_of(progress)
    name = runs[0].log.scenario_name or runs[0].name
    span = f", t = {window[0]:g} to {window[1]:g} s" if window is not None else ""
    aligned = ", aligned on time (--force)" if force else ""
    title = f"{name}: {' vs '.join(r.letter for r in runs)}{span}{aligned}"
    jobs: list[Job] = [
        (f"{key}.png", partial(_overlays, runs, window, panels, title), len(panels))
        for key, panels in PANELS.items()
        if key != "loads" or all("normal_load_front" in r.log.state and
                                 "tire_force" in r.log.state for r in runs)]
    jobs.append(("operating_points.png", partial(_operating_points, runs, window, name, span),
                 2))
    paths = []
    for file_name, png in render_all(jobs, workers):
        path = os.path.join(out_dir, file_name)
        with open(path, "wb") as f:
            f.write(png or b"")
        paths.append(path)
        step(f"wrote {file_name}")
    return paths


def _operating_points(runs: list[Run], window: Window | None, name: str,
                      span: str) -> FigureType:
    from matplotlib.figure import Figure

    from halfev_ros.tools.report.drive import MAX_POINTS
    from halfev_ros.tools.report.figures import place_legend
    fig = Figure(figsize=(10, 6), layout="constrained")
    ax = fig.subplots(1, 1)
    for r in runs:
        log = r.log
        keep = np.ones(log.t.shape, dtype=bool)
        if window is not None:
            keep = (log.t >= window[0]) & (log.t <= window[1])
        w = log.column("wheel_speed")[keep] * RPM_PER_RAD_S
        te = log.column("motor_torque_mean" if "motor_torque_mean" in log.state
                        else "motor_torque")[keep]
        k = max(w.size // (MAX_POINTS // len(runs)), 1)
        ax.plot(w[::k], te[::k], ".", ms=2, color=r.color, alpha=0.5, label=r.label())
    ax.axhline(0.0, color="0.6", linewidth=0.6)
    ax.set_xlabel("rotor speed [rpm]")
    ax.set_ylabel("motor torque [N m]")
    ax.grid(True, alpha=0.3)
    ax.set_title("Operating points on the motor's torque-speed plane", fontsize=9)
    place_legend(ax)
    from matplotlib.lines import Line2D
    legend = ax.get_legend()
    for h in legend.legend_handles if legend is not None else []:
        if isinstance(h, Line2D):       # the markers of the points, larger in the legend
            h.set_markersize(8)
    fig.suptitle(f"{name}: operating points{span}", fontsize=10)
    return fig
