# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A sweep spec: the base run, the axes and the metrics to keep, checked before anything runs.

The smallest spec is ``base: {scenario: short_test}`` with a ``grid:`` of ``node.key``
axes (as in ``halfev-sim --set``), e.g. ``speed_pi.kp: [40, 60]``. Axis blocks: ``grid``
(lists, or ``{start, stop, num[, scale]}``) and at most one sampled block, ``random`` or
``latin_hypercube`` (``{seed, n, axes: ...}``) or ``monte_carlo`` (``{seed, n,
tolerance_pct: ...}``); the points are the grid's crossed with the samples. docs/sweep.md
describes every key. Any problem raises :class:`SpecError` naming the key.
"""

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import yaml

from halfev_ros.config.params import (
    NODE_SPECS,
    ConfigError,
    Spec,
    load_config,
    node_schema,
    read_yaml,
)
from halfev_ros.config.scenario import Scenario
from halfev_ros.errors import UserError
from halfev_ros.io.atomic import atomic_file

TOP_KEYS = ("name", "description", "base", "grid", "random", "latin_hypercube", "monte_carlo",
            "metrics", "bags", "settling_band_kmh")
BASE_KEYS = ("scenario", "vehicle", "params", "set", "duration", "controller")
SAMPLED_BLOCKS = ("random", "latin_hypercube", "monte_carlo")
SCALES = ("linear", "log")
DISTRIBUTIONS = ("uniform", "normal")
# band of the regulated speed's error inside which a segment counts as settled (docs/sweep.md)
DEFAULT_SETTLING_BAND_KMH = 0.5
# Points a sweep may have unless --max-points raises it: counted from the spec, before any
# point is built (each point holds a validated configuration).
MAX_POINTS = 100_000


class SpecError(UserError, ValueError):
    """A user error in a sweep spec: the message names the spec file and the key."""


@dataclass(frozen=True)
class Range:
    """A sampled axis: values in [low, high], uniform in the value or in its logarithm."""
    low: float
    high: float
    scale: str = "linear"


@dataclass
class SweepSpec:
    """A parsed sweep spec. Axis values are checked against the parameter schema."""
    source: str
    name: str
    scenario: Scenario
    vehicle: str
    params: tuple[str, ...]            # absolute paths of extra params files
    fixed: dict[str, Any]              # {"node.key": value} applied to every point
    duration: float | None             # s of sim time, None: the scenario's
    grid: dict[str, list[Any]]         # {"node.key": [values]}
    sampled: str | None = None         # one of SAMPLED_BLOCKS or None
    seed: int | None = None
    n: int = 0
    ranges: dict[str, Range] = field(default_factory=dict)       # random / latin_hypercube
    tolerances: dict[str, float] = field(default_factory=dict)   # monte_carlo: percent
    distribution: str = "uniform"
    metrics: tuple[str, ...] = ()      # patterns of the metric columns to keep, () = all
    bags: bool = False
    settling_band_kmh: float = DEFAULT_SETTLING_BAND_KMH
    raw: dict[str, Any] = field(default_factory=dict)   # the spec as read, paths absolute
    controller: str | None = None      # "role=pkg.module:Class", a law (halfev_ros.laws)

    @property
    def point_count(self) -> int:
        """Points of the sweep: the product of the grid axes' lengths times the samples."""
        count = max(self.n, 1)
        for values in self.grid.values():
            count *= len(values)
        return count

    @property
    def axes(self) -> tuple[str, ...]:
        """Axis keys in column order: grid axes first, then the sampled ones."""
        return tuple(self.grid) + tuple(self.ranges) + tuple(self.tolerances)

    def canonical(self) -> str:
        """The spec as canonical JSON text (what an output directory remembers)."""
        return json.dumps(self.raw, sort_keys=True, default=str)


def split_key(key: str, where: str) -> tuple[str, str, Spec]:
    """``"node.key"`` -> (node, key, Spec) after checking both names against the schema."""
    if not isinstance(key, str) or "." not in key:
        raise SpecError(f"{where}: axis {key!r}: expected node.key, e.g. speed_pi.kp")
    node, name = key.split(".", 1)
    if node not in NODE_SPECS:
        raise SpecError(f"{where}: axis {key!r}: unknown node {node!r}, expected one of "
                        f"{sorted(NODE_SPECS)}")
    schema = node_schema(node)
    if name not in schema:
        raise SpecError(f"{where}: axis {key!r}: unknown parameter of {node}, expected one of "
                        f"{sorted(schema)}")
    return node, name, schema[name]


def yaml_number(value: Any) -> Any:
    """A string YAML 1.1 did not read as a number (``1e-5``, no dot) as the float it spells,
    as ``--set`` does; anything else unchanged."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            pass
    return value


def _number(value, where, positive=False):
    value = yaml_number(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SpecError(f"{where}: must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise SpecError(f"{where}: must be > 0, got {value!r}")
    return value


def _mapping(value, where, keys):
    if not isinstance(value, dict):
        raise SpecError(f"{where}: must be a mapping, got {value!r}")
    unknown = set(value) - set(keys)
    if unknown:
        raise SpecError(f"{where}: unknown key(s) {sorted(map(str, unknown))}, expected some of "
                        f"{list(keys)}")
    return value


def _scale(value, where):
    if value not in SCALES:
        raise SpecError(f"{where}: scale must be one of {list(SCALES)}, got {value!r}")
    return value


def _over_cap(what, count, max_points):
    return SpecError(f"{what}: {count} points, more than the cap of {max_points} (raise it "
                     f"with --max-points if this is meant)")


def _grid_values(key, value, where, max_points):
    """The values of one grid axis: a list, or {start, stop, num[, scale]} (both ends included)."""
    w = f"{where}: grid.{key}"
    if isinstance(value, list):
        if not value:
            raise SpecError(f"{w}: needs at least one value")
        if len(value) > max_points:
            raise _over_cap(w, len(value), max_points)
        return list(value)
    spec = _mapping(value, w, ("start", "stop", "num", "scale"))
    for k in ("start", "stop", "num"):
        if k not in spec:
            raise SpecError(f"{w}: a list of values or {{start, stop, num}}, missing {k!r}")
    start, stop = _number(spec["start"], f"{w}.start"), _number(spec["stop"], f"{w}.stop")
    num = spec["num"]
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise SpecError(f"{w}.num: must be an integer >= 1, got {num!r}")
    if num > max_points:
        raise _over_cap(f"{w}.num", num, max_points)
    scale = _scale(spec.get("scale", "linear"), w)
    if scale == "log" and not (start > 0 and stop > 0):
        raise SpecError(f"{w}: a log scale needs start and stop > 0")
    if num == 1:
        return [float(start)]
    if scale == "log":
        a, b = math.log(start), math.log(stop)
        return [math.exp(a + (b - a) * i / (num - 1)) for i in range(num)]
    return [start + (stop - start) * i / (num - 1) for i in range(num)]


def _range(key, value, where, numeric):
    """One random / latin_hypercube axis: [low, high] or {low, high[, scale]}."""
    if isinstance(value, list):
        if len(value) != 2:
            raise SpecError(f"{where}.{key}: expected [low, high], got {value!r}")
        value = {"low": value[0], "high": value[1]}
    spec = _mapping(value, f"{where}.{key}", ("low", "high", "scale"))
    if "low" not in spec or "high" not in spec:
        raise SpecError(f"{where}.{key}: expected [low, high] or {{low, high, scale}}")
    if not numeric:
        raise SpecError(f"{where}.{key}: a sampled axis needs a numeric parameter; use grid")
    low = _number(spec["low"], f"{where}.{key}.low")
    high = _number(spec["high"], f"{where}.{key}.high")
    if not high > low:
        raise SpecError(f"{where}.{key}: high must be > low, got [{low}, {high}]")
    scale = _scale(spec.get("scale", "linear"), f"{where}.{key}")
    if scale == "log" and not low > 0:
        raise SpecError(f"{where}.{key}: a log scale needs low > 0")
    return Range(float(low), float(high), scale)


def _seed_and_n(block, where, max_points):
    if "seed" not in block:
        raise SpecError(f"{where}: seed is required (every sampled sweep is reproducible)")
    seed, n = block["seed"], block.get("n")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"{where}.seed: must be an integer >= 0, got {seed!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SpecError(f"{where}.n: the number of samples, an integer >= 1, got {n!r}")
    if n > max_points:
        raise _over_cap(f"{where}.n", n, max_points)
    return seed, n


def _numeric(spec):
    return spec.type in (float, int)


def _parse_sampled(spec, data, where, max_points):
    """Fill the sampled block (at most one of SAMPLED_BLOCKS) of ``spec`` from ``data``."""
    present = [b for b in SAMPLED_BLOCKS if b in data]
    if len(present) > 1:
        raise SpecError(f"{where}: at most one of {list(SAMPLED_BLOCKS)}, got {present}")
    if not present:
        return
    block_name = present[0]
    w = f"{where}: {block_name}"
    if block_name == "monte_carlo":
        block = _mapping(data[block_name], w, ("seed", "n", "tolerance_pct", "distribution"))
        spec.seed, spec.n = _seed_and_n(block, w, max_points)
        tol = block.get("tolerance_pct")
        if not isinstance(tol, dict) or not tol:
            raise SpecError(f"{w}.tolerance_pct: a mapping of node.key: percent, e.g. "
                            f"{{plant.mass: 10}}")
        for key, pct in tol.items():
            _, _, pspec = split_key(key, f"{w}.tolerance_pct")
            if not _numeric(pspec):
                raise SpecError(f"{w}.tolerance_pct.{key}: needs a numeric parameter")
            pct = _number(pct, f"{w}.tolerance_pct.{key}", positive=True)
            if pct >= 100:
                raise SpecError(f"{w}.tolerance_pct.{key}: must be < 100 %, got {pct}")
            spec.tolerances[key] = float(pct)
        spec.distribution = block.get("distribution", "uniform")
        if spec.distribution not in DISTRIBUTIONS:
            raise SpecError(f"{w}.distribution: must be one of {list(DISTRIBUTIONS)}, got "
                            f"{spec.distribution!r}")
    else:
        block = _mapping(data[block_name], w, ("seed", "n", "axes"))
        spec.seed, spec.n = _seed_and_n(block, w, max_points)
        axes = block.get("axes")
        if not isinstance(axes, dict) or not axes:
            raise SpecError(f"{w}.axes: a mapping of node.key: [low, high]")
        for key, value in axes.items():
            _, _, pspec = split_key(key, f"{w}.axes")
            spec.ranges[key] = _range(key, value, f"{w}.axes", _numeric(pspec))
    spec.sampled = block_name


def _parse_base(data, where, spec_dir):
    if "base" not in data:
        raise SpecError(f"{where}: base is required, e.g. base: {{scenario: short_test}}")
    base = _mapping(data["base"], f"{where}: base", BASE_KEYS)
    if "scenario" not in base:
        raise SpecError(f"{where}: base.scenario is required, e.g. base: {{scenario: short_test}}")
    try:
        scenario = Scenario.load(_local_path(str(base["scenario"]), spec_dir))
    except ConfigError as exc:
        raise SpecError(f"{where}: base.scenario: {exc}") from None
    vehicle = str(base.get("vehicle") or scenario.vehicle)
    vehicle = _local_path(vehicle, spec_dir)
    params = base.get("params") or []
    params = [params] if isinstance(params, str) else params
    if not isinstance(params, list) or not all(isinstance(p, str) for p in params):
        raise SpecError(f"{where}: base.params: a params file path or a list of them")
    params = tuple(os.path.abspath(os.path.join(spec_dir, p)) for p in params)
    if not isinstance(base.get("set") or {}, dict):
        raise SpecError(f"{where}: base.set: a mapping of node.key: value")
    fixed = dict(base.get("set") or {})
    for key in fixed:
        _, _, pspec = split_key(key, f"{where}: base.set")
        if _numeric(pspec):
            fixed[key] = yaml_number(fixed[key])
    duration = base.get("duration")
    if duration is not None:
        duration = float(_number(duration, f"{where}: base.duration [s]", positive=True))
    raw = dict(base, scenario=scenario.source, vehicle=vehicle, params=list(params))
    return scenario, vehicle, params, dict(fixed), duration, raw


def _parse_controller(value, where):
    """``base.controller``: "ROLE=pkg.module:Class" (several: "ROLE=...,ROLE=...") or
    {ROLE: "pkg.module:Class", ...} (any role of contract.ROLES), the laws every point runs in
    place of the built-in ones; each class must import here. Returns the canonical text."""
    if value is None:
        return None
    from halfev_ros.laws import load_law_class, parse_controllers
    if isinstance(value, dict) and value:
        value = ",".join(f"{k}={v}" for k, v in value.items())
    if not isinstance(value, str):
        raise SpecError(f"{where}: base.controller: expected speed_pi=pkg.module:Class (any "
                        "role; several: ROLE=pkg.module:Class,ROLE=...)")
    try:
        laws = parse_controllers(value)
        for target in laws.values():
            load_law_class(target)
    except ConfigError as exc:
        raise SpecError(f"{where}: base.{str(exc).lstrip('-')}") from None
    return ",".join(f"{role}={target}" for role, target in laws.items())


def _local_path(name, spec_dir):
    """A path in the spec is relative to the spec's folder; a bare name is a config/ name."""
    if os.path.sep in name or name.endswith((".yaml", ".yml")):
        return os.path.abspath(os.path.join(spec_dir, name))
    return name


def parse_spec(data: Any, source: str = "<dict>", spec_dir: str = ".",
               max_points: int = MAX_POINTS) -> SweepSpec:
    """Parse and check a spec mapping; raises :class:`SpecError` on the first problem, and on
    a sweep of more than ``max_points`` points (counted before any point is built)."""
    where = source
    _mapping(data, where, TOP_KEYS)
    scenario, vehicle, params, fixed, duration, raw_base = _parse_base(data, where, spec_dir)
    grid = {}
    if not isinstance(data.get("grid") or {}, dict):
        raise SpecError(f"{where}: grid: a mapping of node.key: [values]")
    for key, value in (data.get("grid") or {}).items():
        _, _, pspec = split_key(key, f"{where}: grid")
        values = _grid_values(key, value, where, max_points)
        grid[key] = [yaml_number(v) for v in values] if _numeric(pspec) else values
    name = str(data.get("name") or os.path.splitext(os.path.basename(source))[0])
    spec = SweepSpec(source, name, scenario, vehicle, params, fixed, duration, grid)
    spec.controller = _parse_controller(data["base"].get("controller"), where)
    _parse_sampled(spec, data, where, max_points)
    if spec.point_count > max_points:
        raise _over_cap(f"{where}: the sweep", spec.point_count, max_points)
    if not spec.axes:
        raise SpecError(f"{where}: no axes: give a grid and/or one of {list(SAMPLED_BLOCKS)}")
    seen = set()
    for key in spec.axes:
        # base.set may give a Monte Carlo axis its nominal value, not replace another axis
        if key in seen or (key in fixed and key not in spec.tolerances):
            raise SpecError(f"{where}: axis {key!r} appears twice (in two blocks or in base.set)")
        seen.add(key)
    metrics = data.get("metrics") or []
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        raise SpecError(f"{where}: metrics: a list of metric names or patterns (docs/sweep.md)")
    spec.metrics = tuple(metrics)
    spec.bags = data.get("bags", False)
    if not isinstance(spec.bags, bool):
        raise SpecError(f"{where}: bags: true or false, got {spec.bags!r}")
    band = data.get("settling_band_kmh", DEFAULT_SETTLING_BAND_KMH)
    spec.settling_band_kmh = float(_number(band, f"{where}: settling_band_kmh", positive=True))
    spec.raw = dict(data, base=raw_base)
    _check_base(spec, where)
    return spec


def _check_base(spec, where):
    """The base configuration itself must load (vehicle, params files, base.set)."""
    try:
        load_config(spec.vehicle, overrides_of(spec.fixed), spec.params)
    except ConfigError as exc:
        raise SpecError(f"{where}: base: {exc}") from None


def overrides_of(values: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """{"node.key": value} -> {node: {key: value}} (the shape of ``load_config`` overrides)."""
    out: dict[str, dict[str, Any]] = {}
    for key, value in values.items():
        node, name = key.split(".", 1)
        out.setdefault(node, {})[name] = value
    return out


def load_spec(path: str, max_points: int = MAX_POINTS) -> SweepSpec:
    """Read and check the spec file ``path`` (at most ``max_points`` points)."""
    if not os.path.isfile(path):
        raise SpecError(f"sweep spec {path!r}: no such file")
    try:
        data = read_yaml(path)
    except ConfigError as exc:
        raise SpecError(str(exc)) from None
    return parse_spec(data, path, os.path.dirname(os.path.abspath(path)), max_points)


def dump_spec(spec: SweepSpec, path: str) -> None:
    """Write the spec as read (paths made absolute) to ``path`` (:func:`load_spec` reads it)."""
    with atomic_file(path) as fh:
        yaml.safe_dump(spec.raw, fh, sort_keys=False)
