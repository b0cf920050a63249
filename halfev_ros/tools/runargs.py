# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The command-line layer shared by the run tools (``halfev-sim``, ``halfev-launch``,
``halfev-soak``): one parser class, number checks, and the inputs of a run.

Every mistake is a :class:`halfev_ros.errors.UserError` (or argparse's own
error, printed the same way): one line ``<prog>: <message>`` on stderr, exit 2.
"""

import argparse
import math
import re
import sys

from halfev_ros.config.params import ROOT, ConfigError, load_config, load_configs, parse_set
from halfev_ros.config.scenario import Scenario
from halfev_ros.errors import UserError

# argparse takes only "-5" and "-.5" for values; "-1e-3" or "-5:-1" would be read as an
# option. No option of these tools starts with a digit, so any "-<digit>" is a value.
_NEGATIVE_VALUE = re.compile(r"^-\.?\d")


class ToolParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (``prog: message``, exit 2) and that takes
    negative numbers of any shape as values."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_VALUE

    def error(self, message):
        self.exit(UserError.exit_code, f"{self.prog}: {message} (see {self.prog} --help)\n")


def check_positive(option, value, unit="s"):
    """Refuse a value that is not a finite number > 0 (None: not given, accepted)."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{option} must be a positive number of {unit}, got {value:g}")


def layout_of(config):
    return str(config["plant"]["vehicle_layout"])


def check_scenario_vehicle(scenario, config, vehicle):
    """Refuse a scenario run on a vehicle of another layout than the one it declares
    (``vehicle:`` in the scenario file): its references and limits are made for it."""
    want = layout_of(load_config(scenario.vehicle))
    got = layout_of(config)
    if got != want:
        raise ConfigError(
            f"scenario {scenario.name!r} is made for vehicle {scenario.vehicle!r} (layout "
            f"{want}); vehicle {vehicle!r} has layout {got}: choose a scenario of that layout")


def load_run_inputs(scenario_name, vehicle=None, sets=None, params_files=(), namespaces=None):
    """(config, scenario) of a run: the scenario file, then its vehicle (or ``vehicle``, which
    must have the same layout), params files and ``--set`` overrides on top. With
    ``namespaces`` (the vehicles of a graph) ``config`` is {namespace: Config}: each section
    and ``--set vehicle.node.key`` applies to the vehicles it names."""
    scenario = Scenario.load(scenario_name)
    configs = load_configs(vehicle or scenario.vehicle, parse_set(sets), params_files or (),
                           namespaces or (ROOT,))
    if vehicle:
        for config in configs.values():
            check_scenario_vehicle(scenario, config, vehicle)
    return (configs if namespaces else configs[ROOT]), scenario


def fail(prog, exc):
    """Print a user error as the one line of a tool; returns its exit status."""
    print(f"{prog}: {exc}", file=sys.stderr)
    return getattr(exc, "exit_code", UserError.exit_code)
