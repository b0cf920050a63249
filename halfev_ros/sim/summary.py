# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Figures of one run: per-segment tracking, peaks, energy (:func:`summary`).

:func:`tracking_metrics` computes the per-segment tracking figures from plain
arrays; the offline summary here and ``halfev-report`` (from a bag) both use it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt

from halfev_ros.model.plant.layout import Y_X
from halfev_ros.units import KMH_PER_MPS

if TYPE_CHECKING:
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim.runner import Result

F64 = npt.NDArray[np.float64]
SpanFigures = dict[tuple[str, float], dict[str, Any]]   # {(span name, start [s]): figures}

SETTLE_S = 1.0      # s after the end of a ramp before the settled speed errors count
J_PER_WH = 3600.0
SATURATION_TOLERANCE = 1e-9     # a value within this relative distance of its limit is at it
BOUNDARY_S = 1e-6               # s: a row this close past a segment's start or end is at it


class Span(NamedTuple):
    """One stretch of a run the tracking figures are computed over (a scenario segment)."""
    name: str
    start: float        # s
    end: float          # s, excluded
    kind: str           # 'hold', 'ramp', 'cycle' (or 'log': a whole log without a scenario)
    v0: float           # m/s, speed reference at the start (ramp)
    v1: float           # m/s, final speed reference (ramp)
    ramp_time: float    # s, 0 unless a ramp
    road: str
    slope_deg: float    # degrees, uphill positive


def scenario_spans(scenario: Scenario) -> list[Span]:
    """The :class:`Span` of every segment of ``scenario``."""
    return [Span(s.name, s.start, s.start + s.duration, s.kind, s.v0, s.v1,
                 s.ramp_time if s.kind == "ramp" else 0.0, s.road, math.degrees(s.slope))
            for s in scenario.segments]


def integrate(y: npt.ArrayLike, t: npt.ArrayLike) -> float:
    """Trapezoidal integral of samples ``y`` at times ``t`` (any spacing)."""
    y = np.asarray(y, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if y.size < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def energy_figures(t: F64, dc_power: F64, torque_mean: F64, motor_speed: F64,
                   spans: Sequence[Span]) -> tuple[dict[str, Any], SpanFigures]:
    """DC energies [Wh] and efficiencies of ``plant_state`` rows, whole run and per span.

    Row j holds the means over the speed-loop period ending at ``t[j]`` (dc_power and
    motor_torque_mean come from the plant's integrated energy and torque), so it counts
    ``t[j] - t[j-1]`` seconds of that power: in a full log the DC energy ``sum(p_j*T)`` is
    the plant's integral exactly (the end-of-run row included). Drawn and regenerated are the
    periods' net energies above and below zero; the mechanical power of a period is
    ``torque_mean_j * (w_j-1 + w_j)/2`` with ``w`` the wheel_speed column [rad/s] (the
    speed motor_torque acts at: the rotor in-wheel, the differential carrier of the
    three_wheeler, whose motor_torque is the gear's output G*Te). Row j
    belongs to the span whose start it follows and whose end it does not pass. Per span,
    from the integrated energies: motoring (DC and mechanical energy both > 0) gives the
    traction efficiency ``E_mech/E_dc``, regenerating (both < 0) the regeneration
    efficiency ``E_dc/E_mech``; each at most 1 since the difference is the copper loss. The
    run's efficiencies sum the energies of those spans.

    :returns: (figures dict: energy_drawn_Wh, energy_regenerated_Wh, energy_net_Wh,
        traction_efficiency, regeneration_efficiency (None without such a span)),
        {(span name, start): per-span dict of energy_net_Wh and the two efficiencies})
    """
    t = np.asarray(t, dtype=np.float64)
    p = np.nan_to_num(np.asarray(dc_power, dtype=np.float64))
    tq = np.nan_to_num(np.asarray(torque_mean, dtype=np.float64))
    w = np.asarray(motor_speed, dtype=np.float64)
    # a row's means stand for the time since the row before (one period in a full log, the
    # gap where rows were left out: a decimated sample bag, lost messages); the first
    # row's period lies before the log
    span = np.zeros_like(t)
    span[1:] = np.diff(t)
    e_dc = p * span
    e_mech = np.zeros_like(e_dc)
    if t.size > 1:
        e_mech[1:] = tq[1:] * 0.5 * (w[1:] + w[:-1]) * span[1:]
    out: dict[str, Any] = {"energy_drawn_Wh": float(np.sum(np.maximum(e_dc, 0.0))) / J_PER_WH,
           "energy_regenerated_Wh": float(np.sum(np.maximum(-e_dc, 0.0))) / J_PER_WH,
           "energy_net_Wh": float(np.sum(e_dc)) / J_PER_WH}
    per: SpanFigures = {}
    sums = {"traction": [0.0, 0.0], "regeneration": [0.0, 0.0]}
    for sp in spans:
        # log times in s from ns (bag) or from ticks (runner) may differ in the last bit at
        # a segment boundary: a margin far below any tick period
        m = (t > sp.start + BOUNDARY_S) & (t <= sp.end + BOUNDARY_S)
        dc, mech = float(np.sum(e_dc[m])), float(np.sum(e_mech[m]))
        item: dict[str, float | None] = {"energy_net_Wh": dc / J_PER_WH,
                                         "traction_efficiency": None,
                                         "regeneration_efficiency": None}
        if dc > 0.0 and mech > 0.0:
            item["traction_efficiency"] = mech / dc
            sums["traction"][0] += mech
            sums["traction"][1] += dc
        elif dc < 0.0 and mech < 0.0:
            item["regeneration_efficiency"] = dc / mech
            sums["regeneration"][0] += dc
            sums["regeneration"][1] += mech
        per[(sp.name, sp.start)] = item
    for kind, (num, den) in sums.items():
        out[f"{kind}_efficiency"] = num / den if den != 0.0 else None
    return out, per


def add_energy_figures(out: dict[str, Any], t: F64, dc_power: F64, torque_mean: F64,
                       motor_speed: F64, spans: Sequence[Span]) -> dict[str, Any]:
    """:func:`energy_figures` into the summary ``out`` (its ``segments`` items from
    :func:`tracking_metrics` over ``spans``: their ``energy_net_Wh`` and efficiencies)."""
    figures, per = energy_figures(t, dc_power, torque_mean, motor_speed, spans)
    out.update(figures)
    for item in out["segments"]:
        item.update(per.get((item["name"], item["start_s"]), {}))
    return out


def _overshoot(span, v):
    """km/h past a ramp's final speed in the ramp's direction, None unless a ramp."""
    if span.kind == "ramp" and span.v1 > span.v0:
        return max(0.0, float(np.max(v - span.v1)) * KMH_PER_MPS)
    if span.kind == "ramp" and span.v1 < span.v0:
        return max(0.0, float(np.max(span.v1 - v)) * KMH_PER_MPS)
    return None


def tracking_metrics(t: F64, speed: F64, wheel_speed: F64, speed_ref: F64 | None, slip: F64,
                     spans: Sequence[Span], settle: float = SETTLE_S, dc_power: F64 | None = None,
                     missing: float | None = math.nan, no_overshoot: float | None = 0.0,
                     span_fields: bool = False) -> list[dict[str, Any]]:
    """Tracking figures per span: a list of dicts (speeds errors in km/h).

    Per span with samples (``start <= t < end``): ``mean_abs_speed_error_kmh`` and
    ``max_abs_speed_error_kmh`` of ``speed - speed_ref`` (NaN references, before the
    first one was logged, left out); ``settled_max_speed_error_kmh`` and
    ``settled_max_wheel_speed_error_kmh``, the largest ``|speed - speed_ref|`` and
    ``|wheel_speed - speed_ref|`` from ``settle`` s after the end of the ramp (the driven
    wheel leads the vehicle by the tire slip: which one is zero depends on
    ``speed_pi.feedback``);
    ``overshoot_kmh`` past a ramp's final speed; ``peak_slip``; with ``dc_power`` [W],
    ``energy_net_Wh`` (trapezoidal over the span's samples).

    :param t: s, sample times (sorted)
    :param speed: m/s, vehicle speed at ``t``
    :param wheel_speed: m/s, wheel circumferential speed ``r*w`` at ``t``
    :param speed_ref: m/s, speed reference at ``t``; None leaves the error figures out
    :param slip: slip ratio at ``t``
    :param spans: :class:`Span` items
    :param missing: the value of a figure without a value (no settled sample, NaN
        statistics, an undefined slope): NaN, or None (JSON null; then every such
        figure is None, infinite values included)
    :param no_overshoot: ``overshoot_kmh`` of a span that is not a ramp
    :param span_fields: add ``end_s`` and ``kind`` after ``start_s``
    """
    def value(x):
        return missing if missing is None and not math.isfinite(x) else float(x)

    out = []
    for sp in spans:
        m = (t >= sp.start) & (t < sp.end)
        if not m.any():
            continue
        item = {"name": sp.name, "start_s": sp.start}
        if span_fields:
            item.update(end_s=sp.end, kind=sp.kind)
        item.update(road=sp.road, slope_deg=value(sp.slope_deg))
        if speed_ref is not None:
            err_v = (speed[m] - speed_ref[m]) * KMH_PER_MPS
            ms = m & (t >= sp.start + sp.ramp_time + settle)
            err_w = (wheel_speed[ms] - speed_ref[ms]) * KMH_PER_MPS
            err_s = (speed[ms] - speed_ref[ms]) * KMH_PER_MPS
            item["mean_abs_speed_error_kmh"] = value(np.nanmean(np.abs(err_v)))
            item["max_abs_speed_error_kmh"] = value(np.nanmax(np.abs(err_v)))
            item["settled_max_speed_error_kmh"] = (
                value(np.nanmax(np.abs(err_s))) if err_s.size else missing)
            item["settled_max_wheel_speed_error_kmh"] = (
                value(np.nanmax(np.abs(err_w))) if err_w.size else missing)
        overshoot = _overshoot(sp, speed[m])
        item["overshoot_kmh"] = no_overshoot if overshoot is None else overshoot
        item["peak_slip"] = float(np.max(np.abs(slip[m])))
        if dc_power is not None:
            item["energy_net_Wh"] = integrate(dc_power[m], t[m]) / J_PER_WH
        out.append(item)
    return out


def saturation_share(values: npt.ArrayLike, limit: float) -> float:
    """Share of the samples ``values`` with ``|value|`` at ``limit`` (within
    :data:`SATURATION_TOLERANCE`), NaN without samples."""
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if values.size == 0:
        return math.nan
    return float(np.mean(np.abs(values) >= limit * (1.0 - SATURATION_TOLERANCE)))


def add_duty_saturation(segments: list[dict[str, Any]], t: F64, duty: F64, limit: float,
                        spans: Sequence[Span], missing: float | None = math.nan) -> float | None:
    """Add ``duty_saturation_share`` (share of the current-loop ticks with ``|u|`` at the
    duty limit) to every item of ``segments`` (from :func:`tracking_metrics` over ``spans``);
    returns the share over all ticks. Without duty samples in a span its share is
    ``missing``.

    :param t: s, current-loop tick times of ``duty``
    :param limit: ``current_pi.duty_limit``
    """
    t = np.asarray(t, dtype=np.float64)
    duty = np.asarray(duty, dtype=np.float64).reshape(-1)
    by_span = {(sp.name, sp.start): sp for sp in spans}
    for item in segments:
        sp = by_span.get((item["name"], item["start_s"]))
        m = (t >= sp.start) & (t < sp.end) if sp is not None else np.zeros(t.shape, bool)
        item["duty_saturation_share"] = saturation_share(duty[m], limit) if m.any() else missing
    share = saturation_share(duty, limit)
    return missing if missing is None and not math.isfinite(share) else share


def segment_metrics(res: Result, settle: float = SETTLE_S) -> list[dict[str, Any]]:
    """Per-segment tracking figures (km/h) and peaks of an offline :class:`.runner.Result`."""
    r = res.config["plant"]["wheel_radius"]
    return tracking_metrics(res.t, res.column("vehicle_speed"), res.column("wheel_speed") * r,
                            res.speed_ref, res.column("slip"), scenario_spans(res.scenario),
                            settle)


def summary(res: Result) -> dict[str, Any]:
    """One-run figures: tracking per segment, peaks, energy (:func:`energy_figures` of the
    plant_state rows and the end-of-run row, as a bag of the run holds them)."""
    dist = float(res.y_final[Y_X] - res.meta["y0"][Y_X])
    out: dict[str, Any] = {
        "scenario": res.scenario.name,
        "duration_s": float(res.duration),
        "distance_m": dist,
        "segments": segment_metrics(res),
        "peak_slip": float(np.max(np.abs(res.column("slip")))),
        "peak_pair_current_A": float(np.max(np.abs(res.column("pair_current")))),
        "peak_motor_torque_Nm": float(np.max(np.abs(res.column("motor_torque")))),
        "wall_time_s": res.wall_time,
        "real_time_factor": res.duration / res.wall_time if res.wall_time > 0 else float("nan"),
    }
    t, state = res.t, res.state
    if res.final_state is not None:
        t = np.append(t, res.duration)
        state = np.vstack([state, res.final_state[None, :]])
    labels = list(res.labels)

    def column(name: str) -> F64:
        return state[:, labels.index(name)]

    add_energy_figures(out, t, column("dc_power"), column("motor_torque_mean"),
                       column("wheel_speed"), scenario_spans(res.scenario))
    net_wh = out["energy_net_Wh"]
    out["Wh_per_km"] = net_wh / (dist / 1000.0) if dist > 0 else float("nan")
    if res.currents is not None:
        out["peak_phase_current_A"] = float(np.max(np.abs(res.currents)))
    if res.duty is not None and res.current_t is not None:
        out["duty_saturation_share"] = add_duty_saturation(
            out["segments"], res.current_t, res.duty, res.config["current_pi"]["duty_limit"],
            scenario_spans(res.scenario))
    return out


def format_summary(s: Mapping[str, Any]) -> str:
    """The offline summary dict as a text table."""
    lines = [f"scenario {s['scenario']}: {s['duration_s']:.1f} s, "
             f"{s['distance_m'] / 1000:.3f} km, real-time factor {s['real_time_factor']:.1f}x"]
    lines.append(f"{'segment':<18} {'road':<5} {'slope':>5} {'mean|e|':>8} {'max|e|':>8} "
                 f"{'settl v':>8} {'settl rw':>8} {'oversh':>7} {'slip':>7}")
    for g in s["segments"]:
        lines.append(f"{g['name'][:18]:<18} {g['road']:<5} {g['slope_deg']:5.1f} "
                     f"{g['mean_abs_speed_error_kmh']:8.3f} {g['max_abs_speed_error_kmh']:8.3f} "
                     f"{g['settled_max_speed_error_kmh']:8.3f} "
                     f"{g['settled_max_wheel_speed_error_kmh']:8.3f} {g['overshoot_kmh']:7.3f} "
                     f"{g['peak_slip']:7.4f}")
    lines.append("(speed errors in km/h of the vehicle speed v; 'settl v', 'settl rw': largest "
                 "error of v and of the wheel speed r*w from 1 s after the ramp; overshoot of v)")
    if s.get("duty_saturation_share") is not None:
        lines.append(format_duty_saturation(s))
    peak_phase = s.get("peak_phase_current_A")
    lines.append(f"peak slip {s['peak_slip']:.4f}, "
                 f"peak pair current {s['peak_pair_current_A']:.1f} A"
                 + (f", peak phase current {peak_phase:.1f} A" if peak_phase is not None else "")
                 + f", peak torque {s['peak_motor_torque_Nm']:.1f} N m")
    lines.append(f"DC energy drawn {s['energy_drawn_Wh']:.2f} Wh, "
                 f"regenerated {s['energy_regenerated_Wh']:.2f} Wh, "
                 f"net {s['energy_net_Wh']:.2f} Wh, {s['Wh_per_km']:.1f} Wh/km")
    lines.append(format_efficiencies(s))
    return "\n".join(lines)


def format_efficiencies(s: Mapping[str, Any]) -> str:
    """One line: the traction and regeneration efficiencies of a summary (integrated
    energies of the motoring and the regenerating segments, :func:`energy_figures`)."""
    def value(x):
        return "-" if x is None else f"{x:.3f}"

    return (f"efficiency (integrated energies per segment): traction "
            f"{value(s.get('traction_efficiency'))}, regeneration "
            f"{value(s.get('regeneration_efficiency'))}")


def format_duty_saturation(s: Mapping[str, Any]) -> str:
    """One line: the share of current-loop ticks with the duty at its limit, whole run and
    per segment (summary keys ``duty_saturation_share``)."""
    def pct(x):
        return "-" if x is None or not math.isfinite(x) else f"{100.0 * x:.1f} %"

    per = ", ".join(f"{g['name']} {pct(g.get('duty_saturation_share'))}"
                    for g in s["segments"] if "duty_saturation_share" in g)
    return (f"duty at its limit (saturated): {pct(s['duty_saturation_share'])} of the "
            f"current-loop ticks" + (f"; per segment: {per}" if per else ""))
