# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Start-up parameters of a node: schema descriptors, override checks, params files.

Start-up values (``-p``, ``--params-file``, ``parameter_overrides``) are checked against
the schema (:mod:`halfev_ros.config.params`) before they are declared, so a bad value is
refused with the schema's message (key, unit, expected range). An integer given for a
double is accepted and converted (the parameter stays double); an empty list (rcl gives
``[]`` no type) is an empty list of names. A node started alone refuses a start-up
parameter it does not declare (a misspelt ``-p kpp:=1``). At run time ROS itself refuses
a value of the wrong type: give a decimal point. Details: docs/nodes.md.
"""

import difflib
import os
import sys
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from halfev_ros.config import params as P
from halfev_ros.nodes import run_end

MODES = ("lockstep", "paced")

# Parameters rclpy itself may be given at start-up without a node declaring them.
ROS_OWN_PREFIXES = ("qos_overrides.",)


def start_up_overrides(node: Node) -> dict[str, Parameter] | None:
    """The node's start-up values by name (rclpy's own dict, changed in place), or None
    under another rclpy layout (then rclpy's own type and range checks apply)."""
    overrides = getattr(node, "_parameter_overrides", None)
    return overrides if isinstance(overrides, dict) else None


def fit_override(node: Node, name: str, default: Any) -> None:
    """Make the start-up value of ``name`` fit the type of its ``default`` where the meaning is
    plain: an integer for a double (``-p rate:=2``), an empty list for a list (rcl gives
    ``[]`` no type). Other mismatches are left to rclpy's type check."""
    overrides = start_up_overrides(node)
    if overrides is None or name not in overrides:
        return
    given = overrides[name]
    if isinstance(default, float) and given.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, value=float(given.value))
    elif _is_string_list(default) and _is_empty(given):
        # rclpy re-types an empty list as bytes: [""] is this package's empty string list
        overrides[name] = Parameter(name, value=[""])


def _is_string_list(value: Any) -> bool:
    return isinstance(value, (list, tuple)) and bool(value) and all(isinstance(v, str)
                                                                    for v in value)


def _is_empty(parameter: Parameter) -> bool:
    """True for a start-up value that is an empty list, whatever element type rcl gave it."""
    if parameter.type_ == Parameter.Type.NOT_SET:
        return True
    value = parameter.value
    return not isinstance(value, str) and hasattr(value, "__len__") and len(value) == 0


def check_unknown_parameters(node: Node) -> None:
    """Refuse start-up parameters that ``node`` did not declare (a misspelt ``-p`` or params
    file key would otherwise be ignored); raises ConfigError naming the first one."""
    overrides = start_up_overrides(node)
    if overrides is None:
        return
    unknown = sorted(n for n in overrides
                     if not node.has_parameter(n) and not n.startswith(ROS_OWN_PREFIXES))
    if not unknown:
        return
    known = sorted(node._parameters)
    close = difflib.get_close_matches(unknown[0], known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise P.ConfigError(f"node {node.get_fully_qualified_name()}: unknown parameter(s) "
                        f"{', '.join(repr(n) for n in unknown)}{hint}")


def descriptor(name: str, spec: P.Spec) -> ParameterDescriptor:
    """The ROS descriptor of a schema entry: description with unit, range, choices."""
    unit = f" [{spec.unit}]" if spec.unit else ""
    d = ParameterDescriptor(name=name, description=spec.description + unit,
                            read_only=spec.read_only)
    if spec.choices:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    if spec.type is float and (spec.min is not None or spec.max is not None or spec.positive):
        lo = spec.min if spec.min is not None else (0.0 if spec.positive else -sys.float_info.max)
        hi = spec.max if spec.max is not None else sys.float_info.max
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                     step=0.0)]
        if spec.positive:
            d.additional_constraints = "strictly positive"
    elif spec.type is int and (spec.min is not None or spec.max is not None):
        lo = int(spec.min) if spec.min is not None else -(2 ** 62)
        hi = int(spec.max) if spec.max is not None else 2 ** 62
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


AUTOSTART_SPEC = P.Spec(bool, False, "", "Configure and activate on its own at start (a node "
                        "wired by hand); false: wait unconfigured for the lifecycle services",
                        read_only=True)
EXIT_ON_RUN_END_SPEC = P.Spec(bool, False, "", run_end.DESCRIPTION, read_only=True)


def mode_spec() -> P.Spec:
    return P.Spec(str, "lockstep", "", "Synchronisation: lockstep (deterministic) or paced "
                  "(wall clock)",
                  choices=MODES, read_only=True)


def timeout_spec() -> P.Spec:
    return P.timeout_spec(10.0, "Lockstep: wall time without the expected input before the "
                          "run stops")


# The ``--params-file`` arguments of a node process (main_for): the vehicle a node derives
# its missing start values from, unless its ``vehicle`` parameter names one.
STARTUP_PARAMS_FILES: list[str] = []


def check_params_files(argv: Sequence[str] | None) -> None:
    """Refuse unreadable or malformed ``--params-file`` arguments with a message naming the file
    (rcl would report them as an initialisation failure). Files are only opened and read."""
    args = list(sys.argv if argv is None else argv)
    STARTUP_PARAMS_FILES[:] = []
    for i, arg in enumerate(args[:-1]):
        if arg == "--params-file":
            path = args[i + 1]
            STARTUP_PARAMS_FILES.append(path)
            if not os.path.isfile(path):
                raise P.ConfigError(f"--params-file {path!r}: no such file")
            try:
                data = P.read_yaml(path)
            except UnicodeDecodeError:
                raise P.ConfigError(f"--params-file {path!r}: not a UTF-8 text file "
                                    "(expected YAML)") from None
            if not isinstance(data, dict):
                raise P.ConfigError(f"--params-file {path!r}: expected a mapping of node "
                                    "sections, e.g. "
                                    "{/**/plant: {ros__parameters: {mass: 600.0}}}")
