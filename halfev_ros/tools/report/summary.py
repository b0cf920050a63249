# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The report's summary of a log (:func:`summarize`); its figures are defined in
docs/report.md ("Summary"); the per-segment tracking figures are those of the
offline summary (:func:`halfev_ros.sim.summary.tracking_metrics`)."""

import yaml

from halfev_ros.config.cycles import cycle_phases
from halfev_ros.sim.summary import SETTLE_S, Span, integrate, tracking_metrics
from halfev_ros.tools.report.common import (
    Summary,
    add_current_loop_figures,
    add_log_energy_figures,
    max_abs,
)
from halfev_ros.tools.report.diagnostics import node_statuses
from halfev_ros.tools.report.log import Log
from halfev_ros.tools.report.motor_bench import summarize_bench
from halfev_ros.tools.report.three_wheeler import add_three_wheeler


def summarize(log: Log) -> Summary:
    """The summary dict of ``log``; its keys depend on ``log.layout``."""
    if log.layout == "motor_bench":
        out = summarize_bench(log)
    else:
        out = summarize_vehicle(log)
        if log.layout == "three_wheeler":
            add_three_wheeler(log, out)
    out["faults"] = [{"name": name, "kind": kind, "start_s": t0, "end_s": t1}
                     for name, kind, t0, t1 in log.faults]
    out["diagnostics"] = node_statuses(log)
    return out


def summarize_vehicle(log: Log) -> Summary:
    """Summary of a vehicle log (half_ev, and the common part of three_wheeler)."""
    t = log.t
    slip = log.column("slip")
    p_dc = log.column("dc_power")
    te = log.column("motor_torque")
    # missing figures are JSON null; a segment that is not a ramp has no overshoot
    segments = tracking_metrics(t, log.column("vehicle_speed"),
                                log.column("wheel_speed") * log.wheel_radius, log.speed_ref,
                                slip, log.segments(), SETTLE_S, dc_power=p_dc, missing=None,
                                no_overshoot=None, span_fields=True)
    # the distance from odom (the REP-105 pose along the road); plant_state position, the
    # same value, in bags written before odom existed
    position = log.state.get("position")
    distance, distance_source = None, None
    if log.odom is not None:
        distance, distance_source = log.odom.distance(), "odom"
    elif position is not None:
        distance = float(position[-1] - position[0])
        distance_source = "plant_state.position"
    out: Summary = {
        "bag": log.path,
        "scenario": log.scenario_name or None,
        "source": log.custom.get("halfev.source") or None,
        "start_s": float(t[0]),
        "end_s": float(t[-1]),
        "speed_loop_samples": int(t.size),
        "wheel_radius_m": log.wheel_radius,
        "distance_m": distance,
        "distance_source": distance_source,
        "segments": segments,
        "peak_slip": max_abs(slip),
        "peak_pair_current_A": max_abs(log.column("pair_current")),
        "peak_dc_current_A": max_abs(log.column("dc_current")),
        "peak_motor_torque_Nm": max_abs(te),
        "peak_phase_current_A": None,
        "current_loop_samples": 0,
        "current_loop_coverage_s": 0.0,
    }
    add_log_energy_figures(log, out)   # energies and efficiencies, as halfev-sim's
    net = out["energy_net_Wh"]
    out["Wh_per_km"] = net / (distance / 1000.0) if distance and distance > 0 else None
    add_current_loop_figures(log, out)
    add_cycle_phases(log, out)
    return out


def _segment_cycles(log: Log) -> list[str | None]:
    """The ``cycle`` key of every segment of the stored scenario (None where none)."""
    try:
        if log.scenario is None:
            return []
        data = yaml.safe_load(log.scenario.text)
        segs = data["scenario"]["segments"]
        return [seg.get("cycle") if isinstance(seg, dict) else None for seg in segs]
    except (yaml.YAMLError, KeyError, TypeError):
        return []


def add_cycle_phases(log: Log, out: Summary) -> None:
    """Per phase of each drive-cycle segment (WLTC Low/Medium/High/Extra High, UDDS phases
    1 and 2, :data:`halfev_ros.config.cycles.CYCLE_PHASES`): the tracking figures, the
    distance [m], the net DC energy [Wh] and Wh/km, as ``segments[i]["phases"]``."""
    if log.scenario is None:
        return
    by_name = {g["name"]: g for g in out["segments"]}
    t, v = log.t, log.column("vehicle_speed")
    for seg, cycle in zip(log.scenario.segments, _segment_cycles(log), strict=False):
        g = by_name.get(seg.name)
        phases = cycle_phases(cycle) if cycle and seg.kind == "cycle" else ()
        if g is None or not phases:
            continue
        spans = [Span(name, seg.start + a, min(seg.start + b, seg.start + seg.duration),
                      "cycle", 0.0, 0.0, 0.0, seg.road, g.get("slope_deg") or 0.0)
                 for name, a, b in phases if a < seg.duration]
        rows = tracking_metrics(t, v, log.column("wheel_speed") * log.wheel_radius,
                                log.speed_ref, log.column("slip"), spans, SETTLE_S,
                                dc_power=log.column("dc_power"), missing=None,
                                no_overshoot=None, span_fields=True)
        for row in rows:
            m = (t >= row["start_s"]) & (t < row["end_s"])
            dist = integrate(v[m], t[m])
            row["distance_m"] = dist
            row["Wh_per_km"] = row["energy_net_Wh"] / (dist / 1000.0) if dist > 0 else None
        g["phases"] = rows
