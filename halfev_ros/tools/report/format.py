# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The summary dict of ``halfev-report`` as a text table (:func:`format_summary`)."""

from typing import Any

from halfev_ros.sim.summary import SETTLE_S, format_duty_saturation
from halfev_ros.tools.report.common import SETTLE_BAND, STEADY_S, WHEELS_3W
from halfev_ros.tools.report.diagnostics import format_statuses


def _fmt(x: object, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def format_summary(s: dict[str, Any]) -> str:
    """The summary dict as a text table."""
    text = _format_bench(s) if s.get("layout") == "motor_bench" else _format_vehicle(s)
    if s.get("faults"):
        text += "\nfaults: " + ", ".join(f"{f['name']} ({f['kind']}) {f['start_s']:.3f}-"
                                         f"{f['end_s']:.3f} s" for f in s["faults"])
    lines = format_statuses(s.get("diagnostics") or [])
    if lines:
        text += "\n" + "\n".join(lines)
    return text


def _format_vehicle(s):
    dist = s["distance_m"]
    lines = [f"{s['bag']}: scenario {s['scenario'] or '(none stored)'}"
             + (f", source {s['source']}" if s["source"] else ""),
             f"log {s['start_s']:.3f}-{s['end_s']:.3f} s, {s['speed_loop_samples']} plant_state "
             f"samples, distance {_fmt(dist and dist / 1000.0, '.3f')} km, current-loop data "
             f"{s['current_loop_coverage_s']:.3f} s ({s['current_loop_samples']} samples)",
             f"{'segment':<18} {'road':<5} {'slope':>5} {'mean|e|':>8} {'max|e|':>8} "
             f"{'settl v':>8} {'settl rw':>8} {'oversh':>7} {'slip':>7} {'E [Wh]':>8}"]
    for g in s["segments"]:
        lines.append(
            f"{g['name'][:18]:<18} {g['road'][:5]:<5} {_fmt(g['slope_deg'], '5.1f'):>5} "
            f"{_fmt(g.get('mean_abs_speed_error_kmh'), '8.3f'):>8} "
            f"{_fmt(g.get('max_abs_speed_error_kmh'), '8.3f'):>8} "
            f"{_fmt(g.get('settled_max_speed_error_kmh'), '8.3f'):>8} "
            f"{_fmt(g.get('settled_max_wheel_speed_error_kmh'), '8.3f'):>8} "
            f"{_fmt(g['overshoot_kmh'], '7.3f'):>7} {_fmt(g['peak_slip'], '7.4f'):>7} "
            f"{g['energy_net_Wh']:8.2f}")
    lines += _format_phases(s)
    lines.append(f"(speed errors in km/h; 'settl v', 'settl rw' = |v - v_ref|, |r*w - v_ref| "
                 f"from {SETTLE_S:g} s after the ramp; overshoot of v past the ramp's final "
                 "speed)")
    lines.append(f"peaks: slip {_fmt(s['peak_slip'], '.4f')}, pair current "
                 f"{_fmt(s['peak_pair_current_A'], '.1f')} A, phase current "
                 f"{_fmt(s['peak_phase_current_A'], '.1f')} A, DC current "
                 f"{_fmt(s['peak_dc_current_A'], '.1f')} A, motor torque "
                 f"{_fmt(s['peak_motor_torque_Nm'], '.1f')} N m")
    lines.append(f"energy: drawn {s['energy_drawn_Wh']:.2f} Wh, regenerated "
                 f"{s['energy_regenerated_Wh']:.2f} Wh, net {s['energy_net_Wh']:.2f} Wh, "
                 f"{_fmt(s['Wh_per_km'], '.1f')} Wh/km")
    lines.append(f"efficiency (wheel Te*w over DC power): traction "
                 f"{_fmt(s['traction_efficiency'], '.3f')}, regeneration "
                 f"{_fmt(s['regeneration_efficiency'], '.3f')}")
    if s.get("duty_saturation_share") is not None:
        lines.append(format_duty_saturation(s))
    if s.get("layout") == "three_wheeler":
        lines += _format_three_wheeler(s)
    return "\n".join(lines)


def _format_phases(s):
    """The drive-cycle phases of each cycle segment (WLTC Low ... Extra High, UDDS 1 and 2)."""
    lines = []
    for g in s["segments"]:
        if not g.get("phases"):
            continue
        lines.append(f"{g['name']} by cycle phase: {'phase':<32} {'mean|e|':>8} {'max|e|':>8} "
                     f"{'km':>7} {'E [Wh]':>8} {'Wh/km':>7}")
        for p in g["phases"]:
            dist = p.get("distance_m")
            lines.append(f"{'':<{len(g['name']) + 17}} {p['name'][:32]:<32} "
                         f"{_fmt(p.get('mean_abs_speed_error_kmh'), '8.3f'):>8} "
                         f"{_fmt(p.get('max_abs_speed_error_kmh'), '8.3f'):>8} "
                         f"{_fmt(dist and dist / 1000.0, '7.3f'):>7} "
                         f"{p['energy_net_Wh']:8.2f} {_fmt(p.get('Wh_per_km'), '7.1f'):>7}")
    return lines


def _format_three_wheeler(s):
    names = [w for w, _ in WHEELS_3W]
    lines = [f"{'segment (F RL RR)':<18} {'mean Fz [N]':>20} {'mean Fx [N]':>20} "
             f"{'max rpm':>17}"]
    for g in s["segments"]:
        wh = g.get("wheels")
        if not wh:
            continue
        fz = " ".join(f"{wh[w]['mean_normal_load_N']:6.0f}" for w in names)
        fx = " ".join(f"{wh[w]['mean_tire_force_N']:6.1f}" for w in names)
        rpm = " ".join(f"{wh[w]['max_wheel_rpm']:5.0f}" for w in names)
        lines.append(f"{g['name'][:18]:<18} {fz:>20} {fx:>20} {rpm:>17}")
    lines.append("peaks: wheel rpm " + ", ".join(
        f"{w} {_fmt(s['peak_wheel_rpm'][w], '.0f')}" for w in names)
        + f"; motor {_fmt(s.get('peak_motor_speed_rpm'), '.0f')} rpm, shaft torque "
        f"{_fmt(s.get('peak_motor_shaft_torque_Nm'), '.1f')} N m")
    return lines


def _format_bench(s):
    b = s["viscous_friction_Nms"]
    lines = [f"{s['bag']}: scenario {s['scenario'] or '(none stored)'}"
             + (f", source {s['source']}" if s["source"] else "") + ", layout motor_bench",
             f"log {s['start_s']:.3f}-{s['end_s']:.3f} s, {s['speed_loop_samples']} plant_state "
             f"samples, current-loop data {s['current_loop_coverage_s']:.3f} s "
             f"({s['current_loop_samples']} samples), B = {_fmt(b, 'g')} N m s/rad",
             f"{'segment':<14} {'w_ref':>7} {'step':>7} {'settle':>7} {'oversh':>6} "
             f"{'max|e|':>7} {'T_load':>6} {'T_ss':>7} {'TL+Bw':>7} {'T_peak':>6}"]
    for g in s["segments"]:
        lines.append(
            f"{g['name'][:14]:<14} {_fmt(g['speed_ref_rad_s'], '7.1f'):>7} "
            f"{_fmt(g['speed_step_rad_s'], '7.1f'):>7} {_fmt(g['settling_time_s'], '7.3f'):>7} "
            f"{_fmt(g['overshoot_pct'], '6.2f'):>6} "
            f"{_fmt(g.get('max_abs_speed_error_rad_s'), '7.2f'):>7} "
            f"{_fmt(g['load_torque_Nm'], '6.2f'):>6} {g['steady_torque_Nm']:7.3f} "
            f"{_fmt(g['expected_torque_Nm'], '7.3f'):>7} "
            f"{_fmt(g['peak_motor_torque_Nm'], '6.1f'):>6}")
    lines.append(f"(speeds in rad/s; 'settle' = s from the segment start until the speed stays "
                 f"within {100 * SETTLE_BAND:g} % of the step (of the speed for a load step); "
                 f"overshoot in % of the step; T_ss = mean torque over the last {STEADY_S:g} s, "
                 "N m)")
    lines.append(f"peaks: speed {_fmt(s['peak_speed_rad_s'], '.1f')} rad/s "
                 f"({_fmt(s['peak_speed_rpm'], '.0f')} rpm), pair current "
                 f"{_fmt(s['peak_pair_current_A'], '.1f')} A, phase current "
                 f"{_fmt(s['peak_phase_current_A'], '.1f')} A, DC current "
                 f"{_fmt(s['peak_dc_current_A'], '.1f')} A, torque "
                 f"{_fmt(s['peak_motor_torque_Nm'], '.1f')} N m")
    lines.append(f"energy: drawn {s['energy_drawn_Wh']:.3f} Wh, regenerated "
                 f"{s['energy_regenerated_Wh']:.3f} Wh, net {s['energy_net_Wh']:.3f} Wh; "
                 f"efficiency Te*w over DC power: driving "
                 f"{_fmt(s['traction_efficiency'], '.3f')}, braking "
                 f"{_fmt(s['regeneration_efficiency'], '.3f')}")
    if s.get("duty_saturation_share") is not None:
        lines.append(format_duty_saturation(s))
    return "\n".join(lines)
