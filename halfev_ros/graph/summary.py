# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The figures of a graph run from its recorded bag, in the table ``halfev-sim`` prints.

``halfev-launch --record DIR`` ends with this summary of every vehicle's bag:
per-segment tracking (:func:`halfev_ros.sim.summary.tracking_metrics`, the
one metrics function), peaks and DC energy, from ``plant_state`` (the plant's
own columns) and ``speed_ref``.
"""

import math
from typing import Any

import numpy as np

from halfev_ros.config.params import Config
from halfev_ros.config.scenario import Scenario
from halfev_ros.io import bag
from halfev_ros.sim.summary import (
    add_duty_saturation,
    add_energy_figures,
    format_summary,
    scenario_spans,
    tracking_metrics,
)

M_PER_KM = 1000.0


def _topic(ns, name):
    return f"{ns.rstrip('/')}/{name}"


def bag_summary(path: str, ns: str, config: Config, scenario: Scenario,
                wall_time: float) -> dict[str, Any]:
    """halfev-sim's summary dict for the bag ``path`` of the vehicle in namespace ``ns``;
    ``wall_time`` [s] of the run (for the real-time factor)."""
    state = bag.read_arrays(path, _topic(ns, "plant_state"))
    ref = bag.read_arrays(path, _topic(ns, "speed_ref"))
    # the plant's last plant_state is the end of the run (no speed_ref for it): the tracking
    # figures take the ticks, the energies every row
    n = min(len(state.time_ns), len(ref.time_ns))
    t_all = state.time
    t = t_all[:n]
    every = {label: state.data[:, i] for i, label in enumerate(state.labels)}
    cols = {label: x[:n] for label, x in every.items()}
    r = float(config["plant"]["wheel_radius"])
    dist = float(every["position"][-1] - every["position"][0]) if n else 0.0
    duration = float(t[-1] - t[0]) + 1.0 / float(config["plant"]["speed_loop_rate"]) if n else 0.0
    out: dict[str, Any] = {
        "scenario": scenario.name,
        "duration_s": duration,
        "distance_m": dist,
        "segments": tracking_metrics(t, cols["vehicle_speed"], cols["wheel_speed"] * r,
                                     ref.data[:n], cols["slip"], scenario_spans(scenario)),
        "peak_slip": float(np.max(np.abs(cols["slip"]))) if n else math.nan,
        "peak_pair_current_A": float(np.max(np.abs(cols["pair_current"]))) if n else math.nan,
        "peak_motor_torque_Nm": float(np.max(np.abs(cols["motor_torque"]))) if n else math.nan,
        "wall_time_s": wall_time,
        "real_time_factor": duration / wall_time if wall_time > 0 else math.nan,
    }
    add_energy_figures(out, t_all, every["dc_power"], every["motor_torque_mean"],
                       every["wheel_speed"], scenario_spans(scenario))
    net = out["energy_net_Wh"]
    out["Wh_per_km"] = net / (dist / M_PER_KM) if dist > 0 else math.nan
    duty = (bag.read_arrays(path, _topic(ns, "duty"))
            if _topic(ns, "duty") in bag.topic_types(path) else None)
    if duty is not None and len(duty.time_ns):
        out["duty_saturation_share"] = add_duty_saturation(
            out["segments"], duty.time, duty.data, config["current_pi"]["duty_limit"],
            scenario_spans(scenario))
    return out


def format_bag_summary(path: str, ns: str, config: Config, scenario: Scenario,
                       wall_time: float) -> str:
    """The text table of :func:`bag_summary` (vehicle layouts; a motor bench has no road
    speed to track: one line naming the bag)."""
    if config["plant"]["vehicle_layout"] == "motor_bench":
        return f"summary of the motor bench: halfev-report {path}"
    return format_summary(bag_summary(path, ns, config, scenario, wall_time))
