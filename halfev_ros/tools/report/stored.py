# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""What a bag stores besides its topics (custom_data): the scenario and the parameters.

The report finds its segments, ``wheel_radius``, ``vehicle_layout`` and the bench's
``viscous_friction`` there; what is missing becomes a warning and a default.
"""

from collections.abc import Collection, Mapping
from typing import TYPE_CHECKING, Any, TypeGuard

import yaml

from halfev_ros.config.yamlsafe import load_yaml
from halfev_ros.io import bag
from halfev_ros.tools.report.common import LAYOUTS, WHEELS_3W, ReportError

if TYPE_CHECKING:
    from halfev_ros.config.scenario import Scenario

Sections = list[Mapping[str, Any]]     # stored parameter mappings, first one wins

PARAMS_KEY = "halfev.params_yaml"   # written by halfev_ros.sim.bag
# plant_state labels a three_wheeler log has
WHEEL_LABELS = tuple([f"{q}_{w}" for w, _ in WHEELS_3W
                      for q in ("tire_force", "wheel_rpm", "wheel_speed")]
                     + ["normal_load_front", "normal_load_rear_left", "normal_load_rear_right"])


def _is_number(x: object) -> TypeGuard[float]:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def param_sections(custom: Mapping[str, str], node: str = "plant") -> Sections:
    """Parameter mappings stored in the bag (``node`` and ``/**`` sections): the params
    YAML first, then the scenario text."""
    out: Sections = []
    for key in (PARAMS_KEY, bag.SCENARIO_TEXT_KEY):
        try:
            data = load_yaml(custom.get(key, "") or "null")
        except yaml.YAMLError:
            continue
        if not isinstance(data, dict):
            continue
        for section in (node, "/**"):
            values = data.get(section) or {}
            values = values.get("ros__parameters", {}) if isinstance(values, dict) else {}
            if isinstance(values, dict):
                out.append(values)
    return out


def plant_param(sections: Sections, name: str) -> Any:
    """The first stored value of plant parameter ``name`` in ``sections``, or ``None``."""
    for values in sections:
        if values.get(name) is not None:
            return values[name]
    return None


def duty_limit(custom: Mapping[str, str], warnings: list[str]) -> float:
    """``current_pi.duty_limit`` stored in the bag, else its default (a warning)."""
    u = plant_param(param_sections(custom, "current_pi"), "duty_limit")
    if _is_number(u) and u > 0:
        return float(u)
    from halfev_ros.config.params import CURRENT_PI
    u = CURRENT_PI["duty_limit"].default
    warnings.append(f"the bag stores no current_pi.duty_limit; using the default {u:g} for "
                    "the duty saturation share")
    return u


def stored_scenario(custom: Mapping[str, str], path: str, warnings: list[str]
                    ) -> "Scenario | None":
    """The :class:`Scenario` stored in the bag, or ``None`` (a warning when unusable)."""
    text = custom.get(bag.SCENARIO_TEXT_KEY, "")
    if not text:
        return None
    from halfev_ros.config.params import ConfigError
    from halfev_ros.config.scenario import Scenario
    try:
        data = load_yaml(text)
        return Scenario(data, source=f"{path}: custom_data {bag.SCENARIO_TEXT_KEY}", text=text)
    except (yaml.YAMLError, ConfigError) as exc:
        warnings.append(f"stored scenario not usable ({exc}); the whole log is one segment")
        return None


def wheel_radius(sections: Sections, warnings: list[str]) -> float:
    """r_eff [m]: the first positive stored ``wheel_radius``, else the default (a warning)."""
    for values in sections:
        r = values.get("wheel_radius")
        if _is_number(r) and r > 0:
            return float(r)
    from halfev_ros.config.params import SHARED
    r = SHARED["wheel_radius"].default
    assert isinstance(r, float)          # the spec's default is a length in m
    warnings.append(f"the bag stores no wheel_radius; using the default {r} m for r*w")
    return float(r)


def vehicle_layout(labels: Collection[str], override: str | None, sections: Sections,
                   warnings: list[str]) -> str:
    """The vehicle layout: ``override``, else the stored ``vehicle_layout``, else guessed
    from the ``plant_state`` ``labels`` (per-wheel labels: three_wheeler; else half_ev)."""
    has_wheels = all(x in labels for x in WHEEL_LABELS)
    if override is not None:
        layout, where = override, "--layout"
    else:
        layout, where = plant_param(sections, "vehicle_layout"), "the stored plant.vehicle_layout"
        if layout is None:
            return "three_wheeler" if has_wheels else "half_ev"
    if layout not in LAYOUTS:
        if override is not None:
            raise ReportError(f"--layout {layout!r}: expected one of {', '.join(LAYOUTS)}")
        warnings.append(f"{where} {layout!r} is not one of {', '.join(LAYOUTS)}; "
                        "reporting as half_ev")
        return "three_wheeler" if has_wheels else "half_ev"
    if layout == "three_wheeler" and not has_wheels:
        missing = [x for x in WHEEL_LABELS if x not in labels]
        raise ReportError(f"{where} is three_wheeler but plant_state has no "
                          f"{', '.join(missing)} label(s); expected the per-wheel labels of "
                          "halfev_ros.model.plant.system.THREE_WHEELER_STATE")
    recorded = plant_param(sections, "vehicle_layout")
    # every vehicle log has the half_ev labels: its half_ev view is a reduction; any other
    # layout than the recorded one would report the wrong vehicle
    if override not in (None, "half_ev") and recorded in LAYOUTS and recorded != override:
        raise ReportError(f"--layout {override}: the bag was recorded with "
                          f"plant.vehicle_layout {recorded}; expected --layout "
                          f"{' or '.join(sorted({recorded, 'half_ev'}))}")
    return layout


def bench_friction(sections: Sections, scenario: "Scenario | None",
                   warnings: list[str]) -> float | None:
    """The motor bench's viscous friction B [N m s/rad], or ``None``; warns about what the
    bench figures lack (B, or the scenario with the load torques)."""
    b = plant_param(sections, "viscous_friction")
    friction = float(b) if _is_number(b) and b >= 0 else None
    if friction is None:
        warnings.append("the bag stores no viscous_friction (plant parameter B); "
                        "the expected steady torque T_load + B*w is left out")
    if scenario is None:
        warnings.append("the bag stores no scenario; the load torque is unknown "
                        "and left out of the torque figure and summary")
    return friction
