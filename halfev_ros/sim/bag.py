# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The offline runner's trajectory as a rosbag2 MCAP bag, in the recorder's format.

:func:`write_bag` turns a :class:`halfev_ros.sim.Result` into the bag the recorder node
writes from the running graph: the topics and types of the topic contract
(:mod:`halfev_ros.contract`, written there only) under ``namespace``, the recorder's
log-time rule (the n-th message of a loop's topic at n loop periods of sim time) and its
``custom_data`` keys, so one reader serves both. The current-loop topics are written only
when the run kept them (``result.currents is not None``); ``dc_bus`` and ``odom`` are the
plant node's messages byte for byte. Log times, frames, odometry, the wheel angle, sample
logs and ``custom_data``: docs/bags.md, "Bags from the offline runner". The command line
that writes the sample logs of ``bags/`` is :mod:`halfev_ros.tools.sample_bag`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import yaml

from halfev_ros import contract
from halfev_ros.io import bag, cdr

SOURCE = "halfev-sim"
PARAMS_KEY = "halfev.params_yaml"
SOURCE_KEY = "halfev.source"
WINDOWS_KEY = "halfev.full_rate_windows"
DECIMATION_KEY = "halfev.speed_decimation"
DEFAULT_NAMESPACE = "/"
Ticks = npt.NDArray[np.int64]      # header stamps or log times, integer ns
Rows = npt.NDArray[np.uint8]       # one serialized message per row
Windows = Sequence[tuple[float, float]]   # (t0, t1) sim-time windows [s], ends included

if TYPE_CHECKING:
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim.runner import Result

# Sim time written per block of write_batch calls: short enough that chunks
# stay close to time order, long enough that per-call overhead is negligible.
_BLOCK_S = 0.05

def _stamp_values(time_ns: npt.ArrayLike) -> dict[str, Any]:
    t = np.asarray(time_ns, dtype=np.int64)
    return {"stamp.sec": t // 1_000_000_000, "stamp.nanosec": t % 1_000_000_000}


def joint_state(time_ns: Ticks, names: Sequence[str], position: npt.ArrayLike | None,
                velocity: npt.ArrayLike | None, effort: npt.ArrayLike | None) -> Rows:
    """Encode ``sensor_msgs/msg/JointState`` messages with fixed joint names.

    :param time_ns: ``(n,)`` header stamps, integer ns.
    :param names: joint names (the same in every message).
    :param position: ``(n, len(names))`` rad, or ``None`` for an empty position array.
    :param velocity: ``(n, len(names))`` rad/s.
    :param effort: ``(n, len(names))`` N m.
    :returns: ``(n, size)`` uint8 array, one serialized message per row.
    """
    n = len(time_ns)
    layout = cdr.joint_state_layout(names, with_position=position is not None)
    values = _stamp_values(time_ns)
    for field, data in (("position", position), ("velocity", velocity), ("effort", effort)):
        if data is not None:
            data = np.asarray(data, dtype=np.float64).reshape(n, len(names))
            values.update({f"{field}[{i}]": data[:, i] for i in range(len(names))})
    return layout.encode(n, values)


def battery_state(time_ns: Ticks, voltage: float | npt.ArrayLike, dc_current: npt.ArrayLike,
                  frame_id: str = "", present: bool = True) -> Rows:
    """Encode ``sensor_msgs/msg/BatteryState`` messages of the DC bus.

    The layout is :func:`halfev_ros.io.cdr.battery_state_layout`; ``current`` is
    :func:`halfev_ros.io.cdr.battery_current` of ``dc_current`` (its negative, float32) and
    ``power_supply_status`` follows its sign (:func:`halfev_ros.io.cdr.power_supply_status`).

    :param time_ns: ``(n,)`` header stamps, integer ns.
    :param voltage: bus voltage, V (scalar or ``(n,)``); stored as float32.
    :param dc_current: ``(n,)`` DC-link current drawn, A (plant_state ``dc_current``:
        positive while the motor draws power).
    :param frame_id: ``header.frame_id``.
    """
    n = len(time_ns)
    layout = cdr.battery_state_layout(frame_id, present)
    values = _stamp_values(time_ns)
    values["voltage"] = np.broadcast_to(np.asarray(voltage, dtype=np.float32), (n,))
    current = cdr.battery_current(np.asarray(dc_current, dtype=np.float64).reshape(n))
    values["current"] = current
    values["power_supply_status"] = cdr.power_supply_status(current)
    return layout.encode(n, values)


def odometry(time_ns: Ticks, position: npt.ArrayLike, speed: npt.ArrayLike,
             namespace: str = DEFAULT_NAMESPACE) -> Rows:
    """Encode ``nav_msgs/msg/Odometry`` messages of a vehicle on the road.

    The layout is :func:`halfev_ros.io.cdr.odometry_layout` with the REP-105 frames of
    ``namespace`` (``<prefix>odom``, child ``<prefix>base_link``).

    :param time_ns: ``(n,)`` header stamps, integer ns.
    :param position: ``(n,)`` distance travelled along the road, m (``pose.position.x``).
    :param speed: ``(n,)`` vehicle speed, m/s (``twist.linear.x``, in the body frame).
    """
    n = len(time_ns)
    layout = cdr.odometry_layout(contract.frame_id(namespace, contract.ODOM_FRAME),
                                 contract.frame_id(namespace, contract.BASE_FRAME))
    values = _stamp_values(time_ns)
    values["position.x"] = position
    values["linear.x"] = speed
    return layout.encode(n, values)


def bus_voltage(result: Result) -> float | npt.NDArray[np.float64]:
    """DC bus voltage [V] per speed tick of ``result``: ``dc_voltage``, or the sagged value
    while a scheduled ``dc_sag`` event is active. The scenario's fault schedule is replayed
    at each speed tick's time and position, as the plant node and the offline runner update
    it before they sample the tick's environment; a scalar when the scenario has no events.
    """
    from halfev_ros.model.faults import FaultSchedule
    nominal = float(result.config["plant"]["dc_voltage"])
    events = getattr(result.scenario, "events", ())
    if not events:
        return nominal
    schedule = FaultSchedule(events, nominal)
    _, speed_ns = _periods_ns(result)
    position = result.column("position")
    out = np.empty(len(result.t))
    for j in range(len(out)):
        # the same float as the plant's time_ns / 1e9; no Hall code is needed for the bus
        schedule.update((j * speed_ns) / 1e9, position[j], lambda: 0)
        out[j] = nominal if schedule.vdc is None else schedule.vdc
    return out


def hall_bits(codes: npt.ArrayLike) -> npt.NDArray[np.uint8]:
    """``(n, 3)`` uint8 ``[HA, HB, HC]`` from packed codes ``4*HA + 2*HB + HC``."""
    codes = np.asarray(codes, dtype=np.int64).reshape(-1)
    if codes.size and (codes.min() < 0 or codes.max() > 7):
        raise ValueError(f"hall codes must be in 0..7, got {codes.min()}..{codes.max()}")
    return np.stack([(codes >> 2) & 1, (codes >> 1) & 1, codes & 1], axis=1).astype(np.uint8)


def wheel_angle(result: Result) -> npt.NDArray[np.float64]:
    """Wheel angle per speed tick, rad (see the module docstring)."""
    theta = getattr(result, "theta", None)
    if theta is not None:
        return np.asarray(theta, dtype=np.float64)
    from halfev_ros.model.plant import kernel as K
    w = result.column("wheel_speed")
    theta0 = float(result.meta["y0"][K.Y_THETA]) if "y0" in result.meta else 0.0
    dt = np.diff(result.t)
    return theta0 + np.concatenate(([0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dt)))


def _periods_ns(result: Result) -> tuple[int, int]:
    plant = result.config["plant"]
    current_ns = int(round(1e9 / plant["current_loop_rate"]))
    ratio = int(round(plant["current_loop_rate"] / plant["speed_loop_rate"]))
    return current_ns, current_ns * ratio


def _custom_data(result, namespace, windows, speed_decimation):
    plant = result.config["plant"]
    custom = {
        bag.SCENARIO_NAME_KEY: result.scenario.name,
        bag.SCENARIO_TEXT_KEY: result.scenario.text,
        PARAMS_KEY: yaml.safe_dump(result.config.params_file_dict(), sort_keys=False),
        SOURCE_KEY: SOURCE,
        "halfev.current_loop_rate": repr(float(plant["current_loop_rate"])),
        "halfev.speed_loop_rate": repr(float(plant["speed_loop_rate"])),
        "halfev.start_time": repr(0.0),
        "halfev.namespace": namespace or "/",
        "halfev.log_time": "sim time: tick topics by tick count, /clock by its time",
    }
    if windows is not None:
        custom[WINDOWS_KEY] = ", ".join(f"{a:g}:{b:g}" for a, b in windows)
    if speed_decimation != 1:
        custom[DECIMATION_KEY] = str(int(speed_decimation))
    return custom


def _topic(namespace, name):
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


def _window_ticks(windows, n, period_ns):
    """Sorted indices of the ticks ``k`` (``k < n``, tick time ``k * period_ns``) that lie
    inside any of ``windows``, a list of ``(t0, t1)`` in s with both ends included."""
    spans: list[list[int]] = []   # [k0, k1) per window, merged
    for t0, t1 in sorted(windows):
        if not (math.isfinite(t0) and math.isfinite(t1)) or t1 <= t0:
            raise ValueError(f"window {t0}:{t1}: expected T0:T1 with T0 < T1, in s")
        k0 = max(0, int(math.ceil(t0 * 1e9 / period_ns - 1e-9)))
        k1 = min(n, int(math.floor(t1 * 1e9 / period_ns + 1e-9)) + 1)
        if k1 <= k0:
            continue
        if spans and k0 <= spans[-1][1]:
            spans[-1][1] = max(spans[-1][1], k1)
        else:
            spans.append([k0, k1])
    if not spans:
        return np.zeros(0, dtype=np.int64)
    return np.concatenate([np.arange(a, b, dtype=np.int64) for a, b in spans])


def encode_result(result: Result, namespace: str = DEFAULT_NAMESPACE,
                  windows: Windows | None = None, speed_decimation: int = 1, *,
                  current_loop: bool = True) -> dict[str, tuple[str, Ticks, Rows]]:
    """All messages of ``result`` as ``{topic: (type, log_times_ns, payload_rows)}``.

    :param windows: ``None`` keeps every current-loop tick; a list of
        ``(t0, t1)`` s (ends included) keeps only the current-loop ticks inside them.
    :param current_loop: False leaves the current-loop topics out even when the run kept them.
    :param speed_decimation: keep every N-th speed-loop tick, counted from
        tick 0 (1: all of them); inside ``windows`` every speed-loop tick is kept.
    """
    current_ns, speed_ns = _periods_ns(result)
    n_speed = len(result.t)
    speed_decimation = int(speed_decimation)
    if speed_decimation < 1:
        raise ValueError(f"speed_decimation must be an integer >= 1, got {speed_decimation}")
    keep = np.zeros(n_speed, dtype=bool)
    keep[::speed_decimation] = True
    if windows is not None:
        keep[_window_ticks(windows, n_speed, speed_ns)] = True
    ticks = np.flatnonzero(keep)
    t_speed = ticks * speed_ns
    labels = tuple(getattr(result, "labels", None) or contract.PLANT_STATE_LABELS)
    layout = cdr.MultiArrayLayout.labelled(labels)
    state = result.state[ticks]
    col = {name: state[:, i] for i, name in enumerate(labels)}
    w = col["wheel_speed"]
    if "wheel_speed_rear_left" in col:
        # three_wheeler: free front wheel, rear wheels sharing the carrier torque G*Te
        names = ("front_wheel", "rear_left_wheel", "rear_right_wheel")
        speeds = np.column_stack([result.column(f"wheel_speed_{w_}")
                                  for w_ in ("front", "rear_left", "rear_right")])
        angles = np.vstack([np.zeros((1, 3)), np.cumsum(
            0.5 * (speeds[1:] + speeds[:-1]) * (speed_ns / 1e9), axis=0)])[ticks]
        half = 0.5 * col["motor_torque"]
        efforts = np.column_stack([np.zeros_like(half), half, half])
        wheel_msgs = joint_state(t_speed, names, angles, speeds[ticks], efforts)
    else:
        wheel_msgs = joint_state(t_speed, contract.WHEEL_NAMES, wheel_angle(result)[ticks, None],
                                 w[:, None], col["motor_torque"][:, None])
    vdc = bus_voltage(result)
    base_frame = contract.frame_id(namespace, contract.BASE_FRAME)
    out = {
        "/clock": cdr.clock(t_speed),
        "wheel_speed": cdr.float64(w),
        "vehicle_speed": cdr.float64(col["vehicle_speed"]),
        "wheel_state": wheel_msgs,
        "dc_bus": battery_state(t_speed, vdc if isinstance(vdc, float) else vdc[ticks],
                                col["dc_current"], base_frame),
        "odom": odometry(t_speed, col["position"], col["vehicle_speed"], namespace),
        "plant_state": cdr.float64_multiarray(_with_final(result, state), layout),
        "speed_ref": cdr.float64(result.speed_ref[ticks]),
        "current_ref": cdr.float64(result.current_ref[ticks]),
    }
    times = {name: t_speed for name in out}
    if getattr(result, "final_state", None) is not None:   # the end of the run's row
        times["plant_state"] = np.append(t_speed, n_speed * speed_ns)
    signals = result.current_signals() if current_loop else None
    if signals is not None:
        n_cur = len(signals.duty)
        ticks = (np.arange(n_cur, dtype=np.int64) if windows is None
                 else _window_ticks(windows, n_cur, current_ns))
        t_cur = ticks * current_ns
        out["hall"] = cdr.uint8_multiarray(hall_bits(signals.hall[ticks]))
        out["phase_currents"] = cdr.float64_multiarray(signals.currents[ticks])
        out["duty"] = cdr.float64(signals.duty[ticks])
        out["gates"] = cdr.float64_multiarray(signals.gates[ticks])
        for name in ("hall", "phase_currents", "duty", "gates"):
            times[name] = t_cur
    return {_topic(namespace, name): (contract.TOPIC_BY_NAME[name].type, times[name], rows)
            for name, rows in out.items()}


def _with_final(result: Result, state: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """``state`` rows and, when the run has one, its end-of-run plant_state row."""
    final = getattr(result, "final_state", None)
    return state if final is None else np.vstack([state, final[None, :]])


def write_bag(result: Result, bag_dir: str | os.PathLike[str], compression: str = "zstd",
              namespace: str = DEFAULT_NAMESPACE, windows: Windows | None = None,
              speed_decimation: int = 1, chunk_size: int = bag.DEFAULT_CHUNK_SIZE,
              chunk_interval: float = bag.DEFAULT_CHUNK_INTERVAL,
              progress: Callable[[float], object] | None = None, *,
              current_loop: bool = True) -> dict[str, int]:
    """Write ``result`` (a :class:`halfev_ros.sim.Result`) as a bag directory ``bag_dir``.

    :param compression: MCAP chunk compression, ``zstd``, ``lz4`` or ``none``.
    :param namespace: namespace of the topics (``/clock`` stays global).
    :param windows: ``None`` for every current-loop tick, or a list of
        ``(t0, t1)`` sim-time windows [s] outside which the current-loop topics
        are dropped.
    :param speed_decimation: keep every N-th speed-loop tick outside ``windows``
        (default 1: every tick, the recorder's format).
    :param chunk_size: MCAP chunk size limit, bytes (larger chunks compress better).
    :param chunk_interval: MCAP chunk log-time span limit, s.
    :param progress: optional callable ``(fraction)`` called while writing.
    :param current_loop: False writes no current-loop topics even when the run kept them.
    :returns: ``{topic: message count}``.

    With the defaults every tick of the run is written. Measured on the
    2-core development machine: the 72 s ``paper_2022`` run at 10 kHz
    (3.46 M messages, 115 MB with zstd) takes about 2 s of CPU time
    (docs/performance.md, "Bag writing").
    """
    messages = encode_result(result, namespace, windows, speed_decimation,
                             current_loop=current_loop)
    custom = _custom_data(result, namespace, windows, speed_decimation)
    block_ns = int(_BLOCK_S * 1e9)
    end_ns = max((int(t[-1]) for _, t, _ in messages.values() if len(t)), default=0)
    # metadata.yaml at open and close only: a bag written at once, not a recording
    with bag.BagWriter(bag_dir, compression=compression, metadata=custom, chunk_size=chunk_size,
                       chunk_interval=chunk_interval, metadata_per_topic=False) as writer:
        # Topics in the contract's order, /clock first, as the recorder adds them.
        for topic, (type_name, _, _) in messages.items():
            writer.add_topic(topic, type_name)
        cursor = {topic: 0 for topic in messages}
        lo = 0
        while lo <= end_ns:
            hi = lo + block_ns
            for topic, (_, t, rows) in messages.items():
                i0 = cursor[topic]
                i1 = int(np.searchsorted(t, hi, side="left"))
                if i1 > i0:
                    writer.write_batch(topic, t[i0:i1], rows[i0:i1])
                    cursor[topic] = i1
            lo = hi
            if progress is not None:
                progress(min(1.0, lo / max(end_ns, 1)))
        return writer.counts()


def default_sample_windows(scenario: Scenario, span: float = 0.5) -> list[tuple[float, float]]:
    """Current-loop windows of a sample log: the first ``span`` s and ``span`` s
    centred on the start of the first decelerating ramp (if any), in s."""
    windows = [(0.0, span)]
    for seg in scenario.segments:
        if seg.kind == "ramp" and seg.v1 < seg.v0:
            windows.append((seg.start - span / 2, seg.start + span / 2))
            break
    return windows


SAMPLE_DECIMATION = 10
SAMPLE_CHUNK_SIZE = 4 * 2**20
SAMPLE_CHUNK_INTERVAL = 30.0
