# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The speed controller against the halfev_ros plant, in one executor (fixture halfev_graph,
from the halfev_ros pytest plugin)."""

import numpy as np
from my_speed_controller.speed_controller import SpeedController

KMH_PER_MPS = 3.6


def test_it_answers_every_tick_and_tracks_the_reference(halfev_graph):
    run = halfev_graph("short_test", nodes={"speed_pi": lambda ns: SpeedController(namespace=ns)})
    assert run.exit_status == 0, run.failures
    t, current_ref = run.topic("current_ref")
    assert len(current_ref) == 1500            # one answer per speed tick of the 1.5 s
    _, speed_ref = run.topic("speed_ref")
    state = run.topic("plant_state")[1]         # {label: values}
    # row n is tick n's; the plant publishes one more, the end-of-run state
    error = (state["vehicle_speed"][:len(speed_ref)] - speed_ref) * KMH_PER_MPS
    # from 60 km/h with an empty integral: the vehicle slows a little, then recovers
    assert np.max(np.abs(error)) < 1.0
    # the 3 km/h-per-second ramp from 0.5 s: a PI without feedforward lags it a little
    assert np.max(np.abs(error[t > 1.0])) < 0.3
    for segment in run.summary["segments"]:     # halfev-sim's per-segment figures
        assert segment["max_abs_speed_error_kmh"] < 1.0, segment


def test_a_larger_gain_follows_the_ramp_closer(halfev_graph):
    def error_with(kp):
        def make(ns):
            from rclpy.parameter import Parameter
            return SpeedController(namespace=ns,
                                   parameter_overrides=[Parameter("kp", value=kp)])
        run = halfev_graph("short_test", nodes={"speed_pi": make}, duration=1.2)
        assert run.exit_status == 0, run.failures
        t, ref = run.topic("speed_ref")
        # row n is tick n's; the plant publishes one more, the end-of-run state
        v = run.topic("plant_state")[1]["vehicle_speed"][:len(t)]
        ramp = t > 0.6
        return np.mean(np.abs(v[ramp] - ref[ramp]))
    assert error_with(120.0) < error_with(30.0)
