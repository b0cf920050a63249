# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Parameter schema, defaults and validation, shared by the offline runner and the nodes.

Vehicle files live in ``config/<vehicle>.yaml`` in the ROS 2 params-file shape::

    /**:                      # read by every node
      ros__parameters: {current_loop_rate: 10000.0, ...}
    /**/plant:                # the plant, in any namespace
      ros__parameters: {mass: 600.0, ...}

so the same file feeds ``--ros-args --params-file``. :func:`load_config`
(:func:`load_configs` for the vehicles of a graph) applies each section to the
nodes rcl applies it to (:func:`section_matches`), fills defaults, checks
types, units and ranges and raises :class:`ConfigError` naming the file and
key on any problem. No ROS imports here.
"""

import contextlib
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import yaml

from halfev_ros.config.yamlsafe import YAMLLimitError, load_yaml
from halfev_ros.errors import UserError
from halfev_ros.resources import config_dir, known_names


class ConfigError(UserError, ValueError):
    """A user error in a parameter or scenario file: the message names file, key and
    expectation."""


@dataclass(frozen=True)
class Spec:
    """One parameter: type, default, unit, bounds and a description for the ROS descriptor."""
    type: type
    default: object
    unit: str = ""
    description: str = ""
    min: float | None = None    # inclusive lower bound
    max: float | None = None    # inclusive upper bound
    positive: bool = False      # strictly > 0
    choices: tuple = ()
    read_only: bool = False     # structural: cannot change at run time


def _f(default: float, unit: str, description: str, **kw: Any) -> Spec:
    return Spec(float, default, unit, description, **kw)


SHARED = {
    "current_loop_rate": _f(10000.0, "Hz", "Current loop (and PWM sampling) rate", positive=True,
                            max=1e6, read_only=True),
    "speed_loop_rate": _f(1000.0, "Hz", "Speed loop rate; must divide the current loop rate",
                          positive=True, max=1e5, read_only=True),
    "wheel_radius": _f(0.28, "m", "Effective rolling radius r_eff of the driven wheel",
                       positive=True, max=5.0, read_only=True),
}

PLANT = {
    "vehicle_layout": Spec(str, "half_ev", "", "Mechanical layout of the plant",
                           choices=("half_ev", "motor_bench", "three_wheeler"), read_only=True),
    "mass": _f(600.0, "kg", "Vehicle mass Mv", positive=True, read_only=True),
    "cog_to_front": _f(1.0, "m", "CoG to front axle lf", positive=True, read_only=True),
    "cog_to_rear": _f(1.2, "m", "CoG to rear axle lr", positive=True, read_only=True),
    "cog_height": _f(0.55, "m", "CoG height h", min=0.0, read_only=True),
    "drag_coefficient": _f(0.35, "", "Aerodynamic drag coefficient Cx", min=0.0, read_only=True),
    "lift_coefficient": _f(0.10, "", "Aerodynamic lift coefficient Cz", read_only=True),
    "frontal_area": _f(1.8, "m^2", "Frontal area S", min=0.0, read_only=True),
    "air_density": _f(1.225, "kg/m^3", "Air density rho", min=0.0, read_only=True),
    "rolling_resistance": _f(0.012, "", "Rolling resistance coefficient mu_rr", min=0.0, max=1.0,
                             read_only=True),
    "gravity": _f(9.81, "m/s^2", "Gravitational acceleration g", positive=True, read_only=True),
    "wheel_inertia": _f(1.5, "kg m^2", "Wheel + rotor inertia J", positive=True, read_only=True),
    "phase_resistance": _f(0.1, "ohm", "Phase resistance Rs", positive=True, read_only=True),
    "phase_inductance": _f(0.3e-3, "H", "Phase inductance Lc = L - M", positive=True,
                           read_only=True),
    "emf_constant": _f(1.3, "V s/rad", "Back-EMF constant Ke per phase", positive=True,
                       read_only=True),
    "torque_constant": _f(0.0, "N m/A", "Torque constant Kt per phase; 0 means Kt = Ke", min=0.0,
                          read_only=True),
    "pole_pairs": Spec(int, 12, "", "Pole pairs p", min=1, max=200, read_only=True),
    "viscous_friction": _f(0.01, "N m s/rad", "Viscous friction B", min=0.0, read_only=True),
    "dc_voltage": _f(300.0, "V", "DC bus voltage Vdc", positive=True, max=2000.0,
                     read_only=True),
    "hall_offset": _f(0.0, "rad", "Hall sensor offset, electrical", min=-math.pi, max=math.pi,
                      read_only=True),
    "inverter_mode": Spec(str, "averaged", "",
                          "Inverter fidelity: averaged leg voltages or switching PWM",
                          choices=("averaged", "switching"), read_only=True),
    "pwm_frequency": _f(10000.0, "Hz", "PWM carrier frequency (switching inverter)", positive=True,
                        max=1e6, read_only=True),
    "tire_model": Spec(str, "pacejka89", "", "Magic Formula form", choices=("pacejka89", "bcde"),
                       read_only=True),
    "slip_velocity_eps": _f(0.5, "m/s", "Slip-ratio denominator floor near standstill",
                            positive=True, read_only=True),
    "rolling_velocity_eps": _f(0.05, "m/s",
                               "Speed over which rolling resistance builds up from rest",
                               positive=True, read_only=True),
    "integration_step": _f(25e-6, "s", "Largest plant integration step (RK4)", positive=True,
                           max=1e-3, read_only=True),
    "integration_scheme": Spec(str, "rk4_midpoint_forces", "",
                               "rk4: every RK4 stage evaluates all forces; rk4_step_forces: tire, "
                               "load-transfer, aero and rolling forces once per step, held over "
                               "its stages; rk4_midpoint_forces: once per step at the midpoint, "
                               "held over its stages (second order)",
                               choices=("rk4", "rk4_step_forces", "rk4_midpoint_forces"),
                               read_only=True),
    "load_torque": _f(0.0, "N m", "Load torque of the motor_bench layout (scenario may override)",
                      read_only=True),
    # ---- three_wheeler drivetrain: motor -> reduction gear -> open differential -> rear wheels.
    # Unused by the other layouts; there wheel_inertia is the wheel + rotor inertia, in
    # three_wheeler it is the inertia of EACH wheel and the motor's own inertia is separate.
    "gear_ratio": _f(1.0, "", "Motor speed / differential-carrier speed (three_wheeler)",
                     positive=True, max=100.0, read_only=True),
    "motor_inertia": _f(0.0, "kg m^2", "Rotor inertia on the motor shaft (three_wheeler)",
                        min=0.0, read_only=True),
    "driveshaft_inertia": _f(0.0, "kg m^2", "Drive shaft + differential carrier inertia, at "
                             "carrier speed (three_wheeler)", min=0.0, read_only=True),
    # ---- end of three_wheeler block
}

# ---- robustness: divergence bounds of the plant state (checked at every speed-loop tick by the
# plant node and the offline runner; beyond them the run stops with a diagnostic instead of
# publishing a diverged state). Defaults: 50x the default 120 A current limit, and a speed no
# road vehicle reaches.
PLANT.update({
    "divergence_current": _f(6000.0, "A",
                             "Phase current beyond which the plant state counts as diverged",
                             positive=True, read_only=True),
    "divergence_speed": _f(150.0, "m/s", "Vehicle or wheel circumferential speed beyond which "
                           "the plant state counts as diverged", positive=True, read_only=True),
})
# ---- end of robustness block


# ---- physical ranges of gains and timeouts: a value outside them cannot be a tuning (the
# loop saturates on the smallest error, or the integrator overflows) and is refused at start
# and at run time. The upper gain bounds are about 100x the half_ev defaults.
SPEED_KP_MAX = 1e4           # A s/rad: 120 A for a 0.012 rad/s (0.01 km/h) speed error
SPEED_KI_MAX = 1e5           # A/rad
CURRENT_KP_MAX = 10.0        # 1/A: full duty for a 0.1 A current error
CURRENT_KI_MAX = 1e5         # 1/(A s)
BACK_CALCULATION_MAX = 1e6   # 1/s: 100 corrections per current-loop tick at 10 kHz
CURRENT_LIMIT_MAX = 5000.0   # A, below the default divergence_current of 6000 A
TIMEOUT_MIN = 1e-3           # s: one speed-loop tick at 1 kHz; a shorter wait can only fail
TIMEOUT_MAX = 86400.0        # s: one day


def timeout_spec(default: float, description: str, **kw: Any) -> Spec:
    """A wall-time timeout [s] within ``TIMEOUT_MIN`` .. ``TIMEOUT_MAX``."""
    return Spec(float, default, "s", description, min=TIMEOUT_MIN, max=TIMEOUT_MAX,
                positive=True, **kw)


def _pi_common(integral_unit, integral_max):
    return {
        "anti_windup": Spec(str, "clamping", "", "Anti-windup scheme",
                            choices=("clamping", "back_calculation")),
        "back_calculation_gain": _f(0.0, "1/s", "Back-calculation gain Kb; 0 means Ki/Kp",
                                    min=0.0, max=BACK_CALCULATION_MAX),
        "initial_integral": _f(0.0, integral_unit, "Integrator value at start (steady-state "
                               "start; a node started without it derives it from the "
                               "scenario and the vehicle)", min=-integral_max,
                               max=integral_max),
    }


SPEED_PI = {
    "kp": _f(60.0, "A s/rad", "Speed PI proportional gain", min=0.0, max=SPEED_KP_MAX),
    "ki": _f(400.0, "A/rad", "Speed PI integral gain", min=0.0, max=SPEED_KI_MAX),
    "current_limit": _f(120.0, "A", "Pair-current reference limit", positive=True,
                        max=CURRENT_LIMIT_MAX),
    "feedback": Spec(str, "wheel", "", "Measured speed: the driven wheel's (wheel_speed) or the "
                     "vehicle's (vehicle_speed, the free rear wheel)",
                     choices=("wheel", "vehicle"), read_only=True),
    "feedforward": Spec(str, "ramp", "", "Reference feedforward: none (plain PI) or ramp (the "
                        "ramp's inertial torque)", choices=("none", "ramp")),
    "feedforward_gain": _f(0.0, "A s^2/m", "Ramp feedforward: pair current per m/s^2 of "
                           "reference slope; 0: derived from the plant parameters (the "
                           "offline runner, halfev-launch and a node started alone)",
                           min=0.0, max=CURRENT_LIMIT_MAX),
    "feedforward_lag": _f(0.08, "s", "Time constant of the first-order lag on the reference "
                          "slope (the tire's slip build-up, V*m/C_x); 0: none", min=0.0,
                          max=10.0),
    "limiter_topic": Spec(str, "", "", "Topic of the current a downstream limiter let through "
                          "(traction_ref with traction control; halfev-launch sets it): the "
                          "integrator integrates against it, not against current_ref; empty: "
                          "no limiter", choices=("", "traction_ref"), read_only=True),
    **_pi_common("A", CURRENT_LIMIT_MAX),
}

CURRENT_PI = {
    "kp": _f(0.01, "1/A", "Current PI proportional gain", min=0.0, max=CURRENT_KP_MAX),
    "ki": _f(8.0, "1/(A s)", "Current PI integral gain", min=0.0, max=CURRENT_KI_MAX),
    "duty_limit": _f(1.0, "", "Limit of |u|", positive=True, max=1.0),
    "measurement": Spec(str, "incoming", "", "Measured current: incoming (the phase that "
                        "starts conducting), pair ((i_high - i_low)/2) or torque (Te/(2*Kt) "
                        "through commutation)", choices=("incoming", "pair", "torque"),
                        read_only=True),
    "reference_topic": Spec(str, "current_ref", "", "Topic of the current reference: "
                            "current_ref (speed_pi) or traction_ref (traction control)",
                            choices=("current_ref", "traction_ref"), read_only=True),
    **_pi_common("", 10.0),   # duty; the limit clamps the output, not the start value
}
# ---- end of ranges block

TRACTION = {
    "enabled": Spec(bool, False, "", "Traction control between speed_pi and current_pi (the "
                    "traction node); false: current_pi takes speed_pi's reference",
                    read_only=True),
    "target_slip": _f(0.0, "1", "Fixed target |slip| ratio; 0: target_share of the road's "
                      "peak slip, estimated from plant_state's measured slip, tire force and "
                      "front load (docs/model.md sec. 5)", min=0.0, max=0.5),
    "target_share": _f(0.8, "1", "Estimated target (target_slip 0): share of the road's peak "
                       "slip", positive=True, max=1.0),
    "tire_model": replace(PLANT["tire_model"], description="Magic Formula form of the "
                          "estimated target's tire curve (halfev-launch passes the plant's)"),
    "kp": _f(1000.0, "A", "Slip PI proportional gain (current per unit slip)", min=0.0,
             max=1e6),
    "ki": _f(20000.0, "A/s", "Slip PI integral gain", min=0.0, max=1e8),
    "current_limit": _f(120.0, "A", "Largest current the limiter passes", positive=True,
                        max=CURRENT_LIMIT_MAX),
    "slip_speed_min": _f(0.5, "m/s", "Speed floor of the slip's denominator (standstill)",
                         positive=True, max=10.0),
}

# The plant parameters the overlap law needs (the machine's constants as a drive knows them);
# the commutation node declares them under the same names, halfev-launch passes the plant's
# values and the offline runner reads them from the plant section.
OVERLAP_PLANT_KEYS = ("emf_constant", "phase_resistance", "phase_inductance", "pole_pairs",
                      "dc_voltage")
COMMUTATION = {
    "overlap": Spec(bool, False, "", "Overlapping commutation: PWM of the outgoing leg while "
                    "its current lasts, against the commutation torque dip (Vdc < 4E); the "
                    "node then reads phase_currents too (docs/model.md sec. 5)",
                    read_only=True),
    **{key: replace(PLANT[key], description=PLANT[key].description + " (the overlap law's; "
                    "halfev-launch passes the plant's)") for key in OVERLAP_PLANT_KEYS},
}
DRIVER: dict[str, Spec] = {}

NODE_SPECS = {
    "plant": PLANT,
    "speed_pi": SPEED_PI,
    "current_pi": CURRENT_PI,
    "traction": TRACTION,
    "commutation": COMMUTATION,
    "driver": DRIVER,
}
# Parameters ROS itself handles; accepted in files and passed through untouched.
ROS_OWN = {"use_sim_time", "qos_overrides", "start_type_description_service"}


def resolve_config_file(name_or_path: str, kind: str = "vehicle") -> str:
    """Path of a vehicle (config/<name>.yaml) or scenario (config/scenarios/<name>.yaml)."""
    if os.path.sep in name_or_path or name_or_path.endswith((".yaml", ".yml")):
        if not os.path.isfile(name_or_path):
            raise ConfigError(f"{kind} file {name_or_path!r}: no such file")
        return name_or_path
    folder = config_dir() if kind == "vehicle" else config_dir("scenarios")
    path = os.path.join(folder, name_or_path + ".yaml")
    if not os.path.isfile(path):
        known = known_names(folder, ".yaml")
        raise ConfigError(f"{kind} {name_or_path!r}: unknown, expected one of {known} or a path "
                          "to a YAML file")
    return path


def read_yaml(path: str) -> Any:
    try:
        with open(path, encoding="utf-8") as fh:
            data = load_yaml(fh)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read file ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a UTF-8 text file (expected YAML)") from None
    except YAMLLimitError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: malformed YAML ({exc})".replace("\n", " ")) from None
    return data


def check_value(key: str, spec: Spec, value: Any, where: str) -> Any:
    """Validate one value against its spec; returns it converted (int -> float where needed)."""
    t = spec.type
    if t is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: {key} must be a number [{spec.unit}], got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where}: {key} must be finite, got {value!r}")
    elif t is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: {key} must be an integer, got {value!r}")
    elif t is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: {key} must be a string, got {value!r}")
    elif t is bool and not isinstance(value, bool):
        raise ConfigError(f"{where}: {key} must be true or false, got {value!r}")
    if spec.choices and value not in spec.choices:
        raise ConfigError(f"{where}: {key} must be one of {list(spec.choices)}, got {value!r}")
    unit = f" {spec.unit}" if spec.unit else ""
    if spec.positive and not value > 0:
        raise ConfigError(f"{where}: {key} must be > 0{unit}, got {value!r}")
    if spec.min is not None and value < spec.min:
        raise ConfigError(f"{where}: {key} must be >= {spec.min}{unit}, got {value!r}")
    if spec.max is not None and value > spec.max:
        raise ConfigError(f"{where}: {key} must be <= {spec.max}{unit}, got {value!r}")
    return value


def _section(data: Mapping[str, Any], node: str, path: str) -> dict[str, Any]:
    sec = data.get(node)
    if sec is None:
        return {}
    if not isinstance(sec, dict) or not isinstance(sec.get("ros__parameters", {}), dict):
        raise ConfigError(f"{path}: section {node!r} must be a mapping with 'ros__parameters'")
    return sec.get("ros__parameters") or {}


@dataclass
class Config:
    """Validated parameters of every node, plus where they came from."""
    source: str
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __getitem__(self, node: str) -> dict[str, Any]:
        return self.nodes[node]

    @property
    def vehicle_layout(self) -> str:
        return self.nodes["plant"]["vehicle_layout"]

    def params_file_dict(self) -> dict[str, dict[str, dict[str, Any]]]:
        """The merged parameters in params-file shape (for --params-file of child processes)."""
        return {node: {"ros__parameters": dict(vals)} for node, vals in self.nodes.items()}


def node_schema(node: str) -> dict[str, Spec]:
    """Full schema (shared + node-specific) of ``node``."""
    return {**SHARED, **NODE_SPECS[node]}


ROOT = "/"


def node_fqn(ns: str, node: str) -> str:
    """Fully qualified name of ``node`` in namespace ``ns`` ("" or "/" for the root)."""
    return f"{ns.rstrip('/')}/{node}" if ns not in ("", ROOT) else f"/{node}"


def _match_tokens(pattern: list[str], name: list[str]) -> bool:
    if not pattern:
        return not name
    if pattern[0] == "**":
        return any(_match_tokens(pattern[1:], name[i:]) for i in range(len(name) + 1))
    return bool(name) and pattern[0] in ("*", name[0]) and _match_tokens(pattern[1:], name[1:])


def section_matches(key: object, fqn: str) -> bool:
    """True when the params-file section ``key`` applies to the node ``fqn``, as rcl reads
    it: a name without a leading ``/`` is absolute from the root (``plant`` is ``/plant``
    only), ``*`` stands for one name, ``**`` for any number (``/**`` every node,
    ``/**/plant`` a plant in any namespace, ``/*/plant`` one namespace deep)."""
    pattern = str(key).strip("/").split("/")
    return _match_tokens(pattern, fqn.strip("/").split("/"))


def _sections(data: Any, path: str) -> list[tuple[str, dict[str, Any]]]:
    """[(section key, {param: value})] of a params file, in file order."""
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of node sections (params-file shape)")
    return [(key, _section(data, key, path)) for key in data]


def _check_sections(sections: list[tuple[str, dict[str, Any]]], path: str,
                    namespaces: Sequence[str]) -> None:
    """Refuse a section that applies to no node of the run's vehicles (``namespaces``)."""
    fqns = [node_fqn(ns, node) for ns in namespaces for node in NODE_SPECS]
    for key, _ in sections:
        if not any(section_matches(key, fqn) for fqn in fqns):
            where = ", ".join(namespaces)
            raise ConfigError(f"{path}: section {key!r} names no node of this run (nodes "
                              f"{sorted(NODE_SPECS)} in namespace {where}); key it "
                              f"'/**/<node>' to apply in any namespace")


def _merge_sections(data: Any, path: str, ns: str = ROOT,
                    namespaces: Sequence[str] | None = None) -> dict[str, Any]:
    """{node: {key: value}} of the vehicle in namespace ``ns``: every section that applies
    to the node (:func:`section_matches`), in file order, a later one over an earlier one
    (rcl's order: ``/**`` first, then ``/**/plant``, gives the plant's own values).
    ``namespaces``: the run's vehicles, whose nodes every section must name (None: no check).

    The keys of sections that apply to several nodes are remembered in ``WILDCARD_KEYS``
    of the result so that only they may name another node's parameter.
    """
    sections = _sections(data, path)
    if namespaces is not None:
        _check_sections(sections, path, namespaces)
    merged: dict[str, Any] = {node: {} for node in NODE_SPECS}
    wildcard: set[str] = set()
    for key, vals in sections:
        hits = [node for node in NODE_SPECS if section_matches(key, node_fqn(ns, node))]
        for node in hits:
            merged[node].update(vals)
        if len(hits) > 1:
            wildcard.update(vals)
    merged[WILDCARD_KEYS] = wildcard
    return merged


WILDCARD_KEYS = "__wildcard_keys__"


def validate_nodes(raw: Mapping[str, Any], path: str,
                   strict: bool = True) -> dict[str, dict[str, Any]]:
    """Validate ``raw`` {node: {key: value}} against the schema; fill defaults; cross-checks.
    ``strict``: refuse a parameter the node does not declare (else it is left out)."""
    nodes: dict[str, dict[str, Any]] = {}
    wildcard = raw.get(WILDCARD_KEYS, set())
    for node, vals in raw.items():
        if node == WILDCARD_KEYS:
            continue
        schema = node_schema(node)
        out: dict[str, Any] = {k: s.default for k, s in schema.items()}
        for key, value in vals.items():
            if key in ROS_OWN:
                continue
            if key not in schema:
                if not strict or (key in wildcard
                                  and any(key in NODE_SPECS[n] for n in NODE_SPECS)):
                    continue  # a wildcard key meant for another node
                raise ConfigError(f"{path}: {node}.{key}: unknown parameter, expected one of "
                                  f"{sorted(schema)}")
            out[key] = check_value(key, schema[key], value, f"{path}: {node}")
        nodes[node] = out
    check_rates(nodes["plant"], path)
    plant = nodes["plant"]
    if plant["slip_velocity_eps"] > 5.0:
        raise ConfigError(f"{path}: plant.slip_velocity_eps must be <= 5 m/s, "
                          f"got {plant['slip_velocity_eps']}")
    return nodes


def check_rates(vals: Mapping[str, Any], where: str) -> None:
    """Loop-rate consistency: integer-ns current period, speed rate dividing the current rate."""
    fc = vals["current_loop_rate"]
    fs = vals["speed_loop_rate"]
    ratio = fc / fs
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ConfigError(f"{where}: current_loop_rate ({fc} Hz) must be an integer multiple of "
                          f"speed_loop_rate ({fs} Hz)")
    period_ns = 1e9 / fc
    if abs(period_ns - round(period_ns)) > 1e-6:
        raise ConfigError(f"{where}: current_loop_rate ({fc} Hz) must give a whole number of "
                          f"nanoseconds per tick (1e9/rate), got {period_ns} ns")
    step = vals.get("integration_step")
    if step is not None and step > 1.0 / fc * (1 + 1e-12):
        raise ConfigError(f"{where}: integration_step ({step} s) must not exceed the current loop "
                          f"period (1/current_loop_rate = {1.0 / fc} s)")


def load_config(vehicle: str = "half_ev", overrides: Mapping[str, Mapping[str, Any]] | None = None,
                extra_files: Iterable[str] = (), namespace: str = ROOT,
                check_sections: bool = True) -> Config:
    """Load and validate a vehicle file, then optional params files and ``overrides``, for the
    vehicle in ``namespace`` (the offline runner's is the root).

    :param vehicle: a name in config/ or a path
    :param overrides: {node: {key: value}} applied last (e.g. from the command line); a key
        ``/ns/node`` (:func:`parse_set`) applies to the vehicle in ``/ns`` only
    :param extra_files: further params files (``--params FILE``) merged in order
    :param check_sections: refuse a section or override that names no node of the vehicle
        and a parameter no node of the schema declares (False: a node's own file, which may
        hold a launch's node parameters, e.g. ``scenario``)
    """
    return load_configs(vehicle, overrides, extra_files, (namespace,), check_sections)[
        namespace]


def load_configs(vehicle: str = "half_ev",
                 overrides: Mapping[str, Mapping[str, Any]] | None = None,
                 extra_files: Iterable[str] = (), namespaces: Iterable[str] = (ROOT,),
                 check_sections: bool = True) -> dict[str, Config]:
    """{namespace: Config} of the vehicles of one run: each file's sections apply to the
    nodes they name (rcl's rules, :func:`section_matches`), so ``/car2/speed_pi`` sets the
    speed PI of ``/car2`` only; a section naming no node of ``namespaces`` is refused."""
    namespaces = tuple(namespaces)
    path = resolve_config_file(vehicle, "vehicle")
    files = [(path, read_yaml(path))]
    for extra in extra_files:
        if not os.path.isfile(extra):
            raise ConfigError(f"params file {extra!r}: no such file")
        files.append((extra, read_yaml(extra)))
    check = namespaces if check_sections else None
    merged = {ns: _merge_files(files, ns, check) for ns in namespaces}
    for target, vals in (overrides or {}).items():
        ns, node = _override_target(target, namespaces if check_sections else None)
        for name in namespaces:
            if ns is None or name == ns:
                merged[name][node].update(vals)
    where = " + ".join(p for p, _ in files)
    return {ns: Config(where, validate_nodes(raw, where, check_sections))
            for ns, raw in merged.items()}


def _merge_files(files: list[tuple[str, Any]], ns: str,
                 namespaces: Sequence[str] | None) -> dict[str, Any]:
    raw: dict[str, Any] = {node: {} for node in NODE_SPECS}
    wildcard: set[str] = set()
    for path, data in files:
        more = _merge_sections(data, path, ns, namespaces)
        wildcard |= more.pop(WILDCARD_KEYS)
        for node, vals in more.items():
            raw[node].update(vals)
    raw[WILDCARD_KEYS] = wildcard
    return raw


def _override_target(target: str, namespaces: Sequence[str] | None) -> tuple[str | None, str]:
    """(namespace or None for every vehicle, node) of an override key ``node`` or
    ``/ns/node``; refuses an unknown node and a namespace of no vehicle (``namespaces``)."""
    ns, _, node = str(target).rpartition("/")
    if node not in NODE_SPECS:
        raise ConfigError(f"override: unknown node {node!r}, expected one of "
                          f"{sorted(NODE_SPECS)}")
    if not ns:
        return None, node
    ns = "/" + ns.strip("/")
    if namespaces is not None and ns not in namespaces:
        raise ConfigError(f"override {target.strip('/').replace('/', '.')}: no vehicle in "
                          f"namespace {ns!r} (the run's: {', '.join(namespaces)})")
    return ns, node


def loop_ratio(vals: Mapping[str, Any]) -> int:
    """Current-loop ticks per speed-loop tick."""
    return int(round(vals["current_loop_rate"] / vals["speed_loop_rate"]))


def tick_period_ns(vals: Mapping[str, Any]) -> int:
    """Current-loop period in integer nanoseconds (the sim-time quantum)."""
    return int(round(1e9 / vals["current_loop_rate"]))


def parse_set(items: Iterable[str] | None) -> dict[str, dict[str, Any]]:
    """``[vehicle.]node.key=value`` overrides -> {node or /vehicle/node: {key: value}} (values
    parsed as YAML scalars); ``car2.speed_pi.kp=20`` sets the speed PI of ``/car2`` only."""
    out: dict[str, dict[str, Any]] = {}
    for item in items or ():
        lhs, eq, rhs = item.partition("=")
        parts = lhs.split(".")
        if not eq or len(parts) < 2 or not all(parts):
            raise ConfigError(f"--set {item!r}: expected [vehicle.]node.key=value, e.g. "
                              "speed_pi.kp=50 or car2.speed_pi.kp=50")
        if parts[0] in NODE_SPECS or len(parts) == 2:
            node, key = parts[0], ".".join(parts[1:])
        else:
            node, key = "/" + parts[0].strip("/") + "/" + parts[1], ".".join(parts[2:])
        try:
            value = load_yaml(rhs)
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {item!r}: the value is not a YAML scalar ({exc})"
                              .replace("\n", " ")) from None
        if isinstance(value, str):
            with contextlib.suppress(ValueError):  # YAML 1.1 reads 1e-5 (no dot) as a string
                value = float(value)
        out.setdefault(node, {})[key] = value
    return out
