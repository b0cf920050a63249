# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The PNG figures of ``halfev-report``: which panels go into which file per layout
(:func:`figure_plan`) and drawing them (:func:`write_figures`)."""

from __future__ import annotations

import os
from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING

from halfev_ros.io.atomic import atomic_path
from halfev_ros.tools.report.common import FIGURES, Panel, Progress, Window, step_of
from halfev_ros.tools.report.drive import draw_operating_points
from halfev_ros.tools.report.faults import fault_marks
from halfev_ros.tools.report.markers import draw_marks
from halfev_ros.tools.report.motor_bench import PANELS_BENCH, panel_pair_current
from halfev_ros.tools.report.panels import PANELS
from halfev_ros.tools.report.render import Job, render_all
from halfev_ros.tools.report.three_wheeler import PANELS_3W
from halfev_ros.tools.report.traction import draw_traction, has_traction

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure as FigureType

    from halfev_ros.tools.report.log import Log

# (file stem, panels) drawn one below the other; (file stem, title, panels, size [in])
Plan = tuple[list[tuple[str, list[Panel]]],
             list[tuple[str, str, list[Panel], tuple[float, float]]]]


def figure_plan(layout: str) -> Plan:
    """The figures of a layout: ``(single, pages)``, ``single`` a list of ``(file stem,
    panels)`` drawn one below the other, ``pages`` a list of ``(file stem, title, panels,
    figure size in inches)`` drawn two per row."""
    if layout == "three_wheeler":
        single = list(PANELS_3W.items())
        paper = [PANELS_3W[k][0] for k in ("tire_forces", "normal_loads", "velocity",
                                            "wheel_rpm")]
        flat = paper[:2] + [PANELS_3W["speed"][0], paper[3], PANELS_3W["torque"][0],
                            PANELS_3W["currents"][0]] + PANELS_3W["energy"]
        return single, [("paper2", "tire forces, normal loads, velocity and wheel speed",
                         paper, (15, 9)), ("overview", "overview", flat, (15, 14))]
    if layout == "motor_bench":
        single = list(PANELS_BENCH.items())
        paper = [PANELS_BENCH[k][0] for k in ("speed", "torque", "currents", "emf")]
        flat = paper[:2] + [panel_pair_current] + paper[2:] + PANELS_BENCH["duty"] \
            + PANELS_BENCH["energy"]
        return single, [("paper2", "BLDC drive speed, torque, phase currents and back-EMF",
                         paper, (15, 9)), ("overview", "overview", flat, (15, 14))]
    flat = [p for key in FIGURES for p in PANELS[key]]
    return [(key, PANELS[key]) for key in FIGURES], [("overview", "overview", flat, (15, 14))]


def place_legend(ax: Axes, fontsize: float = 8) -> None:
    """The legend of ``ax`` to the right of the panel, where it covers neither the data nor
    the segment and marker labels."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0.0,
                  fontsize=fontsize, frameon=False)


def _finish(ax: Axes, window: Window | None, log: Log) -> None:
    fault_marks(ax, log, window)
    draw_marks(ax, log.marks, window, float(log.t[0]), float(log.t[-1]))
    ax.grid(True, alpha=0.3)
    if window is not None:
        ax.set_xlim(*window)
    else:
        # the whole log on every panel, also those with current-loop samples in parts only
        pad = 0.02 * (log.t[-1] - log.t[0])
        ax.set_xlim(log.t[0] - pad, log.t[-1] + pad)
    place_legend(ax)


def _stacked(log: Log, window: Window | None, panels: list[Panel], title: str) -> FigureType:
    """``panels`` one below the other on a shared time axis."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=(12.5, 3.6 * len(panels) + 0.4), layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, panel in zip(axes, panels, strict=False):
        panel(ax, log, window)
        _finish(ax, window, log)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    return fig


def _page(log: Log, window: Window | None, panels: list[Panel], title: str,
          size: tuple[float, float]) -> FigureType:
    """``panels`` two per row on a page of ``size`` inches."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots((len(panels) + 1) // 2, 2, sharex=True).reshape(-1)
    for ax, panel in zip(axes, panels, strict=False):
        panel(ax, log, window)
        _finish(ax, window, log)
    if len(panels) % 2:
        axes[-1].set_visible(False)
        axes[-2].xaxis.set_tick_params(labelbottom=True)
    for ax in axes[len(panels) - 2:len(panels)]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title, fontsize=12)
    return fig


def _drawn(draw: Callable[[FigureType, Log, Window | None], bool], log: Log,
           window: Window | None, title: str, size: tuple[float, float]) -> FigureType | None:
    """The figure ``draw`` fills, or None when it has nothing to draw."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=size, layout="constrained")
    if not draw(fig, log, window):
        return None
    fig.suptitle(title, fontsize=10)
    return fig


def figure_jobs(log: Log, window: Window | None = None) -> list[Job]:
    """The :data:`~.render.Job` of every figure of the log, in the order they are written
    (cost: the panels drawn)."""
    import matplotlib
    matplotlib.use("Agg")
    name = log.scenario_name or os.path.basename(os.path.normpath(log.path))
    span = f", t = {window[0]:g} to {window[1]:g} s" if window is not None else ""
    single, pages = figure_plan(log.layout)
    jobs: list[Job] = [(f"{key}.png", partial(_stacked, log, window, panels, f"{name}{span}"),
                        len(panels)) for key, panels in single]
    jobs += [(f"{key}.png", partial(_page, log, window, panels, f"{name}: {title}{span}", size),
              len(panels)) for key, title, panels, size in pages]
    if log.layout != "motor_bench" or "wheel_speed" in log.state:
        jobs.append(("operating_points.png", partial(
            _drawn, draw_operating_points, log, window, f"{name}: operating points{span}",
            (9, 6)), 2))
    if has_traction(log):
        jobs.append(("traction.png", partial(_drawn, draw_traction, log, window,
                                             f"{name}: traction{span}", (12.5, 8)), 4))
    return jobs


def write_figures(log: Log, out_dir: str, window: Window | None = None,
                  progress: Progress | None = None, workers: int | None = None) -> list[str]:
    """Write the PNG figures into ``out_dir``; returns their paths. ``workers``: processes
    drawing them (:func:`~.render.render_all`; default one per core)."""
    step = step_of(progress)
    paths = []
    for file_name, png in render_all(figure_jobs(log, window), workers):
        if png is None:
            continue
        path = os.path.join(out_dir, file_name)
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            f.write(png)
        paths.append(path)
        step(f"wrote {file_name}")
    return paths
