# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Statics of the parked three-wheeler: normal reactions and gradeability.

The vehicle of paper 2 (Sateesh et al. 2017, docs/model.md sec. 7) seen from the side is a
planar rigid body on two contact lines, so its normal reactions follow from statics
alone: ``Wf = m g (l2 cos t - h sin t) / L`` and, per rear wheel, ``Wr = m g (l1 cos t
+ h sin t) / (2 L)``. A braked wheel holds while its friction stays below ``f`` times its
normal reaction; the slope limits for rear, front and all-wheel braking and the
tip-over limits follow. The paper's f = 0.02 (its rolling-resistance coefficient) is
kept as the CLI default only to reproduce the paper. Derivation, symbols and the limits
of validity: docs/modules.md, "statics.py".
"""

import math
from dataclasses import dataclass
from typing import NamedTuple

BRAKING_CASES = ("rear", "front", "all")
FACING = ("uphill", "downhill")
PAPER_FRICTION = 0.02   # paper 2's f_r, see the module docstring


class NormalReactions(NamedTuple):
    """Normal reactions of the three-wheeler, N."""

    front: float     # Wf, front wheel
    rear: float      # Wr, EACH of the two rear wheels

    @property
    def total(self):
        """Sum over the three wheels, Wf + 2 Wr, N."""
        return self.front + 2.0 * self.rear


@dataclass(frozen=True)
class RoadFriction:
    """A typical static (peak) tire-road friction coefficient of one surface."""

    key: str
    surface: str
    friction: float      # representative value used in tables, 1
    low: float           # low end of the quoted range, 1
    high: float          # high end of the quoted range, 1
    source: str


# Peak (static) coefficients, since a parked braked wheel does not slide.
# "Wong" is J. Y. Wong, Theory of Ground Vehicles, Wiley, 3rd ed. 2001,
# Table 1.3 (average peak and sliding coefficients of road adhesion);
# "docs/model.md presets" are the constant-coefficient Magic Formula road presets of
# docs/model.md sec. 3, whose D is the peak friction coefficient.
ROAD_FRICTION = (
    # Wong: asphalt and concrete, dry, peak 0.8-0.9; docs/model.md dry preset D = 1.0.
    RoadFriction("dry_asphalt", "dry asphalt", 0.9, 0.8, 1.0,
                 "Wong Table 1.3 (peak 0.8-0.9); docs/model.md dry preset D 1.0"),
    # Wong: asphalt, wet, peak 0.5-0.7; docs/model.md wet preset D = 0.82 (good asphalt).
    RoadFriction("wet_asphalt", "wet asphalt", 0.6, 0.5, 0.7,
                 "Wong Table 1.3 (peak 0.5-0.7); docs/model.md wet preset D 0.82"),
    # Wong: gravel, peak 0.6 (sliding 0.55); loose gravel and dirt lower, about
    # 0.35 (R. K. Noon, Engineering Analysis of Vehicular Accidents, CRC 1994).
    # Representative 0.5 lies between loose and compacted gravel.
    RoadFriction("gravel", "gravel", 0.5, 0.35, 0.6,
                 "Wong Table 1.3 (peak 0.6); Noon 1994 (gravel and dirt 0.35)"),
    # Wong: snow, hard packed, peak 0.2; docs/model.md snow preset D = 0.3.
    RoadFriction("snow", "packed snow", 0.25, 0.2, 0.3,
                 "Wong Table 1.3 (peak 0.2); docs/model.md snow preset D 0.3"),
    # Wong: ice, peak 0.1 (sliding 0.07); docs/model.md ice preset D = 0.1.
    RoadFriction("ice", "ice", 0.1, 0.07, 0.1,
                 "Wong Table 1.3 (peak 0.1, sliding 0.07); docs/model.md ice preset D 0.1"),
    # Paper 2's rolling-resistance coefficient used as friction, kept to
    # reproduce the paper (not a tire-road adhesion value).
    RoadFriction("paper", "paper 2 default (f_r)", PAPER_FRICTION, PAPER_FRICTION,
                 PAPER_FRICTION, "Sateesh et al. 2017, f_r 0.02 (rolling resistance)"),
)


def _check_finite(name, value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def _check_positive(name, value, unit):
    value = _check_finite(name, value)
    if value <= 0.0:
        raise ValueError(f"{name} must be > 0 {unit}, got {value!r}")
    return value


def _check_geometry(wheelbase, cog_to_front, cog_height):
    """Validate and return (L, l1, l2, h) in m."""
    wheelbase = _check_positive("wheelbase", wheelbase, "m")
    cog_to_front = _check_positive("cog_to_front", cog_to_front, "m")
    if cog_to_front >= wheelbase:
        raise ValueError(
            f"cog_to_front must be < wheelbase ({wheelbase!r} m) so that the CoG lies "
            f"between the axles, got {cog_to_front!r} m")
    # A zero CoG height is a valid idealisation (no load transfer on a slope).
    cog_height = _check_finite("cog_height", cog_height)
    if cog_height < 0.0:
        raise ValueError(f"cog_height must be >= 0 m, got {cog_height!r}")
    return wheelbase, cog_to_front, wheelbase - cog_to_front, cog_height


def _check_choice(name, value, choices):
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
    return value


def tip_over_slope(wheelbase, cog_to_front, cog_height, facing="uphill"):
    """Slope magnitude at which one axle lifts off, rad (pi/2 if h = 0).

    Facing uphill the front wheel unloads, Wf = 0 at tan t = l2 / h; facing
    downhill the rear wheels unload, Wr = 0 at tan t = l1 / h.
    """
    _, l1, l2, h = _check_geometry(wheelbase, cog_to_front, cog_height)
    _check_choice("facing", facing, FACING)
    arm = l2 if facing == "uphill" else l1
    return math.atan2(arm, h)


def normal_reactions(mass, wheelbase, cog_to_front, cog_height, slope=0.0, g=9.81):
    """Normal reactions of the parked three-wheeler on a level road or incline.

    Args:
        mass: vehicle mass m, kg (> 0).
        wheelbase: L, m (> 0).
        cog_to_front: l1, horizontal distance from the CoG to the front axle,
            m (0 < l1 < L); the CoG is l2 = L - l1 ahead of the rear axle.
        cog_height: h, CoG height above the road, m (>= 0).
        slope: road slope t, rad; positive when the vehicle faces uphill,
            negative when it faces downhill (|t| < pi/2).
        g: gravitational acceleration, m/s^2 (> 0).

    Returns:
        :class:`NormalReactions` (front Wf, each rear Wr), N:
        ``Wf = m g (l2 cos t - h sin t) / L``,
        ``Wr = m g (l1 cos t + h sin t) / (2 L)``; see the module docstring.

    Raises:
        ValueError: an argument is out of range, or the slope is steeper than
            the tip-over slope (an axle would need a negative reaction).
    """
    mass = _check_positive("mass", mass, "kg")
    g = _check_positive("g", g, "m/s^2")
    wheelbase, l1, l2, h = _check_geometry(wheelbase, cog_to_front, cog_height)
    slope = _check_finite("slope", slope)
    if abs(slope) >= math.pi / 2.0:
        raise ValueError(f"slope must be in (-pi/2, pi/2) rad, got {slope!r}")
    weight = mass * g
    front = weight * (l2 * math.cos(slope) - h * math.sin(slope)) / wheelbase
    rear = weight * (l1 * math.cos(slope) + h * math.sin(slope)) / (2.0 * wheelbase)
    # Allow round-off at exactly the tip-over slope; beyond it the vehicle tips.
    tol = 1e-12 * weight
    if front < -tol or rear < -tol:
        facing = "uphill" if slope > 0.0 else "downhill"
        limit = tip_over_slope(wheelbase, l1, h, facing)
        axle = "front wheel" if front < 0.0 else "rear wheels"
        raise ValueError(
            f"slope {math.degrees(slope):.3f} deg is beyond the tip-over slope facing "
            f"{facing} ({math.degrees(limit):.3f} deg): the {axle} would lift off")
    return NormalReactions(max(front, 0.0), max(rear, 0.0))


def reaction_sum_residual(reactions, mass, slope=0.0, g=9.81):
    """Check of the normal balance: (Wf + 2 Wr) - m g cos(slope), N.

    Zero up to round-off for reactions from :func:`normal_reactions`.
    """
    return reactions.total - mass * g * math.cos(slope)


def max_parking_slope(friction, wheelbase, cog_to_front, cog_height, braking="rear",
                      facing="uphill"):
    """Largest slope at which the parked vehicle does not slide, rad.

    With friction only on the braked wheels and normal reactions from the
    incline formulas (derivation in the module docstring), facing uphill:

    - ``braking="rear"``:  tan t = f l1 / (L - f h)
    - ``braking="front"``: tan t = f l2 / (L + f h)
    - ``braking="all"``:   tan t = f

    Facing downhill, h is replaced by -h. The result is the sliding limit;
    when it exceeds :func:`tip_over_slope` (f > l2 / h for rear or all-wheel
    braking uphill) the vehicle tips over before it slides.

    Args:
        friction: static tire-road friction coefficient f of the braked
            wheels, 1 (>= 0).
        wheelbase: L, m (> 0).
        cog_to_front: l1, CoG to front axle, m (0 < l1 < L).
        cog_height: h, CoG height, m (>= 0).
        braking: which wheels brake, ``"rear"``, ``"front"`` or ``"all"``.
        facing: ``"uphill"`` (the paper's case) or ``"downhill"``.

    Returns:
        Slope magnitude in rad, in [0, pi/2).

    Raises:
        ValueError: an argument is out of range, or the denominator
            L -/+ f h is not positive, in which case the braked wheels never
            slide (only tipping limits the slope).
    """
    friction = _check_finite("friction", friction)
    if friction < 0.0:
        raise ValueError(f"friction must be >= 0, got {friction!r}")
    wheelbase, l1, l2, h = _check_geometry(wheelbase, cog_to_front, cog_height)
    _check_choice("braking", braking, BRAKING_CASES)
    _check_choice("facing", facing, FACING)
    if braking == "all":
        return math.atan(friction)
    # Signed CoG height: facing downhill the load moves the other way.
    h_eff = h if facing == "uphill" else -h
    if braking == "rear":
        numerator, denominator = friction * l1, wheelbase - friction * h_eff
    else:
        numerator, denominator = friction * l2, wheelbase + friction * h_eff
    if denominator <= 0.0:
        raise ValueError(
            f"friction * cog_height must be < wheelbase for {braking} braking facing "
            f"{facing} (friction {friction!r}, cog_height {h!r} m, wheelbase "
            f"{wheelbase!r} m): the braked wheels never slide, the vehicle tips over "
            f"first at {math.degrees(tip_over_slope(wheelbase, l1, h, facing)):.3f} deg")
    return math.atan(numerator / denominator)


def grade_percent(slope):
    """Road grade 100 tan(slope), percent, for a slope in rad."""
    return 100.0 * math.tan(slope)
