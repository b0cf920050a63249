# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A role's control law as a plain Python class, run offline in place of the built-in one.

A *law* is any class with ``reset(params)`` (once, the role's parameters) and
``step(inputs)`` (once per tick of the role's loop, returns the role's output); every
role of :data:`halfev_ros.contract.ROLES` takes one and :data:`LAW_ROLES` lists per role
the keys of ``inputs``, the output and the loop (docs/testing.md, "The same controller
offline", gives units and params). The offline runner (:mod:`halfev_ros.sim.runner`) and
the graph (``halfev_ros.testing.controller_node``) both call it through :class:`Law` with
the same values in the same order, so both give the same trajectory. A law that raises or
answers what its role cannot take stops the run with one :class:`LawError` line (exit
status 1); one that does not load is a ConfigError (2). More: docs/modules.md, "laws.py".
"""

from __future__ import annotations

import importlib
import inspect
import math
import numbers
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

from halfev_ros.config.params import OVERLAP_PLANT_KEYS, ConfigError, loop_ratio, tick_period_ns
from halfev_ros.contract import ROLE_NAMES
from halfev_ros.errors import UserError
from halfev_ros.model.plant.inverter import N_GATES, gates_problem

if TYPE_CHECKING:
    from halfev_ros.config.scenario import Scenario

# Every role's law: the keys of one tick's ``inputs`` (commutation: ``phase_currents`` with
# the overlap law only), its output and its loop.
LAW_ROLES = {
    "driver": {"inputs": ("time", "position", "velocity", "effort"), "output": "speed_ref",
               "loop": "speed"},
    "speed_pi": {"inputs": ("speed_ref", "vehicle_speed", "wheel_speed"),
                 "output": "current_ref", "loop": "speed"},
    "traction": {"inputs": ("current_ref", "wheel_speed", "vehicle_speed"),
                 "output": "traction_ref", "loop": "speed"},
    "current_pi": {"inputs": ("hall", "hall_code", "phase_currents", "current_ref"),
                   "output": "duty", "loop": "current"},
    "commutation": {"inputs": ("hall", "hall_code", "duty", "phase_currents"),
                    "output": "gates", "loop": "current"},
}
assert tuple(sorted(LAW_ROLES)) == tuple(sorted(ROLE_NAMES))


class LawError(UserError):
    """A law that raised in ``reset``/``step`` or answered what its role cannot take: one
    line naming the law, the role, the tick and what happened; the run stops (status 1)."""

    exit_code = 1


def parse_controller(text: str | None) -> tuple[str, str]:
    """``ROLE=pkg.module:Class`` -> (role, "pkg.module:Class"); ConfigError when malformed."""
    role, sep, target = (text or "").partition("=")
    if not sep or not role or ":" not in target:
        raise ConfigError(f"--controller {text!r}: expected ROLE=pkg.module:Class, e.g. "
                          "speed_pi=my_pkg.law:SpeedPI")
    if role not in LAW_ROLES:
        raise ConfigError(f"--controller {text!r}: role {role!r} cannot take a Python law; "
                          f"roles: {', '.join(LAW_ROLES)}")
    return role, target


def parse_controllers(texts: str | Iterable[str] | None) -> dict[str, str]:
    """{role: "pkg.module:Class"} of ``ROLE=pkg.module:Class`` texts, each may list several
    comma-separated (``speed_pi=a.b:C,driver=d.e:F``); ConfigError on a malformed one or a
    role given twice."""
    out = {}
    for text in ([texts] if isinstance(texts, str) else texts or ()):
        for part in str(text).split(","):
            role, target = parse_controller(part.strip())
            if role in out:
                raise ConfigError(f"--controller {part.strip()!r}: role {role} is given twice")
            out[role] = target
    return out


def load_law_class(target: str) -> type:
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


def check_law_class(cls: object, what: str | None = None) -> type:
    """Refuse a class without the law's ``reset(params)`` and ``step(inputs)``."""
    what = what or getattr(cls, "__name__", repr(cls))
    if not inspect.isclass(cls):
        raise ConfigError(f"controller {what!r}: expected a class, got {type(cls).__name__}")
    missing = [m for m in ("reset", "step") if not callable(getattr(cls, m, None))]
    if missing:
        raise ConfigError(f"controller {what!r}: the class has no {' or '.join(missing)} "
                          "method (a law needs reset(params) and step(inputs))")
    return cls


def _speed_dt(section: Mapping[str, Any]) -> float:
    return loop_ratio(section) * tick_period_ns(section) / 1e9


def law_params(role: str, section: Mapping[str, Any],
               initial_integral: float | None = None) -> dict[str, Any]:
    """The ``params`` a law of ``role`` gets at ``reset``: the role's parameters as the
    built-in node has them (``section``; speed_pi: the feedforward gain resolved), the steady
    start's ``initial_integral`` [A] (speed_pi) and ``dt`` [s], the period of its loop."""
    if role not in LAW_ROLES:
        raise ConfigError(f"role {role!r} cannot take a Python law; roles: {', '.join(LAW_ROLES)}")
    out = dict(section)
    if initial_integral is not None:
        out["initial_integral"] = float(initial_integral)
    out["dt"] = (_speed_dt(out) if LAW_ROLES[role]["loop"] == "speed"
                 else tick_period_ns(out) / 1e9)
    return out


def role_law_params(role: str, config: Mapping[str, Mapping[str, Any]],
                    scenario: Scenario) -> dict[str, Any]:
    """The ``params`` of a law of ``role`` in a run of ``config`` and ``scenario`` (offline
    and in the graph alike): :func:`law_params` of the role's section and what the built-in
    node is given besides (the steady start's integrals, the feedforward gain, the machine
    constants, the reference topic; the driver: the scenario's name and reference)."""
    from halfev_ros.model.control.speed import feedforward_gain
    from halfev_ros.model.plant.system import initial_conditions
    section = dict(config[role])
    _, i0, u0 = initial_conditions(config["plant"], scenario, config["speed_pi"]["feedback"])
    if role == "speed_pi":
        section["feedforward_gain"] = feedforward_gain(section, config["plant"])
        return law_params(role, section, i0)
    if role == "current_pi":
        section["reference_topic"] = ("traction_ref" if config["traction"]["enabled"]
                                      else "current_ref")
        return law_params(role, section, u0)
    if role == "commutation":
        section.update({key: config["plant"][key] for key in OVERLAP_PLANT_KEYS})
    out = law_params(role, section)
    if role == "driver":
        out.update(scenario=scenario.name, speed_ref=scenario.speed_ref)
    return out


def laws_of(controller: type | Mapping[str, type] | None) -> dict[str, type]:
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


def laws_of_spec(text: str | None) -> dict[str, type] | None:
    """{role: class} of ``ROLE=pkg.module:Class[,ROLE=...]`` (None: no law)."""
    if not text:
        return None
    return {role: load_law_class(target) for role, target in parse_controllers(text).items()}


def hall_inputs(bits: Iterable[int]) -> tuple[tuple[int, int, int], int]:
    """(``hall`` (HA, HB, HC), ``hall_code`` 4 HA + 2 HB + HC) of the three Hall bits."""
    a, b, c = (int(x) for x in bits)
    return (a, b, c), 4 * a + 2 * b + c


def hall_of_code(code: int) -> tuple[tuple[int, int, int], int]:
    """(``hall``, ``hall_code``) of a packed Hall code 0..7 (the plant publishes its bits)."""
    code = int(code)
    return ((code >> 2) & 1, (code >> 1) & 1, code & 1), code


def _number(value: Any) -> float | None:
    """``value`` as a float if it is a real number (not a string, None or a sequence)."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return float(value)
    if hasattr(value, "dtype") and getattr(value, "shape", None) == ():   # a numpy scalar
        return _number(value.item())
    return None


def _scalar(value: object, finite: bool = True) -> float | None:
    x = _number(value)
    if x is None or (finite and not math.isfinite(x)):
        return None
    return x


def _duty(value: object) -> float | None:
    u = _scalar(value, finite=False)
    if u is None or not (u != u or -1.0 <= u <= 1.0):   # NaN: the open bridge
        return None
    return u


def _gates(value: Any) -> list[float] | None:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != N_GATES:
        return None
    g = [x for x in (_scalar(v) for v in value) if x is not None]   # finite numbers only
    if len(g) != N_GATES or gates_problem(g) is not None:
        return None
    return g


# per role: (the output as the node publishes it, or None when the value is not one;
# what the role expects, in words)
OUTPUTS = {
    "driver": (_scalar, "a finite number, speed_ref [m/s]"),
    "speed_pi": (_scalar, "a finite number, current_ref [A]"),
    "traction": (_scalar, "a finite number, traction_ref [A]"),
    "current_pi": (_duty, "duty: a number in [-1, 1], or NaN (contract.OPEN_BRIDGE) to open "
                          "the bridge"),
    "commutation": (_gates, "gates: 6 finite duties [S1, S2, S3, S1', S2', S3'] in [0, 1], "
                            "upper + lower <= 1 on each leg"),
}


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class Law:
    """An instance of the law class ``cls`` in ``role``, reset with ``params``; :meth:`step`
    counts the ticks of the role's loop (period ``period_ns`` [ns]) and checks each answer.

    Offline and in the graph alike, a law that raises or answers what the role cannot take
    raises :class:`LawError` with one line naming the law, the role, the tick and sim time.
    """

    def __init__(self, cls: type, role: str, params: Mapping[str, Any], period_ns: int):
        self.role, self.period_ns = role, int(period_ns)
        self.name = getattr(cls, "__name__", repr(cls))
        self.tick = 0
        self._check, self._expects = OUTPUTS[role]
        try:
            self.law = cls()
        except Exception as exc:  # noqa: BLE001 - the user's code: any error is its line
            raise LawError(f"controller {self.name} (role {role}): {self.name}() raised "
                           f"{_one_line(exc)}") from None
        try:
            self.law.reset(dict(params))
        except Exception as exc:  # noqa: BLE001
            raise LawError(f"controller {self.name} (role {role}): reset() raised "
                           f"{_one_line(exc)}") from None

    def _where(self) -> str:
        loop = LAW_ROLES[self.role]["loop"]
        t = self.tick * self.period_ns / 1e9
        return (f"controller {self.name} (role {self.role}) at {loop} tick {self.tick} "
                f"(t = {t:.6f} s)")

    def step(self, inputs: Mapping[str, Any]) -> Any:
        """The law's answer to one tick's ``inputs``, checked (a float; gates: a list of 6)."""
        try:
            value = self.law.step(inputs)
        except Exception as exc:  # noqa: BLE001 - the user's code: any error is its line
            raise LawError(f"{self._where()}: step() raised {_one_line(exc)}") from None
        out = self._check(value)
        if out is None:
            text = repr(value)
            text = text if len(text) <= 80 else text[:77] + "..."
            raise LawError(f"{self._where()}: step() returned {text}; the role expects "
                           f"{self._expects}")
        self.tick += 1
        return out


def law_period_ns(role: str, section: Mapping[str, Any]) -> int:
    """The period [ns] of the loop of ``role`` (its ticks' spacing in sim time)."""
    period = tick_period_ns(section)
    return period * loop_ratio(section) if LAW_ROLES[role]["loop"] == "speed" else period


def new_law(cls: type, params: Mapping[str, Any], role: str = "speed_pi") -> Law:
    """A :class:`Law` of the class ``cls`` in ``role``, reset with ``params`` (which hold the
    loop rates, as every section does)."""
    return Law(cls, role, params, law_period_ns(role, params))

