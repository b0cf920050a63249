# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A role's control law as a plain Python class, run offline in place of the built-in one.

A *law* is any class with two methods (docs/testing.md, "The same controller offline")::

    class MySpeedController:
        def reset(self, params):      # once before the first tick: the role's parameters
            ...
        def step(self, inputs):       # once per speed-loop tick -> the role's output
            return current_ref_A

For the role ``speed_pi`` ``params`` is a dict of the run's speed_pi section
(``kp``, ``ki``, ``current_limit`` [A], ``feedback``, ... as the built-in node
gets them, the ramp ``feedforward_gain`` resolved and ``initial_integral`` [A]
the steady start's) plus ``dt`` [s], the speed-loop period; ``inputs`` holds
``speed_ref`` [m/s], ``vehicle_speed`` [m/s] and ``wheel_speed`` [rad/s] of the
tick, and ``step`` returns the pair-current reference ``current_ref`` [A].
For the role ``traction`` (with ``traction.enabled``) ``params`` is the traction
section plus ``dt``; ``inputs`` holds the speed PI's ``current_ref`` [A],
``wheel_speed`` [rad/s] and ``vehicle_speed`` [m/s], and ``step`` returns the
limited reference ``traction_ref`` [A].

``halfev-sim --controller speed_pi=pkg.module:Class`` and a sweep's
``base.controller`` run a law in the offline runner (:mod:`halfev_ros.sim.runner`);
``halfev_ros.testing.controller_node`` wraps the same class into a node for the graph.
Both call it with the same values in the same order, so both give the same trajectory.
"""

import importlib
import inspect

from halfev_ros.config.params import ConfigError, loop_ratio, tick_period_ns

# Roles whose law may be a Python class, with the inputs of one tick and the output topic.
LAW_ROLES = {
    "speed_pi": {"inputs": ("speed_ref", "vehicle_speed", "wheel_speed"),
                 "output": "current_ref"},
    "traction": {"inputs": ("current_ref", "wheel_speed", "vehicle_speed"),
                 "output": "traction_ref"},
}


def parse_controller(text):
    """``ROLE=pkg.module:Class`` -> (role, "pkg.module:Class"); ConfigError when malformed."""
    role, sep, target = (text or "").partition("=")
    if not sep or not role or ":" not in target:
        raise ConfigError(f"--controller {text!r}: expected ROLE=pkg.module:Class, e.g. "
                          "speed_pi=my_pkg.law:SpeedPI")
    if role not in LAW_ROLES:
        raise ConfigError(f"--controller {text!r}: role {role!r} cannot take a Python law; "
                          f"roles: {', '.join(LAW_ROLES)}")
    return role, target


def load_law_class(target):
    """Import ``pkg.module:Class``; ConfigError naming what is missing."""
    module_name, _, name = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"controller {target!r}: cannot import {module_name!r} ({exc}); "
                          "is its package installed or on PYTHONPATH?") from None
    cls = getattr(module, name, None)
    if cls is None:
        raise ConfigError(f"controller {target!r}: module {module_name!r} has no {name!r}")
    check_law_class(cls, target)
    return cls


def check_law_class(cls, what=None):
    """Refuse a class without the law's ``reset(params)`` and ``step(inputs)``."""
    what = what or getattr(cls, "__name__", repr(cls))
    if not inspect.isclass(cls):
        raise ConfigError(f"controller {what!r}: expected a class, got {type(cls).__name__}")
    missing = [m for m in ("reset", "step") if not callable(getattr(cls, m, None))]
    if missing:
        raise ConfigError(f"controller {what!r}: the class has no {' or '.join(missing)} "
                          "method (a law needs reset(params) and step(inputs))")
    return cls


def law_params(role, section, initial_integral=None):
    """The ``params`` a law of ``role`` gets at ``reset``: the role's parameters as the
    built-in node has them (``section``; speed_pi: the feedforward gain resolved), the steady
    start's ``initial_integral`` [A] (speed_pi) and ``dt`` [s], the period of its loop."""
    if role not in LAW_ROLES:
        raise ConfigError(f"role {role!r} cannot take a Python law; roles: {', '.join(LAW_ROLES)}")
    out = dict(section)
    if initial_integral is not None:
        out["initial_integral"] = float(initial_integral)
    out["dt"] = loop_ratio(out) * tick_period_ns(out) / 1e9
    return out


def laws_of(controller):
    """``{role: class}`` of a runner's ``controller`` argument: None, a class (speed_pi) or
    a mapping role -> class."""
    if controller is None:
        return {}
    laws = dict(controller) if isinstance(controller, dict) else {"speed_pi": controller}
    unknown = sorted(set(laws) - set(LAW_ROLES))
    if unknown:
        raise ConfigError(f"controller: role(s) {', '.join(unknown)} cannot take a Python law; "
                          f"roles: {', '.join(LAW_ROLES)}")
    return {role: check_law_class(cls) for role, cls in laws.items()}


def laws_of_spec(text):
    """{role: class} of one ``ROLE=pkg.module:Class`` text (None: no law)."""
    if not text:
        return None
    role, target = parse_controller(text)
    return {role: load_law_class(target)}


def new_law(cls, params):
    """An instance of the law ``cls``, reset with ``params``."""
    law = cls()
    law.reset(dict(params))
    return law


def law_output(law, inputs, role="speed_pi"):
    """The law's answer to one tick's ``inputs`` as a float; ConfigError when it is none."""
    value = law.step(inputs)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"controller {type(law).__name__}: step() returned {value!r}; the "
                          f"role {role} expects a number ({LAW_ROLES[role]['output']})") from None
