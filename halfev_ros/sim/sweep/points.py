# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The points of a sweep: axis values, the validated configuration and a content hash.

Grid axes give their cross product (first axis slowest); a sampled block
gives ``n`` samples drawn once from its seed, crossed with every grid point
(so every grid point sees the same samples). Every point is validated with
:func:`halfev_ros.config.params.load_config` before anything runs.
"""

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import qmc, truncnorm

from halfev_ros import __version__
from halfev_ros.config.params import Config, ConfigError, load_config
from halfev_ros.config.scenario import Scenario
from halfev_ros.sim.sweep.spec import SpecError, SweepSpec, overrides_of, split_key

# 3 standard deviations fill the tolerance band of a normal Monte Carlo axis
NORMAL_SIGMAS_PER_TOLERANCE = 3.0


@dataclass
class Point:
    """One run of the sweep."""
    index: int
    values: dict[str, Any]   # {"node.key": value} of the axes, as validated
    config: Config
    hash: str             # content hash of the resolved inputs (see :func:`point_hash`)


def _cast(key, value, where):
    """Round a sampled value of an integer parameter; numbers stay numbers."""
    _, _, pspec = split_key(key, where)
    if pspec.type is int:
        return int(round(value))
    return float(value)


def _unit_to_range(u, rng):
    """Map ``u`` in [0, 1) onto a :class:`~halfev_ros.sim.sweep.spec.Range`."""
    if rng.scale == "log":
        a, b = math.log(rng.low), math.log(rng.high)
        return math.exp(a + (b - a) * u)
    return rng.low + (rng.high - rng.low) * u


def samples(spec: SweepSpec, base_config: Config) -> list[dict[str, Any]]:
    """The sampled block's values: a list of ``spec.n`` {"node.key": value} (or [{}])."""
    if spec.sampled is None:
        return [{}]
    gen = np.random.default_rng(spec.seed)
    where = f"{spec.source}: {spec.sampled}"
    if spec.sampled == "monte_carlo":
        keys = list(spec.tolerances)
        if spec.distribution == "normal":
            bound = NORMAL_SIGMAS_PER_TOLERANCE
            z = truncnorm.rvs(-bound, bound, size=(spec.n, len(keys)), random_state=gen) / bound
        else:
            z = gen.uniform(-1.0, 1.0, size=(spec.n, len(keys)))
        out = []
        for row in z:
            point = {}
            for key, dev in zip(keys, row, strict=False):
                node, name = key.split(".", 1)
                nominal = base_config[node][name]
                scale = 1.0 + spec.tolerances[key] / 100.0 * dev
                point[key] = _cast(key, nominal * scale, where)
            out.append(point)
        return out
    keys = list(spec.ranges)
    if spec.sampled == "latin_hypercube":
        u = qmc.LatinHypercube(d=len(keys), rng=gen).random(spec.n)
    else:
        u = gen.random((spec.n, len(keys)))
    return [{k: _cast(k, _unit_to_range(x, spec.ranges[k]), where)
             for k, x in zip(keys, row, strict=True)}
            for row in u]


def point_values(spec: SweepSpec, base_config: Config) -> list[dict[str, Any]]:
    """Every point's axis values in sweep order."""
    grid_keys = list(spec.grid)
    sampled = samples(spec, base_config)
    out = []
    for combo in itertools.product(*(spec.grid[k] for k in grid_keys)):
        for s in sampled:
            out.append({**dict(zip(grid_keys, combo, strict=False)), **s})
    return out


def cycle_digests(scenario: Scenario) -> list[str]:
    """sha256 of the samples of every drive-cycle segment, in segment order: a cycle is named
    in the scenario text but its speeds live in a CSV file, which may change on its own."""
    out = []
    for seg in scenario.segments:
        if seg.cycle_t is None:
            continue
        h = hashlib.sha256(np.ascontiguousarray(seg.cycle_t, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(seg.cycle_v, dtype=np.float64).tobytes())
        out.append(h.hexdigest())
    return out


def point_hash(spec: SweepSpec, config: Config) -> str:
    """sha256 of what decides a point's row: package version, scenario text, the samples of
    its drive cycles, the resolved parameters of every node, the duration and the settling
    band."""
    duration = spec.duration if spec.duration is not None else spec.scenario.duration
    doc = {"version": __version__, "scenario": spec.scenario.text,
           "cycles": cycle_digests(spec.scenario), "config": config.nodes,
           "duration": duration, "settling_band_kmh": spec.settling_band_kmh}
    if spec.controller:   # a law of the user's instead of the built-in speed loop
        doc["controller"] = spec.controller
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _describe(values):
    return ", ".join(f"{k}={v!r}" for k, v in values.items())


def build_points(spec: SweepSpec) -> list[Point]:
    """All points of ``spec``, each validated; :class:`SpecError` on the first bad one."""
    base_over = overrides_of(spec.fixed)
    base_config = load_config(spec.vehicle, base_over, spec.params)
    points = []
    for i, values in enumerate(point_values(spec, base_config)):
        over = overrides_of({**spec.fixed, **values})
        try:
            config = load_config(spec.vehicle, over, spec.params)
        except ConfigError as exc:
            raise SpecError(f"{spec.source}: point {i} ({_describe(values)}): {exc}") from None
        checked = {k: config[k.split(".", 1)[0]][k.split(".", 1)[1]] for k in values}
        points.append(Point(i, checked, config, point_hash(spec, config)))
    return points
