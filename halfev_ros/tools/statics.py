# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-statics``: normal reactions and parking gradeability of a vehicle.

Reads the vehicle geometry (``plant:`` ``mass``, ``cog_to_front``, ``cog_to_rear``,
``cog_height``, ``gravity``) from a params file and prints the normal reactions on a
level road and at ``--slope`` (checked against m g cos(slope)) and the largest slope
the parked three-wheeler holds per braking case and road friction (``--json``: one
JSON document). Exit status: 0 ok, 2 a usage or input error (one line, no
traceback). Examples and every output: docs/tools.md ("halfev-statics").

    halfev-statics --vehicle three_wheeler --slope 10 --friction 0.8 --json
"""

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from halfev_ros.config.yamlsafe import load_yaml
from halfev_ros.errors import UserError
from halfev_ros.model import statics
from halfev_ros.procexit import collect_once_at_exit
from halfev_ros.resources import config_dir, known_names
from halfev_ros.tools.output import quiet_broken_pipe
from halfev_ros.tools.runargs import ToolParser

PROG = "halfev-statics"
LAYOUT = "three_wheeler"
DEFAULT_SLOPE_DEG = 5.0   # an 8.7 % grade, a steep but common street
RIGHT_ANGLE_DEG = 90.0    # a slope's magnitude stays below it

# Keys read under plant: ros__parameters:, with their units and lower bounds.
VEHICLE_KEYS = (
    # key, unit, strictly positive (else >= 0 allowed)
    ("mass", "kg", True),
    ("cog_to_front", "m", True),
    ("cog_to_rear", "m", True),
    ("cog_height", "m", False),
    ("gravity", "m/s^2", True),
)


# Section keys of the plant's parameters, first found wins.
PLANT_SECTIONS = ("/**/plant", "plant", "/plant")


class InputError(UserError):
    """A user error reported as one line on stderr with exit code 2."""


def available_vehicles() -> list[str]:
    """Names of the vehicle params files (``config/<name>.yaml``)."""
    return known_names(config_dir(), ".yaml")


def resolve_vehicle(vehicle: str) -> Path:
    """Path of the params file for a vehicle name or a path to a YAML file."""
    path = Path(vehicle)
    if path.suffix in (".yaml", ".yml") or len(path.parts) > 1:
        if not path.is_file():
            raise InputError(f"vehicle file {vehicle} does not exist")
        return path
    candidate = Path(config_dir()) / f"{vehicle}.yaml"
    if candidate.is_file():
        return candidate
    known = ", ".join(available_vehicles()) or "none found"
    raise InputError(
        f"unknown vehicle {vehicle!r}: expected a name from the config directory "
        f"({known}) or a path to a .yaml params file")


def load_vehicle(path: Path) -> dict[str, float]:
    """Read and validate the vehicle geometry of a params file.

    Returns a dict with ``mass`` (kg), ``cog_to_front``, ``cog_to_rear``,
    ``cog_height``, ``wheelbase`` (m) and ``gravity`` (m/s^2).
    """
    try:
        with open(path, encoding="utf-8") as f:
            doc = load_yaml(f)
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}:" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise InputError(f"{path}:{where} invalid YAML: {problem}") from None
    section = doc
    # the plant's section as rcl names it for a plant in the root or in any namespace
    plant = next((k for k in PLANT_SECTIONS if isinstance(doc, dict) and k in doc), "plant")
    for key in (plant, "ros__parameters"):
        if not isinstance(section, dict) or key not in section:
            raise InputError(f"{path}: missing key '{key}' (expected /**/plant: or plant: "
                             "ros__parameters:)")
        section = section[key]
    if not isinstance(section, dict):
        raise InputError(f"{path}: 'plant.ros__parameters' must be a mapping of parameters")
    # The formulas are for one front and two rear wheels; a file without the
    # key is taken to describe that layout.
    layout = section.get("vehicle_layout", LAYOUT)
    if layout != LAYOUT:
        raise InputError(
            f"{path}: key 'plant.ros__parameters.vehicle_layout' is {layout!r}; "
            f"{PROG} computes the {LAYOUT!r} layout (one front wheel, two rear wheels)")
    values = {}
    for key, unit, strict in VEHICLE_KEYS:
        name = f"plant.ros__parameters.{key}"
        if key not in section:
            raise InputError(f"{path}: missing key '{name}' ({unit})")
        value = section[key]
        # bool is an int in Python; a flag is never a length or a mass.
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{path}: key '{name}' must be a number ({unit}), got {value!r}")
        value = float(value)
        if not math.isfinite(value) or value < 0.0 or (strict and value == 0.0):
            bound = "> 0" if strict else ">= 0"
            raise InputError(f"{path}: key '{name}' must be {bound} {unit}, got {value!r}")
        values[key] = value
    values["wheelbase"] = values["cog_to_front"] + values["cog_to_rear"]
    return values


def _slope_entry(slope: float) -> dict[str, Any]:
    return {"slope_rad": slope, "slope_deg": math.degrees(slope),
            "grade_percent": statics.grade_percent(slope)}


def _parking_entry(friction: float, veh: Mapping[str, float], braking: str,
                   facing: str) -> dict[str, Any]:
    """Gradeability of one braking case as a JSON-ready dict."""
    geometry = (veh["wheelbase"], veh["cog_to_front"], veh["cog_height"])
    tip = statics.tip_over_slope(*geometry, facing=facing)
    try:
        slope = statics.max_parking_slope(friction, *geometry, braking=braking, facing=facing)
    except ValueError:
        # The braked wheels never slide: the vehicle holds until it tips over.
        return {"slides": False, "tips_first": True, **_slope_entry(tip)}
    if slope > tip:
        return {"slides": True, "tips_first": True, **_slope_entry(tip)}
    return {"slides": True, "tips_first": False, **_slope_entry(slope)}


def _reaction_entry(veh: Mapping[str, float], slope: float) -> dict[str, Any]:
    r = statics.normal_reactions(veh["mass"], veh["wheelbase"], veh["cog_to_front"],
                                 veh["cog_height"], slope=slope, g=veh["gravity"])
    expected = veh["mass"] * veh["gravity"] * math.cos(slope)
    return {"slope_rad": slope, "slope_deg": math.degrees(slope),
            "front_N": r.front, "rear_each_N": r.rear, "sum_N": r.total,
            "m_g_cos_slope_N": expected,
            "residual_N": statics.reaction_sum_residual(r, veh["mass"], slope, veh["gravity"])}


def compute(vehicle_name: str, path: Path, veh: Mapping[str, float], slope_deg: float,
            friction: float) -> dict[str, Any]:
    """All results as one JSON-ready dict (angles in rad and deg, forces in N)."""
    slope = math.radians(slope_deg)
    try:
        at_slope = _reaction_entry(veh, slope)
    except ValueError as exc:
        raise InputError(f"--slope {slope_deg:g}: {exc}") from None
    geometry = (veh["wheelbase"], veh["cog_to_front"], veh["cog_height"])
    return {
        "vehicle": {"name": vehicle_name, "file": str(path), **veh},
        "normal_reactions": {"level": _reaction_entry(veh, 0.0), "slope": at_slope},
        "tip_over": {facing: _slope_entry(statics.tip_over_slope(*geometry, facing=facing))
                     for facing in statics.FACING},
        "gradeability": {
            "friction": friction,
            "cases": {b: {facing: _parking_entry(friction, veh, b, facing)
                          for facing in statics.FACING}
                      for b in statics.BRAKING_CASES},
        },
        "typical_friction": [
            {"key": rf.key, "surface": rf.surface, "friction": rf.friction,
             "range": [rf.low, rf.high], "source": rf.source,
             "uphill": {b: _parking_entry(rf.friction, veh, b, "uphill")
                        for b in statics.BRAKING_CASES}}
            for rf in statics.ROAD_FRICTION
        ],
    }


def _fmt_slope(entry: Mapping[str, Any]) -> str:
    mark = " (tips)" if entry["tips_first"] else ""
    return f"{entry['slope_deg']:.3f}{mark}"


def format_text(res: Mapping[str, Any]) -> str:
    """Human-readable report of :func:`compute`'s result."""
    v = res["vehicle"]
    lines = [
        f"Vehicle {v['name']} ({v['file']})",
        f"  mass {v['mass']:g} kg, wheelbase {v['wheelbase']:g} m "
        f"(CoG to front axle l1 {v['cog_to_front']:g} m, to rear axle l2 {v['cog_to_rear']:g} m), "
        f"CoG height {v['cog_height']:g} m, g {v['gravity']:g} m/s^2",
        f"  tip-over slope: facing uphill {res['tip_over']['uphill']['slope_deg']:.3f} deg "
        f"(front wheel lifts), facing downhill {res['tip_over']['downhill']['slope_deg']:.3f} deg "
        f"(rear wheels lift)",
        "",
        "Normal reactions (slope > 0: facing uphill)",
        f"  {'road':<18}{'front Wf [N]':>14}{'each rear Wr [N]':>18}{'Wf + 2 Wr [N]':>15}"
        f"{'m g cos [N]':>13}{'residual [N]':>14}",
    ]
    slope_label = f"slope {res['normal_reactions']['slope']['slope_deg']:+.2f} deg"
    for label, key in (("level", "level"), (slope_label, "slope")):
        r = res["normal_reactions"][key]
        lines.append(f"  {label:<18}{r['front_N']:>14.2f}{r['rear_each_N']:>18.2f}"
                     f"{r['sum_N']:>15.2f}{r['m_g_cos_slope_N']:>13.2f}{r['residual_N']:>14.1e}")
    g = res["gradeability"]
    lines += [
        "",
        f"Largest parking slope at friction {g['friction']:g} [deg]",
        f"  {'braking':<10}{'facing uphill':>15}{'grade [%]':>11}{'facing downhill':>17}"
        f"{'grade [%]':>11}",
    ]
    for b in statics.BRAKING_CASES:
        up, down = g["cases"][b]["uphill"], g["cases"][b]["downhill"]
        lines.append(f"  {b:<10}{_fmt_slope(up):>15}{up['grade_percent']:>11.2f}"
                     f"{_fmt_slope(down):>17}{down['grade_percent']:>11.2f}")
    lines += [
        "",
        "Largest parking slope over typical road friction, facing uphill [deg]",
        f"  {'surface':<24}{'f':>6}{'range':>12}{'rear':>14}{'front':>14}{'all':>14}",
    ]
    for row in res["typical_friction"]:
        low, high = row["range"]
        rng = f"{low:g}" if low == high else f"{low:g}-{high:g}"
        lines.append(f"  {row['surface']:<24}{row['friction']:>6g}{rng:>12}"
                     + "".join(f"{_fmt_slope(row['uphill'][b]):>14}"
                               for b in statics.BRAKING_CASES))
    lines += [
        "  (tips): the vehicle tips over before the braked wheels slide; the tip-over",
        "  slope is shown. Friction sources: see halfev_ros.model.statics.ROAD_FRICTION.",
    ]
    return "\n".join(lines)


def _nonnegative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value < 0.0:
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def _slope_deg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of degrees, got {text!r}") from None
    if not math.isfinite(value) or abs(value) >= RIGHT_ANGLE_DEG:
        raise argparse.ArgumentTypeError(f"expected degrees in (-90, 90), got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``halfev-statics`` (see ``--help``)."""
    parser = ToolParser(
        prog=PROG,
        description="Normal reactions and parking gradeability of the three-wheeler "
                    "(one front wheel, two rear wheels).")
    parser.add_argument("--vehicle", default="three_wheeler",
                        help="vehicle name (config/<name>.yaml) or path to a ROS 2 params "
                             "YAML file (default: %(default)s)")
    parser.add_argument("--slope", type=_slope_deg, default=DEFAULT_SLOPE_DEG, metavar="DEG",
                        help="road slope for the normal reactions, degrees, positive when the "
                             "vehicle faces uphill (default: %(default)s)")
    parser.add_argument("--friction", type=_nonnegative_float,
                        default=statics.PAPER_FRICTION, metavar="F",
                        help="static friction coefficient of the braked wheels "
                             "(default: %(default)s, the paper's value)")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON document instead of text")
    return parser


@quiet_broken_pipe
def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 2 usage or input error)."""
    collect_once_at_exit()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # argparse has printed usage or help already
        return exc.code if isinstance(exc.code, int) else InputError.exit_code
    try:
        path = resolve_vehicle(args.vehicle)
        veh = load_vehicle(path)
        res = compute(Path(path).stem, path, veh, args.slope, args.friction)
    except InputError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return InputError.exit_code
    print(json.dumps(res, indent=2) if args.json else format_text(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
