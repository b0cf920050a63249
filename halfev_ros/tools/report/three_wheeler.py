# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The three_wheeler layout of ``halfev-report`` (paper 2's car, Sateesh et al. 2017):
per-wheel summary figures and panels, and the shading of the inclined segments.

Figures defined in docs/report.md ("three_wheeler").
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from halfev_ros.tools.report.common import WHEELS_3W, max_abs
from halfev_ros.tools.report.draw import plot, segment_marks
from halfev_ros.tools.report.drive import panel_dc_voltage, panel_speed_error
from halfev_ros.tools.report.panels import (
    panel_currents,
    panel_duty,
    panel_emf,
    panel_energy,
    panel_power,
)
from halfev_ros.units import KMH_PER_MPS, RPM_PER_RAD_S

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from halfev_ros.tools.report.common import FloatArray, Panel, Summary, Window
    from halfev_ros.tools.report.log import Log

def add_three_wheeler(log: Log, out: Summary) -> None:
    """Per-wheel figures of a three_wheeler log, added to the vehicle summary ``out``."""
    t = log.t
    by_name = {g["name"]: g for g in out["segments"]}
    for name, start, end, *_ in log.segments():
        g = by_name.get(name)
        m = (t >= start) & (t < end)
        if g is None or not m.any():
            continue
        g["wheels"] = {
            w: {"mean_normal_load_N": float(np.mean(_normal_load(log, w)[m])),
                "min_normal_load_N": float(np.min(_normal_load(log, w)[m])),
                "mean_tire_force_N": float(np.mean(log.column(f"tire_force_{w}")[m])),
                "peak_abs_tire_force_N": max_abs(log.column(f"tire_force_{w}")[m]),
                "peak_abs_slip": max_abs(log.column(f"slip_{w}")[m]),
                "max_wheel_rpm": float(np.max(log.column(f"wheel_rpm_{w}")[m]))}
            for w, _ in WHEELS_3W}
    out["layout"] = "three_wheeler"
    out["peak_wheel_rpm"] = {w: max_abs(log.column(f"wheel_rpm_{w}")) for w, _ in WHEELS_3W}
    out["peak_abs_tire_force_N"] = {w: max_abs(log.column(f"tire_force_{w}"))
                                    for w, _ in WHEELS_3W}
    out["min_normal_load_N"] = {w: float(np.min(_normal_load(log, w))) for w, _ in WHEELS_3W}
    if "motor_speed" in log.state:
        peak = max_abs(log.column("motor_speed"))
        out["peak_motor_speed_rpm"] = None if peak is None else peak * RPM_PER_RAD_S
    if "motor_shaft_torque" in log.state:
        out["peak_motor_shaft_torque_Nm"] = max_abs(log.column("motor_shaft_torque"))


def _normal_load(log: Log, wheel: str) -> FloatArray:
    """Normal load [N] of one three_wheeler wheel (the front one is ``normal_load_front``)."""
    return log.column("normal_load_front" if wheel == "front" else f"normal_load_{wheel}")


def _segment_shading(ax: Axes, log: Log, window: Window | None) -> None:
    """Shade the inclined segments and name every segment, with its road and slope, on a
    time axis along the top of the panel (clear of the data and the legend)."""
    if log.scenario is None:
        return
    lo, hi = window if window is not None else (log.t[0], log.t[-1])
    labelled = False
    ticks, names = [], []
    for name, start, end, _, _, _, _, road, slope_deg in log.segments():
        a, b = max(start, lo), min(end, hi)
        if b <= a:
            continue
        if abs(slope_deg) > 1e-9:
            ax.axvspan(a, b, color="tab:orange" if slope_deg > 0 else "tab:cyan", alpha=0.13,
                       linewidth=0, zorder=0, label=None if labelled else "inclined road")
            labelled = True
            what = f"{abs(slope_deg):.1f}° {'uphill' if slope_deg > 0 else 'downhill'}"
        else:
            what = "level"
        ticks.append(0.5 * (a + b))
        names.append(f"{name}\n{road}, {what}")
    top = ax.secondary_xaxis("top")
    top.set_xticks(ticks, names, fontsize=7, color="0.3")
    top.tick_params(length=0, pad=2)


def _shaded(panel: Panel) -> Panel:
    """``panel`` followed by the segment shading (three_wheeler figures)."""
    def draw(ax: Axes, log: Log, window: Window | None) -> None:
        panel(ax, log, window)
        _segment_shading(ax, log, window)
    draw.__name__ = panel.__name__
    return draw


def _per_wheel(ax: Axes, log: Log, window: Window | None, quantity: str,
               scale: float = 1.0) -> None:
    """One line per wheel of plant_state ``<quantity>_<wheel>``. On a straight road the
    rear wheels are equal: one line then, named for both (a second one on top would hide
    the first, also when dashed, as a dense series is drawn as its envelope). The front
    wheel is drawn broad and pale beneath the rear ones."""
    def series(w: str) -> FloatArray:
        return _normal_load(log, w) if quantity == "normal_load" else log.column(
            f"{quantity}_{w}")

    rear_equal = bool(np.array_equal(series("rear_left"), series("rear_right")))
    for w, text in WHEELS_3W:
        if w == "rear_right" and rear_equal:
            continue
        if w == "rear_left" and rear_equal:
            text = "rear left = rear right wheel"
        # the front wheel broad beneath: where the rear wheels run close to it, it shows
        style = ({"linestyle": "--", "alpha": 0.8} if w == "rear_right" else
                 {"linewidth": 2.4, "alpha": 0.55} if w == "front" else {})
        plot(ax, log.t, series(w) * scale, window, text, **style)


def panel_speed_3w(ax: Axes, log: Log, window: Window | None) -> None:
    t, r = log.t, log.wheel_radius
    plot(ax, t, log.column("vehicle_speed") * KMH_PER_MPS, window, "vehicle speed v")
    plot(ax, t, log.column("wheel_speed") * r * KMH_PER_MPS, window,
          f"rear wheels r·ω_c (carrier, controlled; r = {r:g} m)", linestyle="--")
    plot(ax, t, log.column("wheel_speed_front") * r * KMH_PER_MPS, window, "front wheel r·ω_f",
          linestyle="-.")
    if log.speed_ref is not None:
        plot(ax, t, log.speed_ref * KMH_PER_MPS, window, "reference", color="k", linestyle=":",
              linewidth=1.2)
    segment_marks(ax, log, window)
    ax.set_ylabel("speed [km/h]")
    ax.set_title("Vehicle and wheel speed")


def _wheel_panel(quantity: str, ylabel: str, title: str, zero_line: bool = False) -> Panel:
    """A panel of ``<quantity>_<wheel>`` per wheel (:func:`_per_wheel`)."""
    def panel(ax: Axes, log: Log, window: Window | None) -> None:
        _per_wheel(ax, log, window, quantity)
        if zero_line:
            ax.axhline(0.0, color="0.6", linewidth=0.6)
        segment_marks(ax, log, window)
        ax.set_ylabel(ylabel)
        ax.set_title(title)
    return panel


panel_slip_3w = _wheel_panel("slip", "slip ratio [1]", "Longitudinal slip per wheel")


def panel_torque_3w(ax: Axes, log: Log, window: Window | None) -> None:
    t, r = log.t, log.wheel_radius
    plot(ax, t, log.column("motor_torque"), window, "motor torque at the carrier G·Te")
    plot(ax, t, log.column("tire_force") * r, window, "rear tire torque (Fx,rl + Fx,rr)·r",
          linestyle="--")
    if "motor_shaft_torque" in log.state:
        plot(ax, t, log.column("motor_shaft_torque"), window, "motor shaft torque Te",
              linestyle=":")
    segment_marks(ax, log, window)
    ax.set_ylabel("torque [N m]")
    ax.set_title("Motor torque (through the gear and the differential)")


panel_tire_forces = _wheel_panel("tire_force", "longitudinal force Fx [N]",
                                 "Horizontal (longitudinal) tire forces", zero_line=True)


panel_normal_loads = _wheel_panel("normal_load", "normal load Fz [N]",
                                  "Vertical tire forces (normal loads)")


def panel_velocity(ax: Axes, log: Log, window: Window | None) -> None:
    plot(ax, log.t, log.column("vehicle_speed"), window, "vehicle velocity V")
    if log.speed_ref is not None:
        plot(ax, log.t, log.speed_ref, window, "reference", color="k", linestyle=":",
              linewidth=1.2)
    segment_marks(ax, log, window)
    ax.set_ylabel("velocity [m/s]")
    kmh = ax.secondary_yaxis("right", functions=(lambda x: np.multiply(x, KMH_PER_MPS),
                                                 lambda x: np.divide(x, KMH_PER_MPS)))
    kmh.set_ylabel("velocity [km/h]")
    ax.set_title("Vehicle velocity")


def panel_wheel_rpm(ax: Axes, log: Log, window: Window | None) -> None:
    _per_wheel(ax, log, window, "wheel_rpm")
    segment_marks(ax, log, window)
    ax.set_ylabel("wheel speed [rpm]")
    ax.set_title("Wheel speed per wheel")


PANELS_3W: dict[str, list[Panel]] = {
    "speed": [_shaded(panel_speed_3w), _shaded(panel_speed_error)],
    "slip": [_shaded(panel_slip_3w)],
    "torque": [_shaded(panel_torque_3w)],
    "currents": [_shaded(panel_currents)],
    "emf": [_shaded(panel_emf)],
    "duty": [_shaded(panel_duty)],
    "energy": [_shaded(panel_power), _shaded(panel_energy)],
    "dc_bus": [_shaded(panel_dc_voltage), _shaded(panel_power)],
    "tire_forces": [_shaded(panel_tire_forces)],
    "normal_loads": [_shaded(panel_normal_loads)],
    "velocity": [_shaded(panel_velocity)],
    "wheel_rpm": [_shaded(panel_wheel_rpm)],
}
