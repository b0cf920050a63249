# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The speed law in plain Python: a PI on the vehicle speed with clamping anti-windup.

The interface halfev_ros runs offline (``halfev-sim --controller
speed_pi=my_speed_controller.law:SpeedPI``): ``reset(params)`` once, then
``step(inputs)`` once per speed-loop tick, returning the pair-current
reference [A]. The node (``speed_controller.py``) calls the same class.
"""


class SpeedPI:
    """``i_ref = clip(kp*e + I)``, ``e = (v_ref - v)/r`` [rad/s]; the integral ``I`` [A]
    grows by ``ki*e*dt`` only while the output is inside the limits."""

    def reset(self, params):
        """``params``: kp [A s/rad], ki [A/rad], current_limit [A], wheel_radius [m],
        dt [s] (speed-loop period), initial_integral [A]."""
        self.kp = params["kp"]
        self.ki = params["ki"]
        self.limit = params["current_limit"]
        self.radius = params["wheel_radius"]
        self.dt = params["dt"]
        self.integral = params.get("initial_integral", 0.0)

    def step(self, inputs):
        """``inputs``: speed_ref [m/s], vehicle_speed [m/s] -> current_ref [A]."""
        error = (inputs["speed_ref"] - inputs["vehicle_speed"]) / self.radius
        u = self.kp * error + self.integral
        if -self.limit < u < self.limit:
            self.integral += self.ki * error * self.dt
        return max(-self.limit, min(self.limit, u))
