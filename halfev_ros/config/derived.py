# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Start values derived from a vehicle's parameters and the scenario.

The speed PI's ramp feedforward gain, both PI's initial integrals (the steady
start at the scenario's initial speed) and the plant's steady start (the speed
the loop regulates). One computation for the launcher
(:mod:`halfev_ros.graph.params`), the offline runner and each node started on
its own (:mod:`halfev_ros.nodes.base`), so a graph wired by hand with
``config/<vehicle>.yaml`` runs the controller ``halfev-launch`` runs. No ROS
imports here.
"""

from collections.abc import Iterable, Mapping
from typing import Any

from halfev_ros.config.params import (
    OVERLAP_PLANT_KEYS,
    SHARED,
    Spec,
    load_config,
    node_fqn,
    read_yaml,
    section_matches,
)
from halfev_ros.config.scenario import Scenario
from halfev_ros.contract import NodeSections

# The parameters each node derives when its start-up parameters do not give them
# (``feedforward_gain`` also when given as 0, its documented "derive it"): start values, and
# the wiring other nodes' sections decide (the overlap law's machine constants are the
# plant's; with traction control current_pi takes traction_ref and speed_pi integrates
# against it; the plant's start waits for the readers these add).
DERIVED = {
    "plant": ("steady_start", "commutation_overlap", "traction"),
    "speed_pi": ("feedforward_gain", "initial_integral", "limiter_topic"),
    "current_pi": ("initial_integral", "reference_topic"),
    "commutation": OVERLAP_PLANT_KEYS,
    "traction": ("tire_model",),
}
# The node parameters a node derives them from, beyond its own section.
DERIVE_FROM = {
    "scenario": Spec(str, "paper_2022", "", "Scenario name in config/scenarios or a YAML path "
                     "whose start the derived start values are for", read_only=True),
    "vehicle": Spec(str, "", "", "Vehicle name in config/ or a params file whose sections give "
                    "the derived start values (the plant's data, speed_pi.feedback); empty: "
                    "the node's last --params-file with a plant section, else the "
                    "scenario's vehicle", read_only=True),
}


def derived_values(config: NodeSections,
                   scenario: Scenario) -> dict[str, dict[str, Any]]:
    """{node: {parameter: value}} of the :data:`DERIVED` parameters for ``config`` (validated
    node sections, ``config[node]``) and ``scenario``."""
    # the model loads numba: imported by the nodes that derive values only (not the
    # recorder's or the driver's process)
    from halfev_ros.model.control.speed import feedforward_gain
    from halfev_ros.model.plant.system import initial_conditions
    speed_pi, plant = config["speed_pi"], config["plant"]
    feedback = speed_pi["feedback"]
    traction = bool(config["traction"]["enabled"])
    _, i0, u0 = initial_conditions(plant, scenario, feedback)
    return {
        "plant": {"steady_start": feedback,
                  "commutation_overlap": bool(config["commutation"]["overlap"]),
                  "traction": traction},
        "speed_pi": {"initial_integral": float(i0),
                     "feedforward_gain": float(feedforward_gain(speed_pi, plant)),
                     "limiter_topic": "traction_ref" if traction else ""},
        "current_pi": {"initial_integral": float(u0),
                       "reference_topic": "traction_ref" if traction else "current_ref"},
        "commutation": {key: plant[key] for key in OVERLAP_PLANT_KEYS},
        "traction": {"tire_model": plant["tire_model"]},
    }


def node_derived_values(node: str, values: Mapping[str, Any], namespace: str = "/",
                        params_files: Iterable[str] = ()) -> dict[str, Any]:
    """The :data:`DERIVED` parameters of ``node`` started on its own with ``values`` (its
    start-up parameters over the schema's defaults) in ``namespace``: the other nodes'
    sections (the plant's data, speed_pi's feedback, commutation.overlap,
    traction.enabled) come from the vehicle (``vehicle``, else the last of the node's
    ``params_files`` with a plant section for ``namespace``, else the scenario's vehicle)
    with the node's later params files over it, the node's own values over its section."""
    scenario = Scenario.load(values["scenario"])
    files = list(params_files)
    base = values["vehicle"] or _vehicle_file(files, namespace)
    # the params files after the vehicle's apply over it, as rcl applies them in order
    later = files[files.index(base) + 1:] if base in files else []
    config = load_config(base or scenario.vehicle, extra_files=later, namespace=namespace,
                         check_sections=False)
    sections = {name: dict(vals) for name, vals in config.nodes.items()}
    sections[node].update({k: v for k, v in values.items() if k in sections[node]})
    for vals in sections.values():   # one vehicle: the loop rates and radius are shared
        vals.update({k: v for k, v in values.items() if k in SHARED})
    return derived_values(sections, scenario)[node]


def _vehicle_file(params_files: Iterable[str], namespace: str) -> str | None:
    """The last of ``params_files`` that has a plant section for ``namespace``, or None."""
    plant = node_fqn(namespace, "plant")
    for path in reversed(list(params_files)):
        data = read_yaml(path)
        if isinstance(data, dict) and any(section_matches(key, plant) for key in data):
            return path
    return None
