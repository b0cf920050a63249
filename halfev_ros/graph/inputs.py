"""The inputs of a recorded drive: re-run a bag with its own scenario and parameters."""

import os
import tempfile

import yaml

from halfev_ros.config.params import ConfigError, load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.io import bag
from halfev_ros.sim.bag import PARAMS_KEY


def inputs_from_bag(path, overrides, extra_files):
    """(config, scenario) recorded in a bag: the scenario file and the merged parameters
    stored in its metadata, then ``extra_files`` and ``overrides`` on top (e.g. other gains)."""
    try:
        custom = bag.custom_data(path)
    except Exception as exc:  # noqa: BLE001 - not a bag / unreadable
        raise ConfigError(f"--inputs-from {path!r}: not a readable bag ({exc})") from None
    text = custom.get(bag.SCENARIO_TEXT_KEY, "")
    params = custom.get(PARAMS_KEY, "")
    if not text or not params:
        raise ConfigError(f"--inputs-from {path!r}: the bag holds no scenario or parameters in "
                          "its metadata (record it with halfev-launch --record or halfev-sim)")
    scenario = Scenario(yaml.safe_load(text), f"{path} (recorded scenario)", text)
    # load_config reads files: hand it the recorded parameters as one
    tmp = tempfile.NamedTemporaryFile("w", suffix=".yaml", prefix="halfev_params_", delete=False)
    try:
        tmp.write(params)
        tmp.close()
        config = load_config(tmp.name, overrides, extra_files)
    finally:
        os.unlink(tmp.name)
    return config, scenario
