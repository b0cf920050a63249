# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The half_ev panels of ``halfev-report`` (the panels of Fig. 4 of paper 1); the
three_wheeler and motor_bench layouts reuse the current, EMF, duty and energy panels.

A panel is ``panel(ax, log, window)``: it draws on matplotlib axes ``ax`` the
series of :class:`~halfev_ros.tools.report.log.Log` ``log``, zoomed to ``window``
(``(T0, T1)`` s, or None for the whole log).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from halfev_ros.sim.summary import J_PER_WH
from halfev_ros.tools.report.draw import (
    binned_mean,
    no_data,
    partial,
    partial_note,
    plot,
    plot_with_mean,
    segment_marks,
)
from halfev_ros.tools.report.drive import (
    panel_current_tracking,
    panel_dc_voltage,
    panel_normal_loads,
    panel_road_load,
    panel_speed_error,
)
from halfev_ros.tools.report.waveforms import (
    hall_emf_period,
    many_periods,
    period_inset,
    summarized_phases,
)
from halfev_ros.units import KMH_PER_MPS

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from halfev_ros.tools.report.common import FloatArray, Panel, Window
    from halfev_ros.tools.report.log import Log

def panel_speed(ax: Axes, log: Log, window: Window | None) -> None:
    t = log.t
    plot(ax, t, log.column("vehicle_speed") * KMH_PER_MPS, window, "vehicle speed v")
    plot(ax, t, log.column("wheel_speed") * log.wheel_radius * KMH_PER_MPS, window,
          f"wheel speed r·ω (r = {log.wheel_radius:g} m)", linestyle="--")
    if log.speed_ref is not None:
        plot(ax, t, log.speed_ref * KMH_PER_MPS, window, "reference", color="k", linestyle=":",
              linewidth=1.2)
    segment_marks(ax, log, window, names=window is None)
    ax.set_ylabel("speed [km/h]")
    ax.set_title("Vehicle and wheel speed")


def panel_slip(ax: Axes, log: Log, window: Window | None) -> None:
    plot(ax, log.t, log.column("slip"), window, "slip ratio λ")
    segment_marks(ax, log, window)
    ax.set_ylabel("slip ratio [1]")
    ax.set_title("Longitudinal slip of the driven wheel")


def panel_torque(ax: Axes, log: Log, window: Window | None) -> None:
    plot(ax, log.t, log.column("motor_torque"), window, "motor torque Te")
    if "tire_force" in log.state:
        plot(ax, log.t, log.column("tire_force") * log.wheel_radius, window,
              "tire torque Ftx·r", linestyle="--")
    segment_marks(ax, log, window)
    ax.set_ylabel("torque [N m]")
    ax.set_title("Motor torque")


def panel_currents(ax: Axes, log: Log, window: Window | None) -> None:
    shown, long_span = 0, False
    if "phase_currents" in log.fast:
        tc, ic = log.fast["phase_currents"]
        long_span = many_periods(tc, ic[:, 0], window)
        if long_span:
            # the RMS over the three phases is sqrt(2/3) of the pair current in six-step
            shown = summarized_phases(ax, tc, ic, window, "ia, ib, ic", "rms")
        else:
            for i, name in enumerate(("ia", "ib", "ic")):
                shown += plot(ax, tc, ic[:, i], window, name, linewidth=0.8, alpha=0.8)
    if not shown:
        no_data(ax, "no phase_currents samples in this time range")
    elif partial(log, "phase_currents", window):
        partial_note(ax, top=not long_span)
    plot_with_mean(ax, log.t, log.column("dc_current"), window, "DC-link current i_dc", "k")
    if long_span:
        period_inset(ax, tc, ic, window, ("ia", "ib", "ic"), "A")
    ax.set_ylabel("current [A]")
    ax.set_title("Phase currents (current loop) and DC-link current (speed loop)")


def panel_emf(ax: Axes, log: Log, window: Window | None) -> None:
    phases = np.column_stack([log.column(f"emf_{k}") for k in "abc"]) if all(
        f"emf_{k}" in log.state for k in "abc") else None
    if phases is not None and many_periods(log.t, phases[:, 0], window):
        summarized_phases(ax, log.t, phases, window, "ea, eb, ec", "amplitude")
        fine = _hall_emf(log, window)
        if fine is not None:
            period_inset(ax, fine[0], fine[1], None, ("Eab", "ea"), "V",
                         colors=("tab:orange", "tab:blue"), period=slice(0, fine[0].size),
                         note="current-loop samples (Hall edges, Ke·ω)")
        else:
            period_inset(ax, log.t, np.column_stack([log.column("emf_ab"), phases[:, 0]]),
                         window, ("Eab", "ea"), "V", colors=("tab:orange", "tab:blue"),
                         marker=".", note="speed-loop samples")
    else:
        marker = "." if window is not None else None
        # the line EMF first: it is twice as large and would hide ea
        plot(ax, log.t, log.column("emf_ab"), window, "Eab = ea - eb", marker=marker,
             markersize=3, color="tab:orange")
        plot(ax, log.t, log.column("emf_a"), window, "ea", marker=marker, markersize=3,
             color="tab:blue")
    ax.set_ylabel("EMF [V]")
    ax.set_title("Back-EMF (plant_state, speed loop)")


def _hall_emf(log: Log, window: Window | None) -> tuple[FloatArray, FloatArray] | None:
    """One period of Eab and ea at the current-loop samples (:func:`hall_emf_period`), or
    None without ``hall`` samples or the stored Ke."""
    ke = log.plant_param("emf_constant")
    if "hall" not in log.fast or not isinstance(ke, (int, float)):
        return None
    offset = log.plant_param("hall_offset")
    th, bits = log.fast["hall"]
    b = np.asarray(bits, dtype=np.int64).reshape(th.size, -1)
    if b.shape[1] != 3:
        return None
    codes = 4 * b[:, 0] + 2 * b[:, 1] + b[:, 2]
    rotor = log.column("motor_speed" if "motor_speed" in log.state else "wheel_speed")
    return hall_emf_period(th, codes, log.t, rotor, float(ke),
                           float(offset) if isinstance(offset, (int, float)) else 0.0, window)


def panel_duty(ax: Axes, log: Log, window: Window | None) -> None:
    shown = 0
    if "duty" in log.fast:
        td, u = log.fast["duty"]
        u = u.reshape(-1)
        shown = plot(ax, td, u, window, "duty u (range)", linewidth=0.6, color="tab:blue",
                     alpha=0.45)
        # a dense series is drawn as its min/max envelope: a band; its mean is the command
        # the motor sees on average
        tm, um = binned_mean(td, u, window)
        if tm.size:
            ax.plot(tm, um, color="tab:blue", linewidth=1.2, label="duty u, mean per bin")
        if shown and log.duty_limit is not None:
            # the summary's duty_saturation_share counts the ticks on these lines
            # the negative limit only when u comes near it (it would squash the plot)
            near = np.min(u) <= -0.9 * log.duty_limit
            for sign in (1.0, -1.0) if near else (1.0,):
                ax.axhline(sign * log.duty_limit, color="0.3", linewidth=0.8,
                           linestyle="--", label=None if sign < 0 else "duty limit")
    if not shown:
        no_data(ax, "no duty samples in this time range")
    elif partial(log, "duty", window):
        partial_note(ax)
    ax.set_ylabel("duty u [1]")
    ax.set_title("Current-PI command (duty)")


def _energy_series(log: Log) -> tuple[FloatArray, ...]:
    t = log.t
    p = log.column("dc_power")

    def cumulative(y: FloatArray) -> FloatArray:
        return np.concatenate(([0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))) / J_PER_WH

    return t, p, cumulative(p), cumulative(np.maximum(p, 0.0)), cumulative(np.maximum(-p, 0.0))


def panel_power(ax: Axes, log: Log, window: Window | None) -> None:
    t, p, *_ = _energy_series(log)
    plot(ax, t, p / 1000.0, window, "DC power P = Vdc·i_dc")
    ax.axhline(0.0, color="0.6", linewidth=0.6)
    segment_marks(ax, log, window)
    ax.set_ylabel("DC power [kW]")
    ax.set_title("DC-bus power (positive: drawn from the bus)")


def panel_energy(ax: Axes, log: Log, window: Window | None) -> None:
    t, _, net, drawn, regen = _energy_series(log)
    plot(ax, t, net, window, "net")
    plot(ax, t, drawn, window, "drawn", linestyle="--")
    plot(ax, t, regen, window, "regenerated", linestyle="-.")
    segment_marks(ax, log, window)
    ax.set_ylabel("energy [Wh]")
    ax.set_title("Cumulative DC energy")


PANELS: dict[str, list[Panel]] = {
    "speed": [panel_speed, panel_speed_error],
    "slip": [panel_slip],
    "torque": [panel_torque],
    "currents": [panel_currents, panel_current_tracking],
    "emf": [panel_emf],
    "duty": [panel_duty],
    "energy": [panel_power, panel_energy],
    "loads": [panel_normal_loads, panel_road_load],
    "dc_bus": [panel_dc_voltage, panel_power],
}
