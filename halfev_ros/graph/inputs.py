# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The inputs of a recorded drive: re-run a bag with its own scenario and parameters."""

import os
import tempfile
from collections.abc import Mapping, Sequence
from typing import Any, overload

import yaml

from halfev_ros.config.params import (
    NODE_SPECS,
    ROOT,
    Config,
    ConfigError,
    load_config,
    load_configs,
)
from halfev_ros.config.scenario import Scenario
from halfev_ros.config.yamlsafe import load_yaml
from halfev_ros.io import bag
from halfev_ros.sim.bag import PARAMS_KEY

# The recorded input a re-run replays (the driver's output).
REFERENCE_TOPIC = "speed_ref"
NS_PER_S = 1e9
# Relative slack of the log time span over the references' sim time (stamping jitter).
SPAN_TOLERANCE = 0.01


def recorded_duration(path: str, data: Mapping[str, Any], rate: float) -> float:
    """Sim time [s] the recorded ``speed_ref`` covers: its message count at the speed-loop
    ``rate`` [Hz] (the shortest when the bag holds several vehicles). Refuses a bag with
    fewer references than its log time spans (a sample bag, decimated or windowed): the
    driver replays one recorded reference per tick."""
    counts = [t["count"] for t in data["topics"]
              if t["name"].rsplit("/", 1)[-1] == REFERENCE_TOPIC]
    if not counts:
        raise ConfigError(f"--inputs-from {path!r}: the bag holds no {REFERENCE_TOPIC} "
                          "messages to replay")
    duration = min(counts) / rate
    span = data["duration_ns"] / NS_PER_S
    if span > duration * (1.0 + SPAN_TOLERANCE) + 1.0 / rate:
        raise ConfigError(f"--inputs-from {path!r}: {min(counts)} {REFERENCE_TOPIC} messages "
                          f"over {span:.3f} s of log time is not one per speed-loop tick "
                          f"({rate:g} Hz; a sample bag?): re-run a full recording")
    return duration


@overload
def inputs_from_bag(path: str, overrides: Mapping[str, Mapping[str, Any]] | None,
                    extra_files: Sequence[str], namespaces: None = None
                    ) -> tuple[Config, Scenario, float]: ...
@overload
def inputs_from_bag(path: str, overrides: Mapping[str, Mapping[str, Any]] | None,
                    extra_files: Sequence[str], namespaces: Sequence[str]
                    ) -> tuple[dict[str, Config], Scenario, float]: ...
def inputs_from_bag(path: str, overrides: Mapping[str, Mapping[str, Any]] | None,
                    extra_files: Sequence[str], namespaces: Sequence[str] | None = None
                    ) -> tuple[Config | dict[str, Config], Scenario, float]:
    """(config, scenario, recorded duration [s]) of a bag: the scenario file and the merged
    parameters stored in its metadata, then ``extra_files`` and ``overrides`` on top (e.g.
    other gains). With ``namespaces`` (the re-run's vehicles) ``config`` is {namespace:
    config}, each file section and override applied to the vehicles it names."""
    if not os.path.exists(path):
        raise ConfigError(f"--inputs-from {path!r}: does not exist")
    try:
        custom = bag.custom_data(path)
        data = bag.info(path)
    except Exception as exc:  # noqa: BLE001 - not a bag / unreadable
        raise ConfigError(f"--inputs-from {path!r}: not a readable bag ({exc})") from None
    text = custom.get(bag.SCENARIO_TEXT_KEY, "")
    params = custom.get(PARAMS_KEY, "")
    if not text or not params:
        raise ConfigError(f"--inputs-from {path!r}: the bag holds no scenario or parameters in "
                          "its metadata (record it with halfev-launch --record or halfev-sim)")
    scenario = Scenario(load_yaml(text), f"{path} (recorded scenario)", text)
    # load_config reads files: hand it the recorded parameters as one
    tmp = tempfile.NamedTemporaryFile("w", suffix=".yaml", prefix="halfev_params_", delete=False)  # noqa: SIM115 - closed by its owner
    try:
        tmp.write(_any_namespace(params))
        tmp.close()
        recorded = load_config(tmp.name)
        configs = load_configs(tmp.name, overrides, extra_files, namespaces or (ROOT,))
    finally:
        os.unlink(tmp.name)
    duration = recorded_duration(path, data, float(recorded["plant"]["speed_loop_rate"]))
    return (configs if namespaces else configs[ROOT]), scenario, duration


def _any_namespace(params):
    """The recorded params YAML (sections keyed by node name) with each node section keyed
    ``/**/<node>``, so that it applies to the re-run's vehicles in any namespace."""
    try:
        data = load_yaml(params)
    except yaml.YAMLError:
        return params   # load_config names the problem
    if not isinstance(data, dict):
        return params
    return yaml.safe_dump({(f"/**/{key}" if key in NODE_SPECS else key): value
                           for key, value in data.items()}, sort_keys=False)
