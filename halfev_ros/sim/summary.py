"""Figures of one run: per-segment tracking, peaks, energy (:func:`summary`)."""

import math

import numpy as np

from halfev_ros.model.plant import kernel as K

KMH_PER_MPS = 3.6


def segment_metrics(res, settle=1.0):
    """Per-segment tracking figures (km/h) and peaks."""
    out = []
    r = res.config["plant"]["wheel_radius"]
    v = res.column("vehicle_speed")
    vw = res.column("wheel_speed") * r
    slip = res.column("slip")
    for seg in res.scenario.segments:
        m = (res.t >= seg.start) & (res.t < seg.start + seg.duration)
        if not m.any():
            continue
        settled_from = seg.start + (seg.ramp_time if seg.kind == "ramp" else 0.0) + settle
        ms = m & (res.t >= settled_from)
        err_v = (v[m] - res.speed_ref[m]) * KMH_PER_MPS
        err_w = (vw - res.speed_ref) * KMH_PER_MPS
        final = seg.v1
        if seg.kind == "ramp" and seg.v1 > seg.v0:
            overshoot = max(0.0, float(np.max(v[m] - final)) * KMH_PER_MPS)
        elif seg.kind == "ramp" and seg.v1 < seg.v0:
            overshoot = max(0.0, float(np.max(final - v[m])) * KMH_PER_MPS)
        else:
            overshoot = 0.0
        out.append({
            "name": seg.name,
            "start_s": seg.start,
            "road": seg.road,
            "slope_deg": math.degrees(seg.slope),
            "mean_abs_speed_error_kmh": float(np.mean(np.abs(err_v))),
            "max_abs_speed_error_kmh": float(np.max(np.abs(err_v))),
            "settled_max_wheel_speed_error_kmh": float(np.max(np.abs(err_w[ms]))) if ms.any() else float("nan"),
            "overshoot_kmh": overshoot,
            "peak_slip": float(np.max(np.abs(slip[m]))),
        })
    return out


def summary(res):
    """One-run figures: tracking per segment, peaks, energy."""
    e = res.energy
    dist = float(res.y_final[K.Y_X] - res.meta["y0"][K.Y_X])
    net_wh = e["dc"] / 3600.0
    out = {
        "scenario": res.scenario.name,
        "duration_s": float(res.duration),
        "distance_m": dist,
        "segments": segment_metrics(res),
        "peak_slip": float(np.max(np.abs(res.column("slip")))),
        "peak_pair_current_A": float(np.max(np.abs(res.column("pair_current")))),
        "peak_motor_torque_Nm": float(np.max(np.abs(res.column("motor_torque")))),
        "energy_drawn_Wh": e["drawn"] / 3600.0,
        "energy_regenerated_Wh": e["regenerated"] / 3600.0,
        "energy_net_Wh": net_wh,
        "Wh_per_km": net_wh / (dist / 1000.0) if dist > 0 else float("nan"),
        "wall_time_s": res.wall_time,
        "real_time_factor": res.duration / res.wall_time if res.wall_time > 0 else float("nan"),
    }
    if res.currents is not None:
        out["peak_phase_current_A"] = float(np.max(np.abs(res.currents)))
    return out


def format_summary(s):
    lines = [f"scenario {s['scenario']}: {s['duration_s']:.1f} s, {s['distance_m'] / 1000:.3f} km, "
             f"real-time factor {s['real_time_factor']:.1f}x"]
    lines.append(f"{'segment':<18} {'road':<5} {'slope':>5} {'mean|e|':>8} {'max|e|':>8} "
                 f"{'settled':>8} {'oversh':>7} {'slip':>7}")
    for g in s["segments"]:
        lines.append(f"{g['name'][:18]:<18} {g['road']:<5} {g['slope_deg']:5.1f} "
                     f"{g['mean_abs_speed_error_kmh']:8.3f} {g['max_abs_speed_error_kmh']:8.3f} "
                     f"{g['settled_max_wheel_speed_error_kmh']:8.3f} {g['overshoot_kmh']:7.3f} "
                     f"{g['peak_slip']:7.4f}")
    lines.append("(speed errors in km/h; 'settled' = wheel speed error 1 s after the ramp)")
    peak_phase = s.get("peak_phase_current_A")
    lines.append(f"peak slip {s['peak_slip']:.4f}, peak pair current {s['peak_pair_current_A']:.1f} A"
                 + (f", peak phase current {peak_phase:.1f} A" if peak_phase is not None else "")
                 + f", peak torque {s['peak_motor_torque_Nm']:.1f} N m")
    lines.append(f"DC energy drawn {s['energy_drawn_Wh']:.2f} Wh, regenerated {s['energy_regenerated_Wh']:.2f} Wh, "
                 f"net {s['energy_net_Wh']:.2f} Wh, {s['Wh_per_km']:.1f} Wh/km")
    return "\n".join(lines)
