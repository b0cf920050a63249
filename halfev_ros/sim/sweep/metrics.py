# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The metric columns of a sweep row, from one offline run.

Most come from :func:`halfev_ros.sim.summary.summary` (the figures
``halfev-sim`` prints, the duty's saturation share among them); the rest are
computed here from the run's arrays: per-segment settling time, the
saturation share of the current reference, the peak current reference and
whole-run tracking errors.
Segment metrics are named ``seg.<segment name>.<metric>``.
"""

from __future__ import annotations

import fnmatch
import re
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from halfev_ros.sim.summary import saturation_share, summary
from halfev_ros.sim.sweep.spec import SpecError
from halfev_ros.units import KMH_PER_MPS

if TYPE_CHECKING:
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim.runner import Result

# per-segment figures of summary()["segments"]
SUMMARY_SEGMENT_KEYS = ("mean_abs_speed_error_kmh", "max_abs_speed_error_kmh",
                        "settled_max_wheel_speed_error_kmh", "overshoot_kmh", "peak_slip",
                        "duty_saturation_share")
SEGMENT_KEYS = SUMMARY_SEGMENT_KEYS + ("settling_time_s",)
# whole-run figures of summary()
SUMMARY_KEYS = ("distance_m", "peak_slip", "peak_pair_current_A", "peak_phase_current_A",
                "peak_motor_torque_Nm", "energy_drawn_Wh", "energy_regenerated_Wh",
                "energy_net_Wh", "Wh_per_km", "duty_saturation_share")
# whole-run figures computed here
RUN_KEYS = ("mean_abs_speed_error_kmh", "max_abs_speed_error_kmh", "peak_current_ref_A",
            "current_ref_saturation_share")


def segment_names(scenario: Scenario) -> list[str]:
    """Column-safe segment names (runs of other characters than letters, digits, '-' and '_'
    become '_'), made unique with their 1-based position when repeated."""
    names = [re.sub(r"[^0-9A-Za-z_-]+", "_", s.name) for s in scenario.segments]
    return [n if names.count(n) == 1 else f"{n}_{i + 1}" for i, n in enumerate(names)]


def metric_names(scenario: Scenario) -> list[str]:
    """Every metric column a run of ``scenario`` yields, in table order."""
    out = [f"seg.{name}.{key}" for name in segment_names(scenario) for key in SEGMENT_KEYS]
    return out + list(SUMMARY_KEYS) + list(RUN_KEYS)


def select_metrics(patterns: Sequence[str], scenario: Scenario, where: str) -> list[str]:
    """The metric columns matched by ``patterns`` (``fnmatch`` globs; none: all)."""
    names = metric_names(scenario)
    if not patterns:
        return names
    keep = set()
    for pat in patterns:
        hit = fnmatch.filter(names, pat)
        if not hit:
            raise SpecError(f"{where}: metrics: {pat!r} matches no metric, expected some of "
                            f"{names}")
        keep.update(hit)
    return [n for n in names if n in keep]


def settling_time(t: npt.NDArray[np.float64], error_kmh: npt.NDArray[np.float64], start: float,
                  end: float, band_kmh: float) -> float:
    """Time [s] from ``start`` after which ``|error_kmh|`` stays within ``band_kmh`` up to
    ``end``; 0 if it never leaves the band, NaN if it is outside at the end."""
    m = (t >= start) & (t < end)
    if not m.any():
        return float("nan")
    outside = np.abs(error_kmh[m]) > band_kmh
    if not outside.any():
        return 0.0
    last = np.flatnonzero(outside)[-1]
    if last == outside.size - 1:
        return float("nan")
    return float(t[m][last + 1] - start)


def _value(x):
    """A summary figure as a float; NaN for one it lacks (None or absent)."""
    return float("nan") if x is None else float(x)


def run_metrics(res: Result, band_kmh: float) -> dict[str, float]:
    """{metric name: value} of one :class:`~halfev_ros.sim.runner.Result` (every metric)."""
    s = summary(res)
    out = {}
    r = res.config["plant"]["wheel_radius"]
    # the speed the speed loop holds on the reference (speed_pi.feedback): the vehicle's,
    # or the driven wheel's circumferential speed
    if res.config["speed_pi"]["feedback"] == "vehicle":
        regulated = res.column("vehicle_speed")
    else:
        regulated = res.column("wheel_speed") * r
    held_error = (regulated - res.speed_ref) * KMH_PER_MPS
    # summary() leaves out segments the run did not reach: pair them by start time
    by_start = {g["start_s"]: g for g in s["segments"]}
    for seg, name in zip(res.scenario.segments, segment_names(res.scenario), strict=False):
        g = by_start.get(seg.start, {})
        for key in SUMMARY_SEGMENT_KEYS:
            out[f"seg.{name}.{key}"] = _value(g.get(key))
        out[f"seg.{name}.settling_time_s"] = settling_time(
            res.t, held_error, seg.start, seg.start + seg.duration, band_kmh)
    for key in SUMMARY_KEYS:
        out[key] = _value(s.get(key))
    speed_error = np.abs(res.column("vehicle_speed") - res.speed_ref) * KMH_PER_MPS
    out["mean_abs_speed_error_kmh"] = float(np.mean(speed_error))
    out["max_abs_speed_error_kmh"] = float(np.max(speed_error))
    out["peak_current_ref_A"] = float(np.max(np.abs(res.current_ref)))
    out["current_ref_saturation_share"] = saturation_share(
        res.current_ref, res.config["speed_pi"]["current_limit"])
    return out
