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
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NoReturn, overload

from halfev_ros.config.params import (
    ROOT,
    ConfigError,
    load_config,
    load_configs,
    loop_ratio,
    parse_set,
    tick_period_ns,
)
from halfev_ros.config.scenario import Scenario
from halfev_ros.errors import UserError

if TYPE_CHECKING:
    from halfev_ros.config.params import Config

# argparse takes only "-5" and "-.5" for values; "-1e-3" or "-5:-1" would be read as an
# option. No option of these tools starts with a digit, so any "-<digit>" is a value.
_NEGATIVE_VALUE = re.compile(r"^-\.?\d")


class ToolParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (``prog: message``, exit 2) and that takes
    negative numbers of any shape as values."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_VALUE

    def error(self, message: str) -> NoReturn:
        """Exit with status 2 after one line ``prog: message``."""
        self.exit(UserError.exit_code, f"{self.prog}: {message} (see {self.prog} --help)\n")


def check_positive(option: str, value: float | None, unit: str = "s") -> None:
    """Refuse a value that is not a finite number > 0 (None: not given, accepted)."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{option} must be a positive number of {unit}, got {value:g}")


def check_range(option: str, value: float | None, low: float, high: float,
                unit: str = "s") -> None:
    """Refuse a value outside [low, high] (None: not given, accepted)."""
    check_positive(option, value, unit)
    if value is not None and not low <= value <= high:
        raise ConfigError(f"{option} must be within {low:g} and {high:g} {unit}, got {value:g}")


# --rate of a paced run [sim seconds per wall second]: slower than RATE_MIN a run of seconds
# takes days; faster than RATE_MAX no machine keeps the pace.
RATE_MIN, RATE_MAX = 1e-3, 1e3
# Characters of a vehicle namespace: its topics' names (namespace + topic, plus the DDS
# prefix) must stay within the 255 that DDS takes.
MAX_NAMESPACE_CHARS = 100

# A run's end past its scenario's end this much [s] is still taken (rounding of ticks).
DURATION_SLACK_S = 1e-9


def check_duration(duration: float | None, scenario: Scenario, config: "Config",
                   option: str = "--duration") -> None:
    """Refuse a run duration [s] shorter than one speed-loop tick or past the scenario's end
    (the references end there: a longer run would hold the last one, unasked)."""
    if duration is None:
        return
    check_positive(option, duration)
    vals = config["plant"]
    tick = loop_ratio(vals) * tick_period_ns(vals) / 1e9
    if duration < tick:
        raise ConfigError(f"{option} {duration:g} s is shorter than one speed-loop tick "
                          f"({tick:g} s)")
    if duration > scenario.duration + DURATION_SLACK_S:
        raise ConfigError(f"{option} {duration:g} s is past the end of scenario "
                          f"{scenario.name!r} ({scenario.duration:g} s): give at most that, "
                          "or a scenario with more segments")


def layout_of(config: "Config") -> str:
    """The vehicle layout of ``config`` (plant.vehicle_layout)."""
    return str(config["plant"]["vehicle_layout"])


def check_scenario_vehicle(scenario: Scenario, config: "Config", vehicle: str) -> None:
    """Refuse a scenario run on a vehicle of another layout than the one it declares
    (``vehicle:`` in the scenario file): its references and limits are made for it."""
    want = layout_of(load_config(scenario.vehicle))
    got = layout_of(config)
    if got != want:
        raise ConfigError(
            f"scenario {scenario.name!r} is made for vehicle {scenario.vehicle!r} (layout "
            f"{want}); vehicle {vehicle!r} has layout {got}: choose a scenario of that layout")


def load_configs_with_sets(vehicle: str, sets: Sequence[str] | None,
                           params_files: Sequence[str] = (),
                           namespaces: Sequence[str] = (ROOT,)) -> dict[str, "Config"]:
    """``load_configs`` with the ``--set`` overrides ``sets``; a value the checks refuse is
    blamed on its ``--set`` argument, not on the vehicle file it overrides."""
    # the files alone first: their errors name them
    base = load_configs(vehicle, {}, params_files, namespaces)
    if not sets:
        return base
    try:
        return load_configs(vehicle, parse_set(sets), params_files, namespaces)
    except ConfigError as exc:
        source = next(iter(base.values())).source
        for item in sets:
            try:
                load_configs(vehicle, parse_set([item]), params_files, namespaces)
            except ConfigError as one:
                message = str(one)
                if message.startswith(source + ": "):
                    message = message[len(source) + 2:]
                raise ConfigError(f"--set {item!r}: {message}") from None
        raise exc from None


@overload
def load_run_inputs(scenario_name: str, vehicle: str | None = None,
                    sets: Sequence[str] | None = None, params_files: Sequence[str] | None = (),
                    namespaces: None = None) -> tuple["Config", Scenario]: ...
@overload
def load_run_inputs(scenario_name: str, vehicle: str | None, sets: Sequence[str] | None,
                    params_files: Sequence[str] | None,
                    namespaces: Sequence[str]) -> tuple[dict[str, "Config"], Scenario]: ...
def load_run_inputs(scenario_name: str, vehicle: str | None = None,
                    sets: Sequence[str] | None = None, params_files: Sequence[str] | None = (),
                    namespaces: Sequence[str] | None = None
                    ) -> tuple["Config | dict[str, Config]", Scenario]:
    """(config, scenario) of a run: the scenario file, then its vehicle (or ``vehicle``, which
    must have the same layout), params files and ``--set`` overrides on top. With
    ``namespaces`` (the vehicles of a graph) ``config`` is {namespace: Config}: each section
    and ``--set vehicle.node.key`` applies to the vehicles it names."""
    scenario = Scenario.load(scenario_name)
    configs = load_configs_with_sets(vehicle or scenario.vehicle, sets, params_files or (),
                                     namespaces or (ROOT,))
    if vehicle:
        for config in configs.values():
            check_scenario_vehicle(scenario, config, vehicle)
    return (configs if namespaces else configs[ROOT]), scenario


def fail(prog: str, exc: BaseException) -> int:
    """Print a user error as the one line of a tool; returns its exit status."""
    print(f"{prog}: {exc}", file=sys.stderr)
    return getattr(exc, "exit_code", UserError.exit_code)
