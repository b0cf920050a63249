# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The motor_bench layout of ``halfev-report`` (paper 2's drive on a test bench, its
Fig. 6 and Fig. 11): step-response summary per segment and the bench panels.

Speeds in rad/s (``plant_state.wheel_speed`` is the rotor speed, the reference
``speed_ref / r``), torques in N m; figures defined in docs/report.md ("motor_bench").
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from halfev_ros.sim.summary import J_PER_WH, integrate
from halfev_ros.tools.report.common import (
    SETTLE_BAND,
    STEADY_S,
    add_current_loop_figures,
    add_log_energy_figures,
    finite,
    max_abs,
)
from halfev_ros.tools.report.draw import plot, segment_marks
from halfev_ros.tools.report.panels import (
    panel_currents,
    panel_duty,
    panel_emf,
    panel_energy,
    panel_power,
)
from halfev_ros.units import RPM_PER_RAD_S

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from halfev_ros.tools.report.common import FloatArray, Panel, Summary, Window
    from halfev_ros.tools.report.log import Log

TORQUE_MEAN_S = 0.02                # motor bench: running-mean window of the drawn torque, s


def _rpm(w: float | None) -> float | None:
    """``w`` [rad/s] in rpm, None for None."""
    return None if w is None else w * RPM_PER_RAD_S


def settling_time(t: FloatArray, w: FloatArray, target: float, band: float,
                  start: float) -> float | None:
    """Time [s] from ``start`` to the first sample of ``(t, w)`` after which
    ``abs(w - target) <= band`` holds to the last sample; 0.0 when it holds throughout,
    ``None`` when the last sample is outside the band."""
    outside = np.abs(np.asarray(w) - target) > band
    if not outside.any():
        return 0.0
    if outside[-1]:
        return None
    k = int(np.flatnonzero(outside)[-1]) + 1
    return float(t[k] - start)


def bench_segments(log: Log) -> list[Summary]:
    """Step-response figures per scenario segment of a motor-bench log (see the module
    docstring); a list of dicts, speeds in rad/s, torques in N m."""
    t = log.t
    w = log.column("wheel_speed")
    te = log.column("motor_torque")
    p_dc = log.column("dc_power")
    r = log.wheel_radius
    w_ref = log.speed_ref / r if log.speed_ref is not None else None
    if log.scenario is None:
        segs = [("whole log", float(t[0]), float(t[-1]) + 1e-9, "log", math.nan, math.nan, None)]
        w_before = math.nan
    else:
        segs = [(s.name, s.start, s.start + s.duration, s.kind, s.v0 / r, s.v1 / r,
                 s.load_torque) for s in log.scenario.segments]
        w_before = log.scenario.initial_speed / r
    out = []
    for name, start, end, kind, _w0, w1, load in segs:
        m = (t >= start) & (t < end)
        prev, w_before = w_before, w1
        if not m.any():
            continue
        ts, ws, tes = t[m], w[m], te[m]
        item: Summary = {"name": name, "start_s": start, "end_s": end, "kind": kind,
                "load_torque_Nm": load, "speed_ref_rad_s": finite(w1),
                "speed_step_rad_s": None, "settling_band_rad_s": None, "settling_time_s": None,
                "overshoot_rad_s": None, "overshoot_pct": None}
        if w_ref is not None:
            item["max_abs_speed_error_rad_s"] = finite(float(np.nanmax(np.abs(ws - w_ref[m]))))
        if kind in ("hold", "ramp") and math.isfinite(w1):
            step = w1 - prev if math.isfinite(prev) else 0.0
            # a segment without a speed step (a load step): recovery into 2 % of the speed
            band = SETTLE_BAND * (abs(step) if abs(step) > 1e-9 else abs(w1))
            item["speed_step_rad_s"] = step
            item["settling_band_rad_s"] = band
            if band > 0:
                item["settling_time_s"] = settling_time(ts, ws, w1, band, start)
            if step > 1e-9:
                item["overshoot_rad_s"] = max(0.0, float(np.max(ws - w1)))
            elif step < -1e-9:
                item["overshoot_rad_s"] = max(0.0, float(np.max(w1 - ws)))
            if item["overshoot_rad_s"] is not None:
                item["overshoot_pct"] = 100.0 * item["overshoot_rad_s"] / abs(step)
        # the last STEADY_S of the segment, the sample STEADY_S before the end included
        steady = ts >= ts[-1] - STEADY_S - 1e-9
        w_ss = float(np.mean(ws[steady]))
        item["steady_from_s"] = float(ts[steady][0])
        item["steady_speed_rad_s"] = w_ss
        item["steady_torque_Nm"] = float(np.mean(tes[steady]))
        expected = None
        if load is not None and log.viscous_friction is not None:
            expected = load + log.viscous_friction * w_ss
        item["expected_torque_Nm"] = expected
        item["steady_torque_error_Nm"] = (item["steady_torque_Nm"] - expected
                                          if expected is not None else None)
        item["peak_motor_torque_Nm"] = max_abs(tes)
        item["energy_net_Wh"] = integrate(p_dc[m], ts) / J_PER_WH
        out.append(item)
    return out


def summarize_bench(log: Log) -> Summary:
    """Summary of a motor-bench log: step response, torques, currents and energy."""
    t = log.t
    w = log.column("wheel_speed")
    out = {
        "bag": log.path,
        "scenario": log.scenario_name or None,
        "source": log.custom.get("halfev.source") or None,
        "layout": "motor_bench",
        "start_s": float(t[0]),
        "end_s": float(t[-1]),
        "speed_loop_samples": int(t.size),
        "wheel_radius_m": log.wheel_radius,
        "viscous_friction_Nms": log.viscous_friction,
        "segments": bench_segments(log),
        "peak_speed_rad_s": max_abs(w),
        "peak_speed_rpm": _rpm(max_abs(w)),
        "peak_pair_current_A": max_abs(log.column("pair_current")),
        "peak_dc_current_A": max_abs(log.column("dc_current")),
        "peak_motor_torque_Nm": max_abs(log.column("motor_torque")),
        "peak_phase_current_A": None,
        "current_loop_samples": 0,
        "current_loop_coverage_s": 0.0,
    }
    add_log_energy_figures(log, out)   # energies and efficiencies, as halfev-sim's
    add_current_loop_figures(log, out)
    return out


def running_mean(t: FloatArray, y: FloatArray, span: float) -> FloatArray:
    """Mean of ``y`` over ``[t - span/2, t + span/2]`` (clipped to the log) at every ``t``,
    from the trapezoidal integral; ``span`` in s."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if t.size < 2:
        return y.copy()
    c = np.concatenate(([0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))))
    lo = np.clip(t - 0.5 * span, t[0], t[-1])
    hi = np.clip(t + 0.5 * span, t[0], t[-1])
    width = hi - lo
    out = y.copy()
    ok = width > 0
    out[ok] = (np.interp(hi[ok], t, c) - np.interp(lo[ok], t, c)) / width[ok]
    return out


def _bench_items(log: Log) -> list[Summary]:
    """:func:`bench_segments` of ``log``, computed once per log."""
    if log.bench_items is None:
        log.bench_items = bench_segments(log)
    return log.bench_items


def panel_bench_speed(ax: Axes, log: Log, window: Window | None) -> None:
    t = log.t
    plot(ax, t, log.column("wheel_speed"), window, "rotor speed ω", linewidth=1.3)
    if log.speed_ref is not None:
        plot(ax, t, log.speed_ref / log.wheel_radius, window, "reference ω*", color="k",
              linestyle=":", linewidth=1.2)
    banded = False
    for g in _bench_items(log):
        band, w1 = g["settling_band_rad_s"], g["speed_ref_rad_s"]
        if not band or w1 is None:
            continue
        ax.fill_between([g["start_s"], g["end_s"]], w1 - band, w1 + band, color="tab:green",
                        alpha=0.15, linewidth=0,
                        label=None if banded else f"±{100 * SETTLE_BAND:g} % settling band")
        banded = True
        ts = g["settling_time_s"]
        if ts:
            ax.axvline(g["start_s"] + ts, color="tab:green", linestyle="--", linewidth=0.9)
            ax.text(g["start_s"] + ts, 0.04, f" settled {ts:.3f} s after {g['name']}",
                    transform=ax.get_xaxis_transform(), fontsize=7, color="tab:green",
                    ha="left", va="bottom", clip_on=True)
    segment_marks(ax, log, window, names=window is None)
    ax.set_ylabel("speed [rad/s]")
    rpm = ax.secondary_yaxis("right", functions=(lambda x: np.multiply(x, RPM_PER_RAD_S),
                                                 lambda x: np.divide(x, RPM_PER_RAD_S)))
    rpm.set_ylabel("speed [rpm]")
    ax.set_title("Speed response")


def panel_bench_torque(ax: Axes, log: Log, window: Window | None) -> None:
    t = log.t
    te = log.column("motor_torque")
    plot(ax, t, te, window, "Te (speed-loop samples)", color="tab:blue", linewidth=0.6,
          alpha=0.4)
    plot(ax, t, running_mean(t, te, TORQUE_MEAN_S), window,
          f"Te, {1000 * TORQUE_MEAN_S:g} ms running mean", color="tab:blue", linewidth=1.4)
    load = log.load_torque()
    if load is not None:
        plot(ax, t, load, window, "load torque T_L", color="k", linestyle="--", linewidth=1.2)
        if log.viscous_friction is not None:
            plot(ax, t, load + log.viscous_friction * log.column("wheel_speed"), window,
                  f"T_L + B·ω (B = {log.viscous_friction:g} N m s/rad)", color="tab:red",
                  linestyle=":", linewidth=1.5)
    segment_marks(ax, log, window)
    ax.set_ylabel("torque [N m]")
    ax.set_title("Electromagnetic torque and load torque")


def panel_pair_current(ax: Axes, log: Log, window: Window | None) -> None:
    plot(ax, log.t, log.column("pair_current"), window, "pair current i (conducting phases)")
    if log.current_ref is not None:
        plot(ax, log.t, log.current_ref, window, "reference i* (speed-PI output)", color="k",
              linestyle=":", linewidth=1.2)
    segment_marks(ax, log, window)
    ax.set_ylabel("current [A]")
    ax.set_title("Pair current and its reference")


PANELS_BENCH: dict[str, list[Panel]] = {
    "speed": [panel_bench_speed],
    "torque": [panel_bench_torque],
    "currents": [panel_currents],
    "emf": [panel_emf],
    "duty": [panel_duty],
    "energy": [panel_power, panel_energy],
}
