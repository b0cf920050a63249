# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The drive engineer's panels of ``halfev-report``: speed error, current tracking, normal
loads and road-load forces, DC-bus voltage, and the operating points on the motor's
torque-speed plane (``operating_points.png``).

Panels take ``(ax, log, window)`` as those of :mod:`.panels`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from halfev_ros.tools.report.draw import no_data, plot, plot_with_mean, segment_marks
from halfev_ros.units import KMH_PER_MPS, RPM_PER_RAD_S

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from halfev_ros.tools.report.common import FloatArray, Window
    from halfev_ros.tools.report.log import Log

MAX_POINTS = 20000          # operating points drawn (evenly thinned)


def panel_speed_error(ax: Axes, log: Log, window: Window | None) -> None:
    if log.speed_ref is None:
        no_data(ax, "the bag has no speed_ref: no speed error")
    else:
        r = log.wheel_radius
        plot(ax, log.t, (log.column("vehicle_speed") - log.speed_ref) * KMH_PER_MPS, window,
             "v - v_ref")
        plot(ax, log.t, (log.column("wheel_speed") * r - log.speed_ref) * KMH_PER_MPS, window,
             "r·ω - v_ref", linestyle="--", alpha=0.8)
        ax.axhline(0.0, color="0.6", linewidth=0.6)
    segment_marks(ax, log, window)
    ax.set_ylabel("speed error [km/h]")
    ax.set_title("Speed error (positive: faster than the reference)")


def tracked_reference(log: Log) -> tuple[str, FloatArray] | None:
    """``(name, series)`` of the pair-current reference current_pi tracks: traction_ref
    when the traction node ran, else current_ref; None without either."""
    if log.traction_ref is not None:
        return "traction_ref", log.traction_ref
    if log.current_ref is not None:
        return "current_ref", log.current_ref
    return None


def panel_current_tracking(ax: Axes, log: Log, window: Window | None) -> None:
    ref = tracked_reference(log)
    plot_with_mean(ax, log.t, log.column("pair_current"), window, "measured pair current i",
                   "tab:blue")
    if ref is not None:
        plot(ax, log.t, ref[1], window, f"reference {ref[0]}", color="k", linestyle=":",
             linewidth=1.2)
    else:
        no_data(ax, "the bag has no current_ref: measured current only")
    segment_marks(ax, log, window)
    ax.set_ylabel("pair current [A]")
    ax.set_title("Pair-current reference and measured pair current (speed loop)")


def panel_normal_loads(ax: Axes, log: Log, window: Window | None) -> None:
    for label, text in (("normal_load_front", "front axle Fz,f (driven)"),
                        ("normal_load_rear", "rear axle Fz,r")):
        if label in log.state:
            plot(ax, log.t, log.column(label) / 1e3, window, text)
    segment_marks(ax, log, window)
    ax.set_ylabel("normal load [kN]")
    ax.set_title("Normal loads of the half vehicle")


def grade_force(log: Log) -> FloatArray | None:
    """Grade resistance ``m g sin(slope)`` [N] at each ``t``, None without the mass stored."""
    mass, g = log.plant_param("mass"), log.plant_param("gravity")
    if "slope" not in log.state or not isinstance(mass, (int, float)):
        return None
    g = g if isinstance(g, (int, float)) else 9.81
    return float(mass) * float(g) * np.sin(log.column("slope"))


def panel_road_load(ax: Axes, log: Log, window: Window | None) -> None:
    shown = 0
    for label, text, style in (("tire_force", "tire force Fx (driven wheel)", "-"),
                               ("drag_force", "aerodynamic drag", "--"),
                               ("rolling_force_rear", "rolling resistance, rear", "-.")):
        if label in log.state:
            shown += plot(ax, log.t, log.column(label), window, text, linestyle=style)
    grade = grade_force(log)
    if grade is not None and np.any(grade != 0.0):
        shown += plot(ax, log.t, grade, window, "grade m·g·sin(slope)", linestyle=":")
    if not shown:
        no_data(ax, "no road-load forces in plant_state")
    ax.axhline(0.0, color="0.6", linewidth=0.6)
    segment_marks(ax, log, window)
    ax.set_ylabel("force [N]")
    ax.set_title("Tire force and road-load forces")


def panel_dc_voltage(ax: Axes, log: Log, window: Window | None) -> None:
    if log.dc_voltage is None:
        no_data(ax, "the bag has no dc_bus topic")
    else:
        t, v = log.dc_voltage
        plot(ax, t, v, window, "DC-bus voltage Vdc (dc_bus.voltage)")
        nominal = log.plant_param("dc_voltage")
        if isinstance(nominal, (int, float)):
            ax.axhline(nominal, color="0.4", linewidth=0.8, linestyle="--",
                       label=f"nominal {nominal:g} V")
        lo, hi = float(np.min(v)), float(np.max(v))
        pad = max(0.05 * (hi - lo), 0.01 * max(abs(hi), 1.0))
        ax.set_ylim(lo - pad, hi + pad)
    segment_marks(ax, log, window)
    ax.set_ylabel("voltage [V]")
    ax.set_title("DC-bus voltage")


def voltage_limit(log: Log, speeds: FloatArray) -> FloatArray | None:
    """Largest motor torque [N m] the bus can drive at rotor speeds ``speeds`` [rad/s] in
    six-step (two phases in series on Vdc: ``i = (Vdc - 2 Ke w) / (2 Rs)``, ``Te = 2 Ke i``),
    or None without the stored Ke, Rs, Vdc."""
    ke, rs, vdc = (log.plant_param(k) for k in ("emf_constant", "phase_resistance",
                                                "dc_voltage"))
    if not all(isinstance(x, (int, float)) and x > 0 for x in (ke, rs, vdc)):
        return None
    return 2.0 * ke * (vdc - 2.0 * ke * np.abs(speeds)) / (2.0 * rs)


def draw_operating_points(fig: Figure, log: Log, window: Window | None = None) -> bool:
    """Operating points (rotor speed, motor torque) of the speed-loop samples in
    ``window``, with the six-step voltage limit and the current limit's torque."""
    ax = fig.subplots(1, 1)
    keep = np.ones(log.t.shape, dtype=bool)
    if window is not None:
        keep = (log.t >= window[0]) & (log.t <= window[1])
    w = log.column("wheel_speed")[keep]
    te = log.column("motor_torque_mean" if "motor_torque_mean" in log.state
                    else "motor_torque")[keep]
    k = max(w.size // MAX_POINTS, 1)
    sc = ax.scatter(w[::k] * RPM_PER_RAD_S, te[::k], c=log.t[keep][::k], s=2, cmap="viridis",
                    rasterized=True)
    fig.colorbar(sc, ax=ax, label="time [s]")
    span = max(float(np.max(np.abs(w))) if w.size else 1.0, 1e-3)
    ke, vdc = log.plant_param("emf_constant"), log.plant_param("dc_voltage")
    if isinstance(ke, (int, float)) and isinstance(vdc, (int, float)) and ke > 0:
        # out to the no-load speed Vdc / (2 Ke), where the voltage limit reaches zero
        span = max(span, vdc / (2.0 * ke) / 1.3 * 1.02)
    grid = np.linspace(0.0, 1.3 * span, 400)
    limit = voltage_limit(log, grid)
    i_max = log.node_param("speed_pi", "current_limit")
    t_max = None
    if isinstance(ke, (int, float)) and isinstance(i_max, (int, float)):
        t_max = 2.0 * ke * i_max
    if limit is not None:
        top = t_max if t_max is not None else float(np.max(np.abs(te))) * 1.2
        lim = np.minimum(limit, top)
        ok = lim > 0
        ax.plot(grid[ok] * RPM_PER_RAD_S, lim[ok], "-", color="tab:red", lw=1.2,
                label="envelope: current limit and six-step voltage limit")
        ax.plot(grid[ok] * RPM_PER_RAD_S, -lim[ok], "-", color="tab:red", lw=1.2)
    elif t_max is not None:
        for sign in (1.0, -1.0):
            ax.axhline(sign * t_max, color="tab:red", lw=1.0,
                       label="current limit 2·Ke·I_max" if sign > 0 else None)
    ax.axhline(0.0, color="0.6", linewidth=0.6)
    ax.set_xlabel("rotor speed [rpm]")
    ax.set_ylabel("motor torque [N m]")
    ax.set_xlim(left=min(0.0, float(np.min(w)) * RPM_PER_RAD_S if w.size else 0.0))
    ax.grid(True, alpha=0.3)
    ax.set_title("Operating points on the motor's torque-speed plane "
                 "(speed-period mean torque, one dot per speed-loop sample)", fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="upper right")
    return not math.isnan(span)
