# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The parameters of a graph run: one vehicle's node sections and the recorder's.

Shared by ``halfev-launch``, ``halfev-bench`` and ``halfev-soak``: the
in-process graph passes them as parameter overrides, node processes read them
from a params file (:func:`write_params_file`).
"""

import os
from collections.abc import Iterable, Mapping
from typing import Any

import yaml

from halfev_ros import contract
from halfev_ros.config.derived import derived_values
from halfev_ros.config.params import Config, node_fqn
from halfev_ros.config.scenario import Scenario
from halfev_ros.io.bag import PARAMETER_EVENTS
from halfev_ros.sim.bag import PARAMS_KEY, SOURCE_KEY

# ROS's own parameter: the node clock follows /clock (sim time) instead of the system clock.
USE_SIM_TIME = "use_sim_time"

# The nodes of one vehicle, in start order of the in-process graph.
GRAPH_NODES = ("plant", "driver", "speed_pi", "current_pi", "commutation")
# Between speed_pi and current_pi when the traction section says ``enabled``.
TRACTION_NODE = "traction"


def graph_nodes(params: Mapping[str, Mapping[str, Any]]) -> tuple[str, ...]:
    """The nodes of one vehicle's ``node_parameters`` that the graph starts, in start order
    (traction when on; not the roles the plant's ``external_roles`` names)."""
    external = set(params.get("plant", {}).get("external_roles", ()))
    nodes = GRAPH_NODES if TRACTION_NODE not in params else (
        GRAPH_NODES[:3] + (TRACTION_NODE,) + GRAPH_NODES[3:])
    return tuple(n for n in nodes if n not in external)
# What a graph's bag names as its source.
SOURCE = "halfev-launch"


def _scenario_reference(scenario):
    """How a node finds the scenario again: its file's absolute path, else its name."""
    if os.path.isfile(scenario.source):
        return os.path.abspath(scenario.source)
    return scenario.name


def node_parameters(config: Config, scenario: Scenario, mode: str = "lockstep",
                    duration: float = 0.0, *, rate: float = 1.0, record: bool = False,
                    publish_clock: bool = True, start_delay: float = 0.0,
                    command_timeout: float = 10.0, reference_bag: str = "",
                    reference_topic: str = "", managed: bool = True,
                    external: Iterable[str] = ()) -> dict[str, dict[str, Any]]:
    """{node: {param: value}} for one vehicle of the graph.

    ``duration`` [s] of sim time (0: the scenario's), ``rate`` sim seconds per
    wall second in paced mode, ``start_delay`` and ``command_timeout`` [s].
    ``record``: a recorder subscribes too (each publisher waits for one more
    subscriber). ``reference_bag``: the driver replays that bag's recorded
    ``speed_ref`` (``reference_topic``, default the namespace's own) instead
    of the scenario's. ``managed``: a launcher brings the nodes up through their lifecycle
    (the plant waits for no controller); False: nodes started by hand, each with
    ``autostart`` and the plant waiting until the controllers are active. ``external``:
    the roles (:data:`halfev_ros.contract.ROLES`) played by nodes of the user's; their
    sections stay in the result (the parameters such a node is started with) and
    :func:`graph_nodes` leaves them out of the graph.

    Every node but the plant that publishes ``/clock`` runs with ``use_sim_time``: its
    node clock (parameter-event stamps, ``get_clock()``) is the sim time. Nothing of the
    run hangs on that clock (timeouts, watchdogs and polls use the steady clock), so
    lockstep stays deterministic.
    """
    scen_path = _scenario_reference(scenario)
    extra = 1 if record else 0
    traction = config[TRACTION_NODE]["enabled"]
    nodes = GRAPH_NODES + ((TRACTION_NODE,) if traction else ())
    out = {node: dict(config[node]) for node in nodes}
    out["plant"].update(mode=mode, scenario=scen_path, duration=float(duration or 0.0),
                        rate=float(rate), extra_subscribers=extra,
                        publish_clock=bool(publish_clock), start_delay=float(start_delay),
                        command_timeout=float(command_timeout))
    out["driver"].update(scenario=scen_path, reference_bag=reference_bag,
                         reference_topic=reference_topic, extra_subscribers=extra)
    # what a node started alone would derive itself (start values; the overlap law's
    # machine constants; traction's wiring), given explicitly
    for node, values in derived_values(config, scenario).items():
        if node in out:
            out[node].update(values)
    for node in out:
        out[node].update(scenario=scen_path)
    out["plant"].update(external_roles=list(external))
    if managed:    # the launcher activates the controllers before the plant itself
        out["plant"].update(wait_for_ready=[])
    else:          # by hand: each node brings itself up, the plant waits for the others
        out["plant"].update(wait_for_ready=[n for n in nodes if n != "plant"
                                            and n not in external])
        for node in nodes:
            out[node].update(autostart=True)
    for node in nodes[1:]:
        # paced: every node knows the pace, so a tick input's validity is in wall time
        out[node].update(mode=mode, rate=float(rate), extra_subscribers=extra)
        # its activation counts the readers the user's roles need (contract.readers)
        out[node].update(external_roles=list(external))
    for node in nodes:
        out[node][USE_SIM_TIME] = not (node == "plant" and publish_clock)
    return out


def recorder_parameters(config: Config, scenario: Scenario, output: str,
                        compression: str = "zstd", mode: str = "lockstep",
                        rate: float = 1.0, *, source: str = SOURCE) -> dict[str, Any]:
    """The recorder's parameters: bag ``output`` directory, loop rates [Hz] and the
    metadata that lets a later run start from the bag (``graph.inputs``). A paced run
    (``mode``, ``rate`` sim seconds per wall second) is stamped by arrival; ``source``:
    what started the graph (the bag's ``halfev.source``)."""
    plant = config["plant"]
    params_yaml = yaml.safe_dump(config.params_file_dict(), sort_keys=False)
    out = {
        "output": output,
        "compression": compression,
        "current_loop_rate": float(plant["current_loop_rate"]),
        "speed_loop_rate": float(plant["speed_loop_rate"]),
        "scenario_name": scenario.name,
        "scenario_text": scenario.text,
        "custom_data": [f"{PARAMS_KEY}={params_yaml}", f"{SOURCE_KEY}={source}"],
        "log_time": "arrival" if mode == "paced" else "count",
        "rate": float(rate),
        USE_SIM_TIME: True,   # parameter events and the node clock in sim time
    }
    if config[TRACTION_NODE]["enabled"]:
        # the traction node's topic is optional, outside the recorder's default list (its
        # publisher only appears once the node is configured, after the recorder subscribed)
        out["topics"] = [t.name for t in contract.TOPICS + contract.OPTIONAL_TOPICS
                         + contract.EVENT_TOPICS] + [PARAMETER_EVENTS]
    return out


def without_clock(record_params: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of recorder parameters whose topic list leaves ``/clock`` out (a vehicle whose
    process does not publish it: the first vehicle's bag holds that clock)."""
    topics = list(record_params.get("topics") or (
        [t.name for t in contract.TOPICS + contract.EVENT_TOPICS] + [PARAMETER_EVENTS]))
    return {**record_params, "topics": [t for t in topics if t != "/clock"]}


def write_params_file(path: str, ns: str, params: Mapping[str, Mapping[str, Any]]) -> None:
    """Params file (``--params-file``) with the node sections of one vehicle under ``ns``."""
    data = {node_fqn(ns, node): {"ros__parameters": vals} for node, vals in params.items()}
    with open(path, "w", encoding="utf-8") as fh:
        yaml.safe_dump(data, fh, sort_keys=False)
