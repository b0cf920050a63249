"""``halfev-report``: figures, a summary table and CSV files from a halfev bag.

Usage::

    halfev-report BAG [--out DIR] [--window T0:T1] [--csv TOPICS] [--json]
                      [--namespace NS] [--no-figures] [--layout LAYOUT]

``BAG`` is a bag written by the recorder node or by the offline runner
(``halfev-sim --out DIR``, :mod:`halfev_ros.sim.bag`); both have the same
topics. The report reads the numeric topics with :func:`halfev_ros.io.bag.read_arrays`
(no ROS installation needed) and writes into ``DIR`` (default ``report``):

* PNG figures in the style of the panels of Fig. 4 of Ammari, El Majdoub and
  Giri (IFAC PapersOnLine 55-12, 2022): ``speed.png`` (vehicle speed, wheel
  speed ``r*w`` and the reference, km/h), ``slip.png``, ``torque.png`` (motor
  torque and tire torque ``Ftx*r``), ``currents.png`` (phase currents ia ib ic
  and the DC-link current), ``emf.png`` (back-EMF ea and line EMF Eab),
  ``duty.png``, ``energy.png`` (DC power; net, drawn and regenerated energy)
  and ``overview.png`` with all of them. ``--window T0:T1`` zooms every time
  axis to ``[T0, T1]`` s (e.g. ``0:0.05`` shows the six-step current shape at
  the current-loop rate). Long series are drawn as their min/max envelope per
  pixel column, so peaks stay visible.
* ``summary.json``, also printed as a table (``--json`` prints the JSON).
  It always covers the whole log, whatever ``--window`` says.
* ``--csv phase_currents,duty``: one ``<topic>.csv`` per topic with a row per
  message (``time`` in s, then ``topic`` for scalars, ``topic.label`` or
  ``topic[i]`` for arrays, as ``halfev-bag export`` names them), limited to
  ``--window`` when given. Float64, multi-array and Clock topics, plus
  JointState (``position``/``velocity``/``effort`` per joint) and BatteryState
  (``voltage``, ``current``).

Summary figures (speeds in km/h, from ``plant_state`` and ``speed_ref``; the
segments are those of the scenario stored in the bag's custom_data, or the
whole log as one segment when none is stored):

* per segment: ``mean_abs_speed_error_kmh`` and ``max_abs_speed_error_kmh`` of
  ``e = v - v_ref`` over the segment; ``settled_max_wheel_speed_error_kmh``,
  the largest ``|r*w - v_ref|`` from 1 s after the end of the ramp to the end
  of the segment; ``overshoot_kmh``, for a rising ramp ``max(0, max(v - v1))``
  and for a falling ramp ``max(0, max(v1 - v))`` over the segment, with ``v1``
  the ramp's final speed (``null`` for hold and cycle segments); ``peak_slip``
  (largest ``|slip|``) and ``energy_net_Wh`` (DC energy over the segment);
* peaks over the log: ``|slip|``, pair current, DC-link current, motor torque
  and, when the log has ``phase_currents``, the largest ``|ia|, |ib|, |ic|``
  over the current-loop samples present (``current_loop_coverage_s`` says how
  much sim time they cover);
* energy: with ``P`` the ``dc_power`` column of ``plant_state`` (W, positive
  when the inverter draws from the bus), drawn ``= int max(P, 0) dt``,
  regenerated ``= int max(-P, 0) dt`` and net ``= int P dt``, trapezoidal over
  the log times of ``plant_state``; ``Wh_per_km`` = net Wh over the distance
  travelled (``position`` column, km);
* efficiency: ``traction_efficiency = int Te*w dt / int P dt``, both integrals
  over the traction samples only (``P > 0`` and ``Te*w > 0``: the motor drives
  the wheel from the bus), i.e. the mean ratio of mechanical power at the
  wheel to DC power, energy-weighted; ``regeneration_efficiency = int -P dt /
  int -Te*w dt`` over the braking samples (``P < 0`` and ``Te*w < 0``).
  ``null`` when there is no such sample.

Vehicle layouts (``plant.vehicle_layout`` of the parameters stored in the bag,
custom_data ``halfev.params_yaml``; without it ``three_wheeler`` when
``plant_state`` has the per-wheel labels, else ``half_ev``; ``--layout``
overrides). ``half_ev`` gives the figures and summary above. The others:

* ``three_wheeler`` (paper 2's car, Sateesh et al. 2017): the same figures and
  summary, with the speed panel adding the front wheel ``r*w_f``, ``slip.png``
  per wheel and ``torque.png`` with the carrier torque ``G*Te``, the rear tire
  torque and the shaft torque ``Te``; plus paper 2's set ``tire_forces.png``
  (longitudinal force per wheel, N), ``normal_loads.png`` (vertical force per
  wheel, N), ``velocity.png`` (m/s, km/h on the right) and ``wheel_rpm.png``,
  and ``paper2.png`` with these four. Every panel shades the inclined
  segments and names each segment with its road and slope along its top. The
  summary adds ``layout``, per segment ``wheels.<front|rear_left|rear_right>``
  (``mean_normal_load_N``, ``min_normal_load_N``, ``mean_tire_force_N``,
  ``peak_abs_tire_force_N``, ``peak_abs_slip``, ``max_wheel_rpm``) and, over
  the log, ``peak_wheel_rpm``, ``peak_abs_tire_force_N``, ``min_normal_load_N``
  (per wheel), ``peak_motor_speed_rpm`` and ``peak_motor_shaft_torque_Nm``.
* ``motor_bench`` (paper 2's drive on a test bench, its Fig. 6 and Fig. 11):
  ``speed.png`` (rotor speed ``w`` and its reference ``plant_state.wheel_speed``
  and ``speed_ref / r``, rad/s with rpm on the right, the settling band and
  time), ``torque.png`` (``Te`` as sampled and its 20 ms running mean, the load
  torque ``T_L`` of the scenario segments' ``load_torque`` and ``T_L + B*w``),
  ``currents.png``, ``emf.png``, ``duty.png``, ``energy.png``, ``paper2.png``
  (speed, torque, currents, EMF) and ``overview.png`` (adds the pair current
  and its reference). Summary per segment, speeds in rad/s: ``speed_step_rad_s``
  (the segment's final reference minus the previous one, or the initial speed),
  ``settling_time_s`` (from the segment start until ``|w - w1|`` stays within
  ``settling_band_rad_s`` = 2 % of the step, or 2 % of ``w1`` when the
  reference does not change, e.g. a load step; 0.0 when never outside, ``null``
  when outside at the end), ``overshoot_rad_s`` and ``overshoot_pct`` (past
  ``w1`` in the step's direction, in % of the step; ``null`` without a step),
  ``max_abs_speed_error_rad_s`` (against the logged reference),
  ``steady_speed_rad_s`` and ``steady_torque_Nm`` (means over the last 0.5 s
  of the segment), ``expected_torque_Nm = load_torque_Nm + B*steady_speed``
  with ``B`` = the stored ``viscous_friction`` (``viscous_friction_Nms``),
  ``steady_torque_error_Nm``, ``peak_motor_torque_Nm`` and ``energy_net_Wh``;
  over the log: peaks of speed (rad/s, rpm), pair, phase and DC currents and
  torque, DC energy and the two efficiencies as above. Distance, slip and
  km/h speed errors are left out (no vehicle on a bench).

Exit status: 0 on success, 2 for a bad command line or a bag that is missing,
not a bag, truncated (run ``halfev-bag recover BAG``), lacks ``plant_state`` or
lacks the ``plant_state`` labels of its layout.
"""

import argparse
import json
import math
import os
import sys

import numpy as np
import yaml

from halfev_ros.errors import UserError
from halfev_ros.io import bag

KMH = 3.6
DEFAULT_OUT = "report"
PARAMS_KEY = "halfev.params_yaml"   # written by halfev_ros.sim.bag
SETTLE_S = 1.0                      # s after a ramp before the settled error counts
MAX_POINTS = 6000                   # points per drawn line before drawing the envelope
FIGURES = ("speed", "slip", "torque", "currents", "emf", "duty", "energy")
LAYOUTS = ("half_ev", "three_wheeler", "motor_bench")
# three_wheeler: plant_state label suffix and legend name of each wheel
WHEELS_3W = (("front", "front wheel"), ("rear_left", "rear left wheel"),
             ("rear_right", "rear right wheel"))
RPM = 30.0 / math.pi                # rpm per rad/s
SETTLE_BAND = 0.02                  # motor bench: settling band, fraction of the speed step
STEADY_S = 0.5                      # motor bench: steady-state window, last s of a segment
TORQUE_MEAN_S = 0.02                # motor bench: running-mean window of the drawn torque, s


class ReportError(UserError):
    """A user error (bad bag, bad option); the message says what and how to fix it."""


# --------------------------------------------------------------------------
# Progress on a terminal
# --------------------------------------------------------------------------

class Progress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    def __init__(self, total, stream=None, enabled=None):
        self.stream = stream or sys.stderr
        self.enabled = (self.stream.isatty() if enabled is None else enabled)
        self.total = max(int(total), 1)
        self.done = 0

    def step(self, text):
        """Count one step done and show ``text`` as the current stage."""
        self.done = min(self.done + 1, self.total)
        if self.enabled:
            width = 24
            filled = int(width * self.done / self.total)
            self.stream.write(f"\rhalfev-report [{'#' * filled}{'.' * (width - filled)}] "
                              f"{100 * self.done // self.total:3d}% {text[:40]:<40}")
            self.stream.flush()

    def close(self):
        if self.enabled:
            self.stream.write("\r" + " " * 90 + "\r")
            self.stream.flush()


# --------------------------------------------------------------------------
# Opening the bag
# --------------------------------------------------------------------------

def check_bag(path):
    """The bag's MCAP file path; :class:`ReportError` if it is missing, not a bag or truncated."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise ReportError(f"bag {path!r}: no such file or directory")
    try:
        mcap = bag.mcap_path(path)
    except bag.BagError as exc:
        raise ReportError(f"{exc}; expected a bag directory (metadata.yaml and a .mcap file) "
                          "or an .mcap file") from None
    with open(mcap, "rb") as f:
        head = f.read(len(bag.MAGIC))
        f.seek(0, os.SEEK_END)
        size = f.tell()
        tail = b""
        if size >= 2 * len(bag.MAGIC):
            f.seek(-len(bag.MAGIC), os.SEEK_END)
            tail = f.read()
    if head != bag.MAGIC:
        raise ReportError(f"{mcap!r} is not an MCAP file (wrong magic bytes); "
                          "expected a rosbag2 bag in MCAP storage")
    if tail != bag.MAGIC:
        raise ReportError(f"{mcap!r} is truncated (the writer did not finish, e.g. a killed "
                          f"recording); make it readable with: halfev-bag recover {path}")
    return mcap


class Topics:
    """Finds a contract topic (``plant_state``) among the bag's topics (``/car1/plant_state``)."""

    def __init__(self, types, namespace=None):
        self.types = dict(types)
        self.namespace = (namespace or "").rstrip("/")

    def find(self, name, required=False):
        """Full name of topic ``name`` (relative or absolute), or ``None`` if absent."""
        if name.startswith("/") and name in self.types:
            return name
        base = name.strip("/")
        for candidate in (f"{self.namespace}/{base}" if self.namespace else None, "/" + base):
            if candidate in self.types:
                return candidate
        hits = sorted(t for t in self.types if t.endswith("/" + base))
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise ReportError(f"topic {name!r} is in several namespaces ({', '.join(hits)}); "
                              "choose one with --namespace")
        if required:
            raise ReportError(f"the bag has no {name!r} topic (needed for the report); "
                              f"its topics: {', '.join(sorted(self.types)) or 'none'}")
        return None


# --------------------------------------------------------------------------
# The log as arrays
# --------------------------------------------------------------------------

class Log:
    """The report's view of a bag: plant state, references and current-loop series.

    Times are s (log time = sim time). ``state[label]`` are the ``plant_state``
    columns at times ``t``; ``speed_ref`` and ``current_ref`` are sampled at
    ``t`` (latest value at or before). ``fast`` maps ``phase_currents`` and
    ``duty`` to ``(time, values)`` when the bag has them.
    """

    def __init__(self, path, namespace=None, progress=None, layout=None):
        self.path = os.fspath(path)
        step = progress.step if progress else (lambda text: None)
        check_bag(self.path)
        self.custom = bag.custom_data(self.path)
        types = bag.topic_types(self.path)
        ns = namespace if namespace is not None else self.custom.get("halfev.namespace")
        self.topics = Topics(types, ns)
        ps = self.topics.find("plant_state", required=True)
        step(f"reading {ps}")
        a = bag.read_arrays(self.path, ps)
        if not len(a.time_ns):
            raise ReportError(f"topic {ps!r} holds no messages; nothing to report")
        labels = a.labels if len(a.labels) == a.data.shape[1] else ()
        missing = [x for x in ("vehicle_speed", "wheel_speed", "dc_power") if x not in labels]
        if missing:
            raise ReportError(f"{ps!r} has no {', '.join(missing)} label(s); expected the "
                              f"labels of contract.PLANT_STATE_LABELS, got {list(labels)}")
        self.t = a.time
        self.state = {label: a.data[:, i] for i, label in enumerate(labels)}
        self.speed_ref = self._at_state_times("speed_ref", step)
        self.current_ref = self._at_state_times("current_ref", step)
        self.fast = {}
        for name in ("phase_currents", "duty"):
            topic = self.topics.find(name)
            if topic is None:
                continue
            step(f"reading {topic}")
            arr = bag.read_arrays(self.path, topic)
            if len(arr.time_ns):
                self.fast[name] = (arr.time, arr.data)
        self.scenario_name = self.custom.get(bag.SCENARIO_NAME_KEY, "")
        self.warnings = []
        self.scenario = self._scenario()
        self.wheel_radius = self._wheel_radius()
        self.layout = self._layout(layout)
        self.viscous_friction = None
        if self.layout == "motor_bench":
            b = self.plant_param("viscous_friction")
            if isinstance(b, (int, float)) and not isinstance(b, bool) and b >= 0:
                self.viscous_friction = float(b)
            else:
                self.warnings.append("the bag stores no viscous_friction (plant parameter B); "
                                     "the expected steady torque T_load + B*w is left out")
            if self.scenario is None:
                self.warnings.append("the bag stores no scenario; the load torque is unknown "
                                     "and left out of the torque figure and summary")

    def _at_state_times(self, name, step):
        topic = self.topics.find(name)
        if topic is None:
            return None
        step(f"reading {topic}")
        arr = bag.read_arrays(self.path, topic)
        if not len(arr.time_ns):
            return None
        idx = np.searchsorted(arr.time_ns, np.round(self.t * 1e9).astype(np.int64), side="right")
        out = np.full(self.t.shape, np.nan)
        ok = idx > 0
        out[ok] = np.asarray(arr.data, dtype=np.float64).reshape(-1)[idx[ok] - 1]
        return out

    def _scenario(self):
        text = self.custom.get(bag.SCENARIO_TEXT_KEY, "")
        if not text:
            return None
        from halfev_ros.config.params import ConfigError
        from halfev_ros.config.scenario import Scenario
        try:
            data = yaml.safe_load(text)
            return Scenario(data, source=f"{self.path}: custom_data {bag.SCENARIO_TEXT_KEY}",
                            text=text)
        except (yaml.YAMLError, ConfigError) as exc:
            self.warnings.append(f"stored scenario not usable ({exc}); "
                                 "the whole log is one segment")
            return None

    def _wheel_radius(self):
        """r_eff [m] from the stored parameters (params YAML, else the scenario+params text)."""
        sources = []
        for key in (PARAMS_KEY, bag.SCENARIO_TEXT_KEY):
            try:
                data = yaml.safe_load(self.custom.get(key, "") or "null")
            except yaml.YAMLError:
                continue
            if isinstance(data, dict):
                sources.append(data)
        for data in sources:
            for section in ("plant", "/**"):
                values = (data.get(section) or {})
                values = values.get("ros__parameters", {}) if isinstance(values, dict) else {}
                r = values.get("wheel_radius") if isinstance(values, dict) else None
                if isinstance(r, (int, float)) and not isinstance(r, bool) and r > 0:
                    return float(r)
        from halfev_ros.config.params import SHARED
        r = SHARED["wheel_radius"].default
        self.warnings.append(f"the bag stores no wheel_radius; using the default {r} m for r*w")
        return r

    def _stored_sections(self):
        """Parameter mappings stored in the bag: the params YAML first, then the scenario text."""
        out = []
        for key in (PARAMS_KEY, bag.SCENARIO_TEXT_KEY):
            try:
                data = yaml.safe_load(self.custom.get(key, "") or "null")
            except yaml.YAMLError:
                continue
            if not isinstance(data, dict):
                continue
            for section in ("plant", "/**"):
                values = data.get(section) or {}
                values = values.get("ros__parameters", {}) if isinstance(values, dict) else {}
                if isinstance(values, dict):
                    out.append(values)
        return out

    def plant_param(self, name):
        """A plant parameter stored in the bag (``plant`` or ``/**`` section), or ``None``."""
        for values in self._stored_sections():
            if values.get(name) is not None:
                return values[name]
        return None

    def _layout(self, override):
        """The vehicle layout: ``override``, else the stored ``vehicle_layout``, else guessed
        from the ``plant_state`` labels (per-wheel labels: three_wheeler; otherwise half_ev)."""
        wheel_labels = [f"{q}_{w}" for w, _ in WHEELS_3W
                        for q in ("tire_force", "wheel_rpm", "wheel_speed")]
        wheel_labels += ["normal_load_front", "normal_load_rear_left", "normal_load_rear_right"]
        has_wheels = all(x in self.state for x in wheel_labels)
        if override is not None:
            layout, where = override, "--layout"
        else:
            layout, where = self.plant_param("vehicle_layout"), "the stored plant.vehicle_layout"
            if layout is None:
                return "three_wheeler" if has_wheels else "half_ev"
        if layout not in LAYOUTS:
            if override is not None:
                raise ReportError(f"--layout {layout!r}: expected one of {', '.join(LAYOUTS)}")
            self.warnings.append(f"{where} {layout!r} is not one of {', '.join(LAYOUTS)}; "
                                 "reporting as half_ev")
            return "three_wheeler" if has_wheels else "half_ev"
        if layout == "three_wheeler" and not has_wheels:
            missing = [x for x in wheel_labels if x not in self.state]
            raise ReportError(f"{where} is three_wheeler but plant_state has no "
                              f"{', '.join(missing)} label(s); expected the per-wheel labels of "
                              "halfev_ros.model.plant.system.THREE_WHEELER_STATE")
        return layout

    def load_torque(self):
        """Load torque [N m] of the scenario segment at each ``t`` (motor bench), or ``None``
        without a stored scenario."""
        if self.scenario is None:
            return None
        segs = self.scenario.segments
        starts = np.array([s.start for s in segs])
        idx = np.clip(np.searchsorted(starts, self.t, side="right") - 1, 0, len(segs) - 1)
        return np.array([s.load_torque for s in segs])[idx]

    def column(self, label):
        """A ``plant_state`` column by label; :class:`ReportError` if the bag lacks it."""
        try:
            return self.state[label]
        except KeyError:
            raise ReportError(f"plant_state has no {label!r} label; labels: "
                              f"{', '.join(self.state)}") from None

    def segments(self):
        """``(name, start, end, kind, v0, v1, ramp_time, road, slope_deg)`` per segment
        (times in s, speeds in m/s, slope in degrees)."""
        if self.scenario is None:
            return [("whole log", float(self.t[0]), float(self.t[-1]) + 1e-9, "log", math.nan,
                     math.nan, 0.0, "", math.nan)]
        return [(s.name, s.start, s.start + s.duration, s.kind, s.v0, s.v1,
                 s.ramp_time if s.kind == "ramp" else 0.0, s.road, math.degrees(s.slope))
                for s in self.scenario.segments]


def open_log(path, namespace=None, progress=None, layout=None):
    """:class:`Log` of ``path``; any failure to decode it becomes a :class:`ReportError`.

    ``layout`` (half_ev, three_wheeler, motor_bench) overrides the layout stored in the bag.
    """
    try:
        return Log(path, namespace, progress, layout)
    except (ReportError, bag.BagError):
        raise
    except Exception as exc:  # noqa: BLE001 - corrupt data can fail in any decoder
        raise ReportError(f"bag {os.fspath(path)!r} cannot be read ({type(exc).__name__}: "
                          f"{exc}); if it comes from a killed recording, try: "
                          f"halfev-bag recover {os.fspath(path)}") from None


# --------------------------------------------------------------------------
# Summary
# --------------------------------------------------------------------------

def integrate(y, t):
    """Trapezoidal integral of samples ``y`` at times ``t`` (any spacing)."""
    y = np.asarray(y, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if y.size < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _max_abs(x):
    x = np.asarray(x)
    return float(np.max(np.abs(x))) if x.size else None


def _finite(x):
    """JSON-safe float: ``None`` for NaN/inf."""
    return float(x) if x is not None and math.isfinite(x) else None


def summarize(log):
    """The summary dict of ``log`` (see the module docstring for each figure); its keys
    depend on ``log.layout``."""
    if log.layout == "motor_bench":
        return summarize_bench(log)
    out = _summarize_vehicle(log)
    if log.layout == "three_wheeler":
        _add_three_wheeler(log, out)
    return out


def _summarize_vehicle(log):
    """Summary of a vehicle log (half_ev, and the common part of three_wheeler)."""
    t = log.t
    v = log.column("vehicle_speed")
    vw = log.column("wheel_speed") * log.wheel_radius
    slip = log.column("slip")
    p_dc = log.column("dc_power")
    te = log.column("motor_torque")
    p_mech = te * log.column("wheel_speed")
    ref = log.speed_ref
    segments = []
    for name, start, end, kind, v0, v1, ramp_time, road, slope_deg in log.segments():
        m = (t >= start) & (t < end)
        if not m.any():
            continue
        item = {"name": name, "start_s": start, "end_s": end, "kind": kind, "road": road,
                "slope_deg": _finite(slope_deg)}
        if ref is not None:
            err = (v[m] - ref[m]) * KMH
            settled = m & (t >= start + ramp_time + SETTLE_S)
            err_w = (vw[settled] - ref[settled]) * KMH
            item["mean_abs_speed_error_kmh"] = _finite(float(np.nanmean(np.abs(err))))
            item["max_abs_speed_error_kmh"] = _finite(float(np.nanmax(np.abs(err))))
            item["settled_max_wheel_speed_error_kmh"] = (
                _finite(float(np.nanmax(np.abs(err_w)))) if err_w.size else None)
        overshoot = None
        if kind == "ramp" and v1 > v0:
            overshoot = max(0.0, float(np.max(v[m] - v1)) * KMH)
        elif kind == "ramp" and v1 < v0:
            overshoot = max(0.0, float(np.max(v1 - v[m])) * KMH)
        item["overshoot_kmh"] = overshoot
        item["peak_slip"] = _max_abs(slip[m])
        item["energy_net_Wh"] = integrate(p_dc[m], t[m]) / 3600.0
        segments.append(item)
    position = log.state.get("position")
    distance = float(position[-1] - position[0]) if position is not None else None
    drawn = integrate(np.maximum(p_dc, 0.0), t)
    regen = integrate(np.maximum(-p_dc, 0.0), t)
    net = integrate(p_dc, t)
    traction = (p_dc > 0) & (p_mech > 0)
    braking = (p_dc < 0) & (p_mech < 0)
    e_trac_dc = integrate(np.where(traction, p_dc, 0.0), t)
    e_trac_mech = integrate(np.where(traction, p_mech, 0.0), t)
    e_brake_dc = integrate(np.where(braking, -p_dc, 0.0), t)
    e_brake_mech = integrate(np.where(braking, -p_mech, 0.0), t)
    out = {
        "bag": log.path,
        "scenario": log.scenario_name or None,
        "source": log.custom.get("halfev.source") or None,
        "start_s": float(t[0]),
        "end_s": float(t[-1]),
        "speed_loop_samples": int(t.size),
        "wheel_radius_m": log.wheel_radius,
        "distance_m": distance,
        "segments": segments,
        "peak_slip": _max_abs(slip),
        "peak_pair_current_A": _max_abs(log.column("pair_current")),
        "peak_dc_current_A": _max_abs(log.column("dc_current")),
        "peak_motor_torque_Nm": _max_abs(te),
        "peak_phase_current_A": None,
        "current_loop_samples": 0,
        "current_loop_coverage_s": 0.0,
        "energy_drawn_Wh": drawn / 3600.0,
        "energy_regenerated_Wh": regen / 3600.0,
        "energy_net_Wh": net / 3600.0,
        "Wh_per_km": (net / 3600.0) / (distance / 1000.0) if distance and distance > 0 else None,
        "traction_efficiency": e_trac_mech / e_trac_dc if e_trac_dc > 0 else None,
        "regeneration_efficiency": e_brake_dc / e_brake_mech if e_brake_mech > 0 else None,
    }
    if "phase_currents" in log.fast:
        tc, ic = log.fast["phase_currents"]
        out["peak_phase_current_A"] = _max_abs(ic)
        out["current_loop_samples"] = int(tc.size)
        out["current_loop_coverage_s"] = _coverage(tc)
    return out


def _add_three_wheeler(log, out):
    """Per-wheel figures of a three_wheeler log, added to the vehicle summary ``out``."""
    t = log.t
    by_name = {g["name"]: g for g in out["segments"]}
    for name, start, end, *_ in log.segments():
        g = by_name.get(name)
        m = (t >= start) & (t < end)
        if g is None or not m.any():
            continue
        g["wheels"] = {
            w: {"mean_normal_load_N": float(np.mean(_normal_load(log, w)[m])),
                "min_normal_load_N": float(np.min(_normal_load(log, w)[m])),
                "mean_tire_force_N": float(np.mean(log.column(f"tire_force_{w}")[m])),
                "peak_abs_tire_force_N": _max_abs(log.column(f"tire_force_{w}")[m]),
                "peak_abs_slip": _max_abs(log.column(f"slip_{w}")[m]),
                "max_wheel_rpm": float(np.max(log.column(f"wheel_rpm_{w}")[m]))}
            for w, _ in WHEELS_3W}
    out["layout"] = "three_wheeler"
    out["peak_wheel_rpm"] = {w: _max_abs(log.column(f"wheel_rpm_{w}")) for w, _ in WHEELS_3W}
    out["peak_abs_tire_force_N"] = {w: _max_abs(log.column(f"tire_force_{w}"))
                                    for w, _ in WHEELS_3W}
    out["min_normal_load_N"] = {w: float(np.min(_normal_load(log, w))) for w, _ in WHEELS_3W}
    if "motor_speed" in log.state:
        out["peak_motor_speed_rpm"] = _max_abs(log.column("motor_speed")) * RPM
    if "motor_shaft_torque" in log.state:
        out["peak_motor_shaft_torque_Nm"] = _max_abs(log.column("motor_shaft_torque"))


def _normal_load(log, wheel):
    """Normal load [N] of one three_wheeler wheel (the front one is ``normal_load_front``)."""
    return log.column("normal_load_front" if wheel == "front" else f"normal_load_{wheel}")


def settling_time(t, w, target, band, start):
    """Time [s] from ``start`` to the first sample of ``(t, w)`` after which
    ``abs(w - target) <= band`` holds to the last sample; 0.0 when it holds throughout,
    ``None`` when the last sample is outside the band."""
    outside = np.abs(np.asarray(w) - target) > band
    if not outside.any():
        return 0.0
    if outside[-1]:
        return None
    k = int(np.flatnonzero(outside)[-1]) + 1
    return float(t[k] - start)


def bench_segments(log):
    """Step-response figures per scenario segment of a motor-bench log (see the module
    docstring); a list of dicts, speeds in rad/s, torques in N m."""
    t = log.t
    w = log.column("wheel_speed")
    te = log.column("motor_torque")
    p_dc = log.column("dc_power")
    r = log.wheel_radius
    w_ref = log.speed_ref / r if log.speed_ref is not None else None
    if log.scenario is None:
        segs = [("whole log", float(t[0]), float(t[-1]) + 1e-9, "log", math.nan, math.nan, None)]
        w_before = math.nan
    else:
        segs = [(s.name, s.start, s.start + s.duration, s.kind, s.v0 / r, s.v1 / r,
                 s.load_torque) for s in log.scenario.segments]
        w_before = log.scenario.initial_speed / r
    out = []
    for name, start, end, kind, w0, w1, load in segs:
        m = (t >= start) & (t < end)
        prev, w_before = w_before, w1
        if not m.any():
            continue
        ts, ws, tes = t[m], w[m], te[m]
        item = {"name": name, "start_s": start, "end_s": end, "kind": kind,
                "load_torque_Nm": load, "speed_ref_rad_s": _finite(w1),
                "speed_step_rad_s": None, "settling_band_rad_s": None, "settling_time_s": None,
                "overshoot_rad_s": None, "overshoot_pct": None}
        if w_ref is not None:
            item["max_abs_speed_error_rad_s"] = _finite(float(np.nanmax(np.abs(ws - w_ref[m]))))
        if kind in ("hold", "ramp") and math.isfinite(w1):
            step = w1 - prev if math.isfinite(prev) else 0.0
            # a segment without a speed step (a load step): recovery into 2 % of the speed
            band = SETTLE_BAND * (abs(step) if abs(step) > 1e-9 else abs(w1))
            item["speed_step_rad_s"] = step
            item["settling_band_rad_s"] = band
            if band > 0:
                item["settling_time_s"] = settling_time(ts, ws, w1, band, start)
            if step > 1e-9:
                item["overshoot_rad_s"] = max(0.0, float(np.max(ws - w1)))
            elif step < -1e-9:
                item["overshoot_rad_s"] = max(0.0, float(np.max(w1 - ws)))
            if item["overshoot_rad_s"] is not None:
                item["overshoot_pct"] = 100.0 * item["overshoot_rad_s"] / abs(step)
        # the last STEADY_S of the segment, the sample STEADY_S before the end included
        steady = ts >= ts[-1] - STEADY_S - 1e-9
        w_ss = float(np.mean(ws[steady]))
        item["steady_from_s"] = float(ts[steady][0])
        item["steady_speed_rad_s"] = w_ss
        item["steady_torque_Nm"] = float(np.mean(tes[steady]))
        expected = None
        if load is not None and log.viscous_friction is not None:
            expected = load + log.viscous_friction * w_ss
        item["expected_torque_Nm"] = expected
        item["steady_torque_error_Nm"] = (item["steady_torque_Nm"] - expected
                                          if expected is not None else None)
        item["peak_motor_torque_Nm"] = _max_abs(tes)
        item["energy_net_Wh"] = integrate(p_dc[m], ts) / 3600.0
        out.append(item)
    return out


def summarize_bench(log):
    """Summary of a motor-bench log: step response, torques, currents and energy."""
    t = log.t
    w = log.column("wheel_speed")
    p_dc = log.column("dc_power")
    p_mech = log.column("motor_torque") * w
    drive = (p_dc > 0) & (p_mech > 0)
    brake = (p_dc < 0) & (p_mech < 0)
    e_drive_dc = integrate(np.where(drive, p_dc, 0.0), t)
    e_brake_mech = integrate(np.where(brake, -p_mech, 0.0), t)
    out = {
        "bag": log.path,
        "scenario": log.scenario_name or None,
        "source": log.custom.get("halfev.source") or None,
        "layout": "motor_bench",
        "start_s": float(t[0]),
        "end_s": float(t[-1]),
        "speed_loop_samples": int(t.size),
        "wheel_radius_m": log.wheel_radius,
        "viscous_friction_Nms": log.viscous_friction,
        "segments": bench_segments(log),
        "peak_speed_rad_s": _max_abs(w),
        "peak_speed_rpm": _max_abs(w) * RPM,
        "peak_pair_current_A": _max_abs(log.column("pair_current")),
        "peak_dc_current_A": _max_abs(log.column("dc_current")),
        "peak_motor_torque_Nm": _max_abs(log.column("motor_torque")),
        "peak_phase_current_A": None,
        "current_loop_samples": 0,
        "current_loop_coverage_s": 0.0,
        "energy_drawn_Wh": integrate(np.maximum(p_dc, 0.0), t) / 3600.0,
        "energy_regenerated_Wh": integrate(np.maximum(-p_dc, 0.0), t) / 3600.0,
        "energy_net_Wh": integrate(p_dc, t) / 3600.0,
        "traction_efficiency": (integrate(np.where(drive, p_mech, 0.0), t) / e_drive_dc
                                if e_drive_dc > 0 else None),
        "regeneration_efficiency": (integrate(np.where(brake, -p_dc, 0.0), t) / e_brake_mech
                                    if e_brake_mech > 0 else None),
    }
    if "phase_currents" in log.fast:
        tc, ic = log.fast["phase_currents"]
        out["peak_phase_current_A"] = _max_abs(ic)
        out["current_loop_samples"] = int(tc.size)
        out["current_loop_coverage_s"] = _coverage(tc)
    return out


def _coverage(t):
    """Sim time covered by samples ``t`` [s]: sum of the sample steps, gaps left out."""
    if t.size < 2:
        return 0.0
    dt = np.diff(t)
    step = float(np.median(dt))
    return float(np.sum(dt[dt <= 1.5 * step]) + step)


def _fmt(x, spec):
    return "-" if x is None else format(x, spec)


def format_summary(s):
    """The summary dict as a text table."""
    if s.get("layout") == "motor_bench":
        return _format_bench(s)
    dist = s["distance_m"]
    lines = [f"{s['bag']}: scenario {s['scenario'] or '(none stored)'}"
             + (f", source {s['source']}" if s["source"] else ""),
             f"log {s['start_s']:.3f}-{s['end_s']:.3f} s, {s['speed_loop_samples']} plant_state "
             f"samples, distance {_fmt(dist and dist / 1000.0, '.3f')} km, current-loop data "
             f"{s['current_loop_coverage_s']:.3f} s ({s['current_loop_samples']} samples)",
             f"{'segment':<18} {'road':<5} {'slope':>5} {'mean|e|':>8} {'max|e|':>8} "
             f"{'settled':>8} {'oversh':>7} {'slip':>7} {'E [Wh]':>8}"]
    for g in s["segments"]:
        lines.append(
            f"{g['name'][:18]:<18} {g['road'][:5]:<5} {_fmt(g['slope_deg'], '5.1f'):>5} "
            f"{_fmt(g.get('mean_abs_speed_error_kmh'), '8.3f'):>8} "
            f"{_fmt(g.get('max_abs_speed_error_kmh'), '8.3f'):>8} "
            f"{_fmt(g.get('settled_max_wheel_speed_error_kmh'), '8.3f'):>8} "
            f"{_fmt(g['overshoot_kmh'], '7.3f'):>7} {_fmt(g['peak_slip'], '7.4f'):>7} "
            f"{g['energy_net_Wh']:8.2f}")
    lines.append(f"(speed errors in km/h; 'settled' = |r*w - v_ref| from {SETTLE_S:g} s after "
                 "the ramp; overshoot past the ramp's final speed)")
    lines.append(f"peaks: slip {_fmt(s['peak_slip'], '.4f')}, pair current "
                 f"{_fmt(s['peak_pair_current_A'], '.1f')} A, phase current "
                 f"{_fmt(s['peak_phase_current_A'], '.1f')} A, DC current "
                 f"{_fmt(s['peak_dc_current_A'], '.1f')} A, motor torque "
                 f"{_fmt(s['peak_motor_torque_Nm'], '.1f')} N m")
    lines.append(f"energy: drawn {s['energy_drawn_Wh']:.2f} Wh, regenerated "
                 f"{s['energy_regenerated_Wh']:.2f} Wh, net {s['energy_net_Wh']:.2f} Wh, "
                 f"{_fmt(s['Wh_per_km'], '.1f')} Wh/km")
    lines.append(f"efficiency (wheel Te*w over DC power): traction "
                 f"{_fmt(s['traction_efficiency'], '.3f')}, regeneration "
                 f"{_fmt(s['regeneration_efficiency'], '.3f')}")
    if s.get("layout") == "three_wheeler":
        lines += _format_three_wheeler(s)
    return "\n".join(lines)


def _format_three_wheeler(s):
    names = [w for w, _ in WHEELS_3W]
    lines = [f"{'segment (F RL RR)':<18} {'mean Fz [N]':>20} {'mean Fx [N]':>20} "
             f"{'max rpm':>17}"]
    for g in s["segments"]:
        wh = g.get("wheels")
        if not wh:
            continue
        fz = " ".join(f"{wh[w]['mean_normal_load_N']:6.0f}" for w in names)
        fx = " ".join(f"{wh[w]['mean_tire_force_N']:6.1f}" for w in names)
        rpm = " ".join(f"{wh[w]['max_wheel_rpm']:5.0f}" for w in names)
        lines.append(f"{g['name'][:18]:<18} {fz:>20} {fx:>20} {rpm:>17}")
    lines.append("peaks: wheel rpm " + ", ".join(
        f"{w} {_fmt(s['peak_wheel_rpm'][w], '.0f')}" for w in names)
        + f"; motor {_fmt(s.get('peak_motor_speed_rpm'), '.0f')} rpm, shaft torque "
        f"{_fmt(s.get('peak_motor_shaft_torque_Nm'), '.1f')} N m")
    return lines


def _format_bench(s):
    b = s["viscous_friction_Nms"]
    lines = [f"{s['bag']}: scenario {s['scenario'] or '(none stored)'}"
             + (f", source {s['source']}" if s["source"] else "") + ", layout motor_bench",
             f"log {s['start_s']:.3f}-{s['end_s']:.3f} s, {s['speed_loop_samples']} plant_state "
             f"samples, current-loop data {s['current_loop_coverage_s']:.3f} s "
             f"({s['current_loop_samples']} samples), B = {_fmt(b, 'g')} N m s/rad",
             f"{'segment':<14} {'w_ref':>7} {'step':>7} {'settle':>7} {'oversh':>6} "
             f"{'max|e|':>7} {'T_load':>6} {'T_ss':>7} {'TL+Bw':>7} {'T_peak':>6}"]
    for g in s["segments"]:
        lines.append(
            f"{g['name'][:14]:<14} {_fmt(g['speed_ref_rad_s'], '7.1f'):>7} "
            f"{_fmt(g['speed_step_rad_s'], '7.1f'):>7} {_fmt(g['settling_time_s'], '7.3f'):>7} "
            f"{_fmt(g['overshoot_pct'], '6.2f'):>6} "
            f"{_fmt(g.get('max_abs_speed_error_rad_s'), '7.2f'):>7} "
            f"{_fmt(g['load_torque_Nm'], '6.2f'):>6} {g['steady_torque_Nm']:7.3f} "
            f"{_fmt(g['expected_torque_Nm'], '7.3f'):>7} "
            f"{_fmt(g['peak_motor_torque_Nm'], '6.1f'):>6}")
    lines.append(f"(speeds in rad/s; 'settle' = s from the segment start until the speed stays "
                 f"within {100 * SETTLE_BAND:g} % of the step (of the speed for a load step); "
                 f"overshoot in % of the step; T_ss = mean torque over the last {STEADY_S:g} s, "
                 "N m)")
    lines.append(f"peaks: speed {_fmt(s['peak_speed_rad_s'], '.1f')} rad/s "
                 f"({_fmt(s['peak_speed_rpm'], '.0f')} rpm), pair current "
                 f"{_fmt(s['peak_pair_current_A'], '.1f')} A, phase current "
                 f"{_fmt(s['peak_phase_current_A'], '.1f')} A, DC current "
                 f"{_fmt(s['peak_dc_current_A'], '.1f')} A, torque "
                 f"{_fmt(s['peak_motor_torque_Nm'], '.1f')} N m")
    lines.append(f"energy: drawn {s['energy_drawn_Wh']:.3f} Wh, regenerated "
                 f"{s['energy_regenerated_Wh']:.3f} Wh, net {s['energy_net_Wh']:.3f} Wh; "
                 f"efficiency Te*w over DC power: driving "
                 f"{_fmt(s['traction_efficiency'], '.3f')}, braking "
                 f"{_fmt(s['regeneration_efficiency'], '.3f')}")
    return "\n".join(lines)


# --------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------

def _window_slice(t, window):
    """Index slice of sorted ``t`` covering ``window`` plus one sample either side."""
    if window is None:
        return slice(0, t.size)
    i0 = max(int(np.searchsorted(t, window[0], side="left")) - 1, 0)
    i1 = min(int(np.searchsorted(t, window[1], side="right")) + 1, t.size)
    return slice(i0, i1)


def _pieces(t):
    """Slices of ``t`` split at gaps longer than ten typical steps (e.g. between the
    full-rate windows of a sample log)."""
    if t.size < 3:
        return [slice(0, t.size)]
    dt = np.diff(t)
    cut = np.flatnonzero(dt > 10.0 * np.median(dt)) + 1
    edges = [0, *cut.tolist(), t.size]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]


def _envelope(t, y, points):
    """Min/max of ``y`` per time bin (``points // 2`` bins), as a drawable zig-zag."""
    nb = max(points // 2, 1)
    span = t[-1] - t[0]
    if span <= 0 or t.size <= points:
        return t, y
    idx = np.minimum(((t - t[0]) / span * nb).astype(np.int64), nb - 1)
    starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
    lo = np.minimum.reduceat(y, starts)
    hi = np.maximum.reduceat(y, starts)
    tb = t[starts]
    return np.repeat(tb, 2), np.column_stack([lo, hi]).reshape(-1)


def drawable(t, y, window=None, points=MAX_POINTS):
    """``(t, y)`` to draw for ``window``: sliced, NaN between sample windows, and the
    min/max envelope when there are more than ``points`` samples."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    sl = _window_slice(t, window)
    t, y = t[sl], y[sl]
    if not t.size:
        return t, y
    parts = _pieces(t)
    share = max(points // max(len(parts), 1), 64)
    ts, ys = [], []
    for p in parts:
        a, b = _envelope(t[p], y[p], share)
        ts += [a, [np.nan]]
        ys += [b, [np.nan]]
    return np.concatenate(ts[:-1]), np.concatenate(ys[:-1])


def _plot(ax, t, y, window, label, **kw):
    tt, yy = drawable(t, y, window)
    if tt.size:
        ax.plot(tt, yy, label=label, linewidth=kw.pop("linewidth", 1.0), **kw)
    return tt.size


def _no_data(ax, text):
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")


def _partial(log, name, window):
    """True when the current-loop series ``name`` covers under half of the shown time span."""
    t = log.fast[name][0]
    lo, hi = window if window is not None else (log.t[0], log.t[-1])
    inside = t[(t >= lo) & (t <= hi)]
    return inside.size > 1 and _coverage(inside) < 0.5 * (hi - lo)


def _partial_note(ax):
    ax.text(0.99, 0.98, "current-loop data in parts of this span only;\nzoom with --window T0:T1",
            transform=ax.transAxes, fontsize=7, color="0.35", ha="right", va="top")


def _segment_marks(ax, log, window, names=False):
    for name, start, *_ in log.segments():
        if window is not None and not (window[0] <= start <= window[1]):
            continue
        if start > log.t[0]:
            ax.axvline(start, color="0.75", linewidth=0.8, zorder=0)
        if names:
            ax.text(start, 1.0, " " + name, transform=ax.get_xaxis_transform(), fontsize=7,
                    va="top", ha="left", color="0.35", rotation=0)


def _panel_speed(ax, log, window):
    t = log.t
    _plot(ax, t, log.column("vehicle_speed") * KMH, window, "vehicle speed v")
    _plot(ax, t, log.column("wheel_speed") * log.wheel_radius * KMH, window,
          f"wheel speed r·ω (r = {log.wheel_radius:g} m)", linestyle="--")
    if log.speed_ref is not None:
        _plot(ax, t, log.speed_ref * KMH, window, "reference", color="k", linestyle=":",
              linewidth=1.2)
    _segment_marks(ax, log, window, names=window is None)
    ax.set_ylabel("speed [km/h]")
    ax.set_title("Vehicle and wheel speed")


def _panel_slip(ax, log, window):
    _plot(ax, log.t, log.column("slip"), window, "slip ratio λ")
    _segment_marks(ax, log, window)
    ax.set_ylabel("slip ratio [-]")
    ax.set_title("Longitudinal slip of the driven wheel")


def _panel_torque(ax, log, window):
    _plot(ax, log.t, log.column("motor_torque"), window, "motor torque Te")
    if "tire_force" in log.state:
        _plot(ax, log.t, log.column("tire_force") * log.wheel_radius, window,
              "tire torque Ftx·r", linestyle="--")
    _segment_marks(ax, log, window)
    ax.set_ylabel("torque [N m]")
    ax.set_title("Motor torque")


def _panel_currents(ax, log, window):
    shown = 0
    if "phase_currents" in log.fast:
        tc, ic = log.fast["phase_currents"]
        for i, name in enumerate(("ia", "ib", "ic")):
            shown += _plot(ax, tc, ic[:, i], window, name, linewidth=0.8, alpha=0.8)
    if not shown:
        _no_data(ax, "no phase_currents samples in this time range")
    elif _partial(log, "phase_currents", window):
        _partial_note(ax)
    _plot(ax, log.t, log.column("dc_current"), window, "DC-link current i_dc", color="k",
          linewidth=1.2)
    ax.set_ylabel("current [A]")
    ax.set_title("Phase currents (current loop) and DC-link current (speed loop)")


def _panel_emf(ax, log, window):
    marker = "." if window is not None else None
    # the line EMF first: it is twice as large and would hide ea
    _plot(ax, log.t, log.column("emf_ab"), window, "Eab = ea - eb", marker=marker, markersize=3,
          color="tab:orange")
    _plot(ax, log.t, log.column("emf_a"), window, "ea", marker=marker, markersize=3,
          color="tab:blue")
    ax.set_ylabel("EMF [V]")
    ax.set_title("Back-EMF (sampled at the speed loop)")


def _panel_duty(ax, log, window):
    shown = 0
    if "duty" in log.fast:
        td, u = log.fast["duty"]
        shown = _plot(ax, td, u.reshape(-1), window, "duty u", linewidth=0.8)
    if not shown:
        _no_data(ax, "no duty samples in this time range")
    elif _partial(log, "duty", window):
        _partial_note(ax)
    ax.set_ylabel("duty u [-]")
    ax.set_title("Current-PI command (duty)")


def _energy_series(log):
    t = log.t
    p = log.column("dc_power")

    def cumulative(y):
        return np.concatenate(([0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))) / 3600.0

    return t, p, cumulative(p), cumulative(np.maximum(p, 0.0)), cumulative(np.maximum(-p, 0.0))


def _panel_power(ax, log, window):
    t, p, *_ = _energy_series(log)
    _plot(ax, t, p / 1000.0, window, "DC power P = Vdc·i_dc")
    ax.axhline(0.0, color="0.6", linewidth=0.6)
    _segment_marks(ax, log, window)
    ax.set_ylabel("DC power [kW]")
    ax.set_title("DC-bus power (positive: drawn from the bus)")


def _panel_energy(ax, log, window):
    t, _, net, drawn, regen = _energy_series(log)
    _plot(ax, t, net, window, "net")
    _plot(ax, t, drawn, window, "drawn", linestyle="--")
    _plot(ax, t, regen, window, "regenerated", linestyle="-.")
    _segment_marks(ax, log, window)
    ax.set_ylabel("energy [Wh]")
    ax.set_title("Cumulative DC energy")


PANELS = {
    "speed": [_panel_speed],
    "slip": [_panel_slip],
    "torque": [_panel_torque],
    "currents": [_panel_currents],
    "emf": [_panel_emf],
    "duty": [_panel_duty],
    "energy": [_panel_power, _panel_energy],
}


# --- three_wheeler: per-wheel panels (paper 2's figure set) and segment shading

def _segment_shading(ax, log, window):
    """Shade the inclined segments and name every segment, with its road and slope, on a
    time axis along the top of the panel (clear of the data and the legend)."""
    if log.scenario is None:
        return
    lo, hi = window if window is not None else (log.t[0], log.t[-1])
    labelled = False
    ticks, names = [], []
    for name, start, end, _, _, _, _, road, slope_deg in log.segments():
        a, b = max(start, lo), min(end, hi)
        if b <= a:
            continue
        if abs(slope_deg) > 1e-9:
            ax.axvspan(a, b, color="tab:orange" if slope_deg > 0 else "tab:cyan", alpha=0.13,
                       linewidth=0, zorder=0, label=None if labelled else "inclined road")
            labelled = True
            what = f"{abs(slope_deg):.1f}° {'uphill' if slope_deg > 0 else 'downhill'}"
        else:
            what = "level"
        ticks.append(0.5 * (a + b))
        names.append(f"{name}\n{road}, {what}")
    top = ax.secondary_xaxis("top")
    top.set_xticks(ticks, names, fontsize=7, color="0.3")
    top.tick_params(length=0, pad=2)


def _shaded(panel):
    """``panel`` followed by the segment shading (three_wheeler figures)."""
    def draw(ax, log, window):
        panel(ax, log, window)
        _segment_shading(ax, log, window)
    draw.__name__ = panel.__name__
    return draw


def _per_wheel(ax, log, window, quantity, scale=1.0):
    """One line per wheel of plant_state ``<quantity>_<wheel>``; the rear right dashed, as
    it lies on the rear left on a straight road."""
    styles = {"front": {}, "rear_left": {}, "rear_right": {"linestyle": "--"}}
    for w, text in WHEELS_3W:
        y = _normal_load(log, w) if quantity == "normal_load" else log.column(f"{quantity}_{w}")
        _plot(ax, log.t, y * scale, window, text, **styles[w])


def _panel_speed_3w(ax, log, window):
    t, r = log.t, log.wheel_radius
    _plot(ax, t, log.column("vehicle_speed") * KMH, window, "vehicle speed v")
    _plot(ax, t, log.column("wheel_speed") * r * KMH, window,
          f"rear wheels r·ω_c (carrier, controlled; r = {r:g} m)", linestyle="--")
    _plot(ax, t, log.column("wheel_speed_front") * r * KMH, window, "front wheel r·ω_f",
          linestyle="-.")
    if log.speed_ref is not None:
        _plot(ax, t, log.speed_ref * KMH, window, "reference", color="k", linestyle=":",
              linewidth=1.2)
    _segment_marks(ax, log, window)
    ax.set_ylabel("speed [km/h]")
    ax.set_title("Vehicle and wheel speed")


def _panel_slip_3w(ax, log, window):
    _per_wheel(ax, log, window, "slip")
    _segment_marks(ax, log, window)
    ax.set_ylabel("slip ratio [-]")
    ax.set_title("Longitudinal slip per wheel")


def _panel_torque_3w(ax, log, window):
    t, r = log.t, log.wheel_radius
    _plot(ax, t, log.column("motor_torque"), window, "motor torque at the carrier G·Te")
    _plot(ax, t, log.column("tire_force") * r, window, "rear tire torque (Fx,rl + Fx,rr)·r",
          linestyle="--")
    if "motor_shaft_torque" in log.state:
        _plot(ax, t, log.column("motor_shaft_torque"), window, "motor shaft torque Te",
              linestyle=":")
    _segment_marks(ax, log, window)
    ax.set_ylabel("torque [N m]")
    ax.set_title("Motor torque (through the gear and the differential)")


def _panel_tire_forces(ax, log, window):
    _per_wheel(ax, log, window, "tire_force")
    ax.axhline(0.0, color="0.6", linewidth=0.6)
    _segment_marks(ax, log, window)
    ax.set_ylabel("longitudinal force Fx [N]")
    ax.set_title("Horizontal (longitudinal) tire forces")


def _panel_normal_loads(ax, log, window):
    _per_wheel(ax, log, window, "normal_load")
    _segment_marks(ax, log, window)
    ax.set_ylabel("normal load Fz [N]")
    ax.set_title("Vertical tire forces (normal loads)")


def _panel_velocity(ax, log, window):
    _plot(ax, log.t, log.column("vehicle_speed"), window, "vehicle velocity V")
    if log.speed_ref is not None:
        _plot(ax, log.t, log.speed_ref, window, "reference", color="k", linestyle=":",
              linewidth=1.2)
    _segment_marks(ax, log, window)
    ax.set_ylabel("velocity [m/s]")
    ax.secondary_yaxis("right", functions=(lambda x: x * KMH, lambda x: x / KMH)).set_ylabel(
        "velocity [km/h]")
    ax.set_title("Vehicle velocity")


def _panel_wheel_rpm(ax, log, window):
    _per_wheel(ax, log, window, "wheel_rpm")
    _segment_marks(ax, log, window)
    ax.set_ylabel("wheel speed [rpm]")
    ax.set_title("Wheel speed per wheel")


# --- motor bench: paper 2's Fig. 6 (torque) and Fig. 11 (speed)

def running_mean(t, y, span):
    """Mean of ``y`` over ``[t - span/2, t + span/2]`` (clipped to the log) at every ``t``,
    from the trapezoidal integral; ``span`` in s."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if t.size < 2:
        return y.copy()
    c = np.concatenate(([0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))))
    lo = np.clip(t - 0.5 * span, t[0], t[-1])
    hi = np.clip(t + 0.5 * span, t[0], t[-1])
    width = hi - lo
    out = y.copy()
    ok = width > 0
    out[ok] = (np.interp(hi[ok], t, c) - np.interp(lo[ok], t, c)) / width[ok]
    return out


def _bench_items(log):
    """:func:`bench_segments` of ``log``, computed once per log."""
    if getattr(log, "_bench", None) is None:
        log._bench = bench_segments(log)
    return log._bench


def _panel_bench_speed(ax, log, window):
    t = log.t
    _plot(ax, t, log.column("wheel_speed"), window, "rotor speed ω", linewidth=1.3)
    if log.speed_ref is not None:
        _plot(ax, t, log.speed_ref / log.wheel_radius, window, "reference ω*", color="k",
              linestyle=":", linewidth=1.2)
    banded = False
    for g in _bench_items(log):
        band, w1 = g["settling_band_rad_s"], g["speed_ref_rad_s"]
        if not band or w1 is None:
            continue
        ax.fill_between([g["start_s"], g["end_s"]], w1 - band, w1 + band, color="tab:green",
                        alpha=0.15, linewidth=0,
                        label=None if banded else f"±{100 * SETTLE_BAND:g} % settling band")
        banded = True
        ts = g["settling_time_s"]
        if ts:
            ax.axvline(g["start_s"] + ts, color="tab:green", linestyle="--", linewidth=0.9)
            ax.text(g["start_s"] + ts, 0.04, f" settled {ts:.3f} s after {g['name']}",
                    transform=ax.get_xaxis_transform(), fontsize=7, color="tab:green",
                    ha="left", va="bottom", clip_on=True)
    _segment_marks(ax, log, window, names=window is None)
    ax.set_ylabel("speed [rad/s]")
    ax.secondary_yaxis("right", functions=(lambda x: x * RPM, lambda x: x / RPM)).set_ylabel(
        "speed [rpm]")
    ax.set_title("Speed response")


def _panel_bench_torque(ax, log, window):
    t = log.t
    te = log.column("motor_torque")
    _plot(ax, t, te, window, "Te (speed-loop samples)", color="tab:blue", linewidth=0.6,
          alpha=0.4)
    _plot(ax, t, running_mean(t, te, TORQUE_MEAN_S), window,
          f"Te, {1000 * TORQUE_MEAN_S:g} ms running mean", color="tab:blue", linewidth=1.4)
    load = log.load_torque()
    if load is not None:
        _plot(ax, t, load, window, "load torque T_L", color="k", linestyle="--", linewidth=1.2)
        if log.viscous_friction is not None:
            _plot(ax, t, load + log.viscous_friction * log.column("wheel_speed"), window,
                  f"T_L + B·ω (B = {log.viscous_friction:g} N m s/rad)", color="tab:red",
                  linestyle=":", linewidth=1.5)
    _segment_marks(ax, log, window)
    ax.set_ylabel("torque [N m]")
    ax.set_title("Electromagnetic torque and load torque")


def _panel_pair_current(ax, log, window):
    _plot(ax, log.t, log.column("pair_current"), window, "pair current i (conducting phases)")
    if log.current_ref is not None:
        _plot(ax, log.t, log.current_ref, window, "reference i* (speed-PI output)", color="k",
              linestyle=":", linewidth=1.2)
    _segment_marks(ax, log, window)
    ax.set_ylabel("current [A]")
    ax.set_title("Pair current and its reference")


PANELS_3W = {
    "speed": [_shaded(_panel_speed_3w)],
    "slip": [_shaded(_panel_slip_3w)],
    "torque": [_shaded(_panel_torque_3w)],
    "currents": [_shaded(_panel_currents)],
    "emf": [_shaded(_panel_emf)],
    "duty": [_shaded(_panel_duty)],
    "energy": [_shaded(_panel_power), _shaded(_panel_energy)],
    "tire_forces": [_shaded(_panel_tire_forces)],
    "normal_loads": [_shaded(_panel_normal_loads)],
    "velocity": [_shaded(_panel_velocity)],
    "wheel_rpm": [_shaded(_panel_wheel_rpm)],
}
PANELS_BENCH = {
    "speed": [_panel_bench_speed],
    "torque": [_panel_bench_torque],
    "currents": [_panel_currents],
    "emf": [_panel_emf],
    "duty": [_panel_duty],
    "energy": [_panel_power, _panel_energy],
}


def figure_plan(layout):
    """The figures of a layout: ``(single, pages)``, ``single`` a list of ``(file stem,
    panels)`` drawn one below the other, ``pages`` a list of ``(file stem, title, panels,
    figure size in inches)`` drawn two per row."""
    if layout == "three_wheeler":
        single = list(PANELS_3W.items())
        paper = [PANELS_3W[k][0] for k in ("tire_forces", "normal_loads", "velocity",
                                            "wheel_rpm")]
        flat = paper[:2] + [PANELS_3W["speed"][0], paper[3], PANELS_3W["torque"][0],
                            PANELS_3W["currents"][0]] + PANELS_3W["energy"]
        return single, [("paper2", "tire forces, normal loads, velocity and wheel speed",
                         paper, (15, 9)), ("overview", "overview", flat, (15, 14))]
    if layout == "motor_bench":
        single = list(PANELS_BENCH.items())
        paper = [PANELS_BENCH[k][0] for k in ("speed", "torque", "currents", "emf")]
        flat = paper[:2] + [_panel_pair_current] + paper[2:] + PANELS_BENCH["duty"] \
            + PANELS_BENCH["energy"]
        return single, [("paper2", "BLDC drive speed, torque, phase currents and back-EMF",
                         paper, (15, 9)), ("overview", "overview", flat, (15, 14))]
    flat = [p for key in FIGURES for p in PANELS[key]]
    return [(key, PANELS[key]) for key in FIGURES], [("overview", "overview", flat, (15, 14))]


def _finish(ax, window, log):
    ax.grid(True, alpha=0.3)
    if window is not None:
        ax.set_xlim(*window)
    else:
        # the whole log on every panel, also those with current-loop samples in parts only
        pad = 0.02 * (log.t[-1] - log.t[0])
        ax.set_xlim(log.t[0] - pad, log.t[-1] + pad)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)


def write_figures(log, out_dir, window=None, progress=None):
    """Write the PNG figures into ``out_dir``; returns their paths."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    step = progress.step if progress else (lambda text: None)
    name = log.scenario_name or os.path.basename(os.path.normpath(log.path))
    span = f", t = {window[0]:g} to {window[1]:g} s" if window is not None else ""
    paths = []

    def save(fig, file_name):
        path = os.path.join(out_dir, file_name)
        fig.savefig(path, dpi=110)
        paths.append(path)
        step(f"wrote {file_name}")

    single, pages = figure_plan(log.layout)
    for key, panels in single:
        fig = Figure(figsize=(10, 3.6 * len(panels) + 0.4), layout="constrained")
        axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
        for ax, panel in zip(axes, panels):
            panel(ax, log, window)
            _finish(ax, window, log)
        axes[-1].set_xlabel("time [s]")
        fig.suptitle(f"{name}{span}", fontsize=10)
        save(fig, f"{key}.png")

    for key, title, panels, size in pages:
        fig = Figure(figsize=size, layout="constrained")
        axes = fig.subplots((len(panels) + 1) // 2, 2, sharex=True).reshape(-1)
        for ax, panel in zip(axes, panels):
            panel(ax, log, window)
            _finish(ax, window, log)
        if len(panels) % 2:
            axes[-1].set_visible(False)
            axes[-2].xaxis.set_tick_params(labelbottom=True)
        for ax in axes[len(panels) - 2:len(panels)]:
            ax.set_xlabel("time [s]")
        fig.suptitle(f"{name}: {title}{span}", fontsize=12)
        save(fig, f"{key}.png")
    return paths


# --------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------

def _decoded_table(path, topic, type_name):
    """``(time_ns, header, values)`` of a JointState or BatteryState topic."""
    times, rows, header = [], [], None
    for _, _, t, msg in bag.read_messages(path, [topic]):
        if type_name == "sensor_msgs/msg/JointState":
            names = list(msg.name)
            cols = [f"{topic}.{field}.{joint}" for field in ("position", "velocity", "effort")
                    for joint in names]
            values = []
            for field in ("position", "velocity", "effort"):
                data = list(getattr(msg, field))
                values += data if len(data) == len(names) else [math.nan] * len(names)
        else:
            cols = [f"{topic}.voltage", f"{topic}.current"]
            values = [msg.voltage, msg.current]
        if header is None:
            header = cols
        elif cols != header:
            raise ReportError(f"--csv {topic}: messages have different joints; cannot tabulate")
        times.append(t)
        rows.append(values)
    return (np.asarray(times, dtype=np.int64), header or [],
            np.asarray(rows, dtype=np.float64).reshape(len(times), len(header or [])))


def csv_file_name(topic, namespace):
    """``phase_currents.csv`` for ``/car1/phase_currents`` (namespace dropped), ``clock.csv``."""
    base = topic
    if namespace and topic.startswith(namespace.rstrip("/") + "/"):
        base = topic[len(namespace.rstrip("/")) + 1:]
    return base.strip("/").replace("/", "_") + ".csv"


def write_csv(log, names, out_dir, window=None, progress=None):
    """Write one CSV per topic of ``names``; returns ``[(path, rows)]``."""
    step = progress.step if progress else (lambda text: None)
    written = []
    for name in names:
        topic = log.topics.find(name)
        if topic is None:
            raise ReportError(f"--csv: topic {name!r} is not in the bag; its topics: "
                              f"{', '.join(sorted(log.topics.types))}")
        type_name = log.topics.types[topic]
        if type_name in bag.ARRAY_TYPES:
            a = bag.read_arrays(log.path, topic)
            t_ns, header = a.time_ns, bag.csv_columns(topic, a)
            values = np.asarray(a.data, dtype=np.float64).reshape(t_ns.size, -1)
        elif type_name in ("sensor_msgs/msg/JointState", "sensor_msgs/msg/BatteryState"):
            t_ns, header, values = _decoded_table(log.path, topic, type_name)
        else:
            raise ReportError(f"--csv: topic {topic!r} has type {type_name}; supported: "
                              f"{', '.join(bag.ARRAY_TYPES)}, JointState, BatteryState")
        if window is not None:
            m = (t_ns >= round(window[0] * 1e9)) & (t_ns <= round(window[1] * 1e9))
            t_ns, values = t_ns[m], values[m]
        path = os.path.join(out_dir, csv_file_name(topic, log.topics.namespace))
        table = (np.column_stack([t_ns / 1e9, values]) if t_ns.size
                 else np.zeros((0, 1 + len(header))))
        np.savetxt(path, table, delimiter=",", header=",".join(["time"] + header), comments="",
                   fmt=["%.9f"] + ["%.17g"] * len(header))
        written.append((path, int(t_ns.size)))
        step(f"wrote {os.path.basename(path)}")
    return written


# --------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------

def parse_window(text):
    """``"T0:T1"`` -> ``(T0, T1)`` in s; raises :class:`ReportError`."""
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        t0, t1 = float(parts[0]), float(parts[1])
    except ValueError:
        raise ReportError(f"--window {text!r}: expected T0:T1 in seconds, e.g. 0:0.05") from None
    if not (math.isfinite(t0) and math.isfinite(t1)) or t1 <= t0:
        raise ReportError(f"--window {text!r}: expected T0 < T1 (s)")
    return t0, t1


def _parser():
    ap = argparse.ArgumentParser(
        prog="halfev-report",
        description="Figures (paper Fig. 4 panels), a summary table and CSV files from a "
                    "halfev bag.")
    ap.add_argument("bag", help="bag directory (or .mcap file) from the recorder or halfev-sim")
    ap.add_argument("--out", default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT})")
    ap.add_argument("--window", metavar="T0:T1",
                    help="zoom every time axis (and the CSV files) to T0..T1 s, e.g. 0:0.05")
    ap.add_argument("--csv", metavar="TOPICS",
                    help="comma-separated topics to export, e.g. phase_currents,duty")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    ap.add_argument("--namespace", default=None,
                    help="namespace of the contract topics (default: the one stored in the bag)")
    ap.add_argument("--no-figures", action="store_true", help="summary (and CSV) only")
    ap.add_argument("--layout", choices=LAYOUTS, default=None,
                    help="vehicle layout of the figures and summary (default: the "
                         "plant.vehicle_layout stored in the bag)")
    return ap


def main(argv=None):
    """Run ``halfev-report``; returns the exit code (0 ok, 2 user error)."""
    args = _parser().parse_args(argv)
    progress = None
    try:
        window = parse_window(args.window) if args.window else None
        csv_topics = [x.strip() for x in (args.csv or "").split(",") if x.strip()]
        if args.csv is not None and not csv_topics:
            raise ReportError("--csv: expected comma-separated topic names, "
                              "e.g. phase_currents,duty")
        total = 5 + (0 if args.no_figures else len(FIGURES) + 1) + len(csv_topics)
        progress = Progress(total)
        log = open_log(args.bag, args.namespace, progress, args.layout)
        if not args.no_figures:
            single, pages = figure_plan(log.layout)
            progress.total += len(single) + len(pages) - len(FIGURES) - 1
        summary = summarize(log)
        progress.step("summary")
        if os.path.exists(args.out) and not os.path.isdir(args.out):
            raise ReportError(f"--out {args.out!r} exists and is not a directory")
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "summary.json"), "w", encoding="utf-8") as f:
            json.dump(summary, f, indent=2)
        figures = [] if args.no_figures else write_figures(log, args.out, window, progress)
        tables = write_csv(log, csv_topics, args.out, window, progress)
    except (ReportError, bag.BagError) as exc:
        if progress:
            progress.close()
        print(f"halfev-report: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        if progress:
            progress.close()
        print(f"halfev-report: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    progress.close()
    for warning in log.warnings:
        print(f"halfev-report: warning: {warning}", file=sys.stderr)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
        for path in figures:
            print(f"wrote {path}")
        print(f"wrote {os.path.join(args.out, 'summary.json')}")
        for path, rows in tables:
            print(f"wrote {path} ({rows} rows)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
