# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Faults at run time: which are active, what the faulted sensors report, the divergence error.

The plant node and the offline runner (:func:`halfev_ros.sim.runner.run`) drive one
:class:`FaultSchedule` per run and apply it the same way, so a lockstep graph run with
faults reproduces the offline runner bit for bit. Events come from a scenario's
``events:`` (parsed by :mod:`halfev_ros.config.faults`) or from the plant node's
``fault_*`` parameters; kinds, timing and effects: docs/robustness.md.
"""

from dataclasses import dataclass, field

_T_EPS = 1e-9   # s, tolerance of the time windows (tick times are whole nanoseconds)
PHASES = {"a": (0,), "b": (1,), "c": (2,), "all": (0, 1, 2)}


@dataclass
class Event:
    """One fault: what (``kind`` and its settings) and when (time or position window)."""
    kind: str
    name: str
    at: float = None          # s, sim time of the start (time-triggered)
    at_x: float = None        # m, position of the start (position-triggered)
    duration: float = None    # s
    length: float = None      # m (position window)
    settings: dict = field(default_factory=dict)
    source: str = "scenario"

    def describe(self):
        """Plain description (the fields of a ``faults`` transition's key-values)."""
        when = {k: getattr(self, k) for k in ("at", "at_x", "duration", "length")
                if getattr(self, k) is not None}
        return {"name": self.name, "kind": self.kind, "source": self.source, **when,
                **self.settings}


class SensorFault:
    """What the sensors report while Hall or current-sensor faults are active.

    ``hall`` is the reported code (None: the true one); the reported current of
    phase k is ``gain[k] * i_k + offset[k]`` [A].
    """
    __slots__ = ("hall", "gain", "offset")

    def __init__(self, hall=None, gain=(1.0, 1.0, 1.0), offset=(0.0, 0.0, 0.0)):
        self.hall = hall
        self.gain = tuple(gain)
        self.offset = tuple(offset)

    def code(self, true_code):
        return true_code if self.hall is None else self.hall

    def currents(self, ia, ib, ic):
        g, o = self.gain, self.offset
        return (g[0] * ia + o[0], g[1] * ib + o[1], g[2] * ic + o[2])


class _Live:
    """Run-time state of one event."""
    __slots__ = ("event", "active", "since_t", "latched_t", "code", "order")

    def __init__(self, event):
        self.event = event
        self.active = False
        self.since_t = None
        self.latched_t = None     # position trigger with a duration: time the position was reached
        self.code = None          # hall_stuck: the frozen code
        self.order = 0


class FaultSchedule:
    """The faults of one run: scheduled events plus run-time (parameter) faults.

    Call :meth:`update` at every speed-loop tick, before the tick's
    environment is sampled and its sensors are published; then read
    :attr:`sensor` (None while no sensor fault is active), :attr:`vdc` (None:
    nominal) and :attr:`road` (None: the scenario's).

    :param events: scheduled :class:`Event` objects (e.g. ``Scenario.events``)
    :param nominal_vdc: the plant's ``dc_voltage`` [V] (for ``fraction`` sags)
    """

    def __init__(self, events=(), nominal_vdc=300.0):
        self.nominal_vdc = float(nominal_vdc)
        self.live = [_Live(e) for e in events]
        self.manual = {}          # kind -> _Live of a run-time fault
        self._manual_pending = {}
        self._order = 0
        self.sensor = None
        self.vdc = None
        self.road = None
        self.log = []             # every transition, as published on ``faults``

    @property
    def idle(self):
        """True when nothing is scheduled or injected (the runner may skip :meth:`update`)."""
        return not self.live and not self.manual and not self._manual_pending

    def set_manual(self, kind, settings):
        """Inject (``settings`` a dict) or clear (None) the run-time fault of ``kind``;
        it takes effect at the next :meth:`update`."""
        self._manual_pending[kind] = settings

    def update(self, t, x, hall_now):
        """Advance to sim time ``t`` [s] at position ``x`` [m]; returns the transitions.

        :param hall_now: callable returning the true Hall code now (read only
            when a ``hall_stuck`` fault without a code starts)
        """
        changes = []
        for kind, settings in self._manual_pending.items():
            old = self.manual.pop(kind, None)
            if old is not None:
                changes.append(self._transition(old, "end", t, x))
            if settings is not None:
                ev = Event(kind, f"{kind} (parameter)", at=t, settings=dict(settings),
                           source="parameter")
                lv = _Live(ev)
                self.manual[kind] = lv
                self._start(lv, t, hall_now)
                changes.append(self._transition(lv, "start", t, x))
        self._manual_pending.clear()
        for lv in self.live:
            now = self._is_active(lv, t, x)
            if now and not lv.active:
                self._start(lv, t, hall_now)
                changes.append(self._transition(lv, "start", t, x))
            elif lv.active and not now:
                lv.active = False
                changes.append(self._transition(lv, "end", t, x))
        if changes:
            self._combine()
        return changes

    def _start(self, lv, t, hall_now):
        lv.active = True
        lv.since_t = t
        self._order += 1
        lv.order = self._order
        if lv.event.kind == "hall_stuck":
            code = lv.event.settings.get("code")
            lv.code = int(hall_now()) if code is None else code

    @staticmethod
    def _is_active(lv, t, x):
        e = lv.event
        if e.at is not None:
            # 1 ns of tolerance: 0.1 + 0.2 s must end at the tick of 0.3 s, not one later
            return t >= e.at - _T_EPS and (e.duration is None or t < e.at + e.duration - _T_EPS)
        if e.length is not None:
            return e.at_x <= x < e.at_x + e.length
        if lv.latched_t is None:
            if x < e.at_x:
                return False
            lv.latched_t = t
        return e.duration is None or t < lv.latched_t + e.duration - _T_EPS

    def _transition(self, lv, state, t, x):
        item = {"t": t, "x": x, "state": state, **lv.event.describe()}
        if lv.event.kind == "hall_stuck" and lv.code is not None:
            item["code"] = lv.code
        self.log.append(item)
        return item

    def active(self):
        """Active faults in start order (scheduled and run-time)."""
        lives = [lv for lv in self.live if lv.active] + list(self.manual.values())
        return sorted(lives, key=lambda lv: lv.order)

    def _combine(self):
        hall = None
        gain = [1.0, 1.0, 1.0]
        offset = [0.0, 0.0, 0.0]
        sensor = False
        self.vdc = None
        self.road = None
        for lv in self.active():
            s = lv.event.settings
            kind = lv.event.kind
            if kind == "hall_stuck":
                hall, sensor = lv.code, True
            elif kind == "hall_invalid":
                hall, sensor = s["code"], True
            elif kind == "current_sensor":
                sensor = True
                for k in PHASES[s["phase"]]:
                    # reading = g2*(g1*i + o1) + o2
                    gain[k] = s["gain"] * gain[k]
                    offset[k] = s["gain"] * offset[k] + s["offset"]
            elif kind == "dc_sag":
                self.vdc = s["voltage"] if "voltage" in s else s["fraction"] * self.nominal_vdc
            elif kind == "road":
                self.road = s["road"]
        self.sensor = SensorFault(hall, gain, offset) if sensor else None


class DivergenceError(FloatingPointError):
    """The plant state became non-finite or left its physical bounds."""
