# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The plant's paced mode: ticks on the wall clock, the latest gates, a fail-safe.

Ticks follow the wall clock times ``rate``; ticks that start late are
counted as overruns. If no gates arrived for more than two current-loop
periods all switches are opened (fail-safe) until commands resume. The round
trip from publishing a speed-loop tick's ``hall`` to the arrival of the
``gates`` answering it (the n-th gates message answers the n-th hall) is
reported on ``/diagnostics`` (``latency_ms.*``); halls that were never answered,
e.g. sent before the commutation's subscription matched, are estimated as the
fewest ever outstanding and skipped.
"""

import time
from typing import Any

import numpy as np
import numpy.typing as npt

STALE_TICKS = 2            # current-loop periods without gates before the fail-safe
MAX_BATCH = 1000           # ticks caught up per timer call at most
LATENCY_WINDOW = 1.0       # s of wall time over which a latency report is taken


class RoundTrip:
    """Round-trip latency of the speed-loop ticks' halls to the gates answering them."""

    def __init__(self) -> None:
        self.gates_count = 0          # gates messages received
        self._lag = 1 << 62           # halls never answered (estimated)
        self._probe_tick = -1
        self._probe_wall = 0.0
        self._recent: list[float] = []             # s, round trips since the last report
        self._max = 0.0
        self._n = 0

    def probe(self, tick: int) -> None:
        """The hall of ``tick`` goes out now."""
        self._probe_tick = tick
        self._probe_wall = time.monotonic()

    def answered(self, tick: int) -> None:
        """A gates message arrived while the plant is at ``tick``."""
        n = self.gates_count
        self.gates_count = n + 1
        # gates lost before the commutation matched (start-up) shift the pairing: the smallest
        # number of halls ever left unanswered is that shift
        lag = tick - n - 1
        if lag < self._lag:
            self._lag = lag
        if n + self._lag == self._probe_tick:
            lat = time.monotonic() - self._probe_wall
            self._recent.append(lat)
            self._n += 1
            if lat > self._max:
                self._max = lat

    def report(self) -> dict[str, float] | None:
        """``latency_ms`` since the last report (None if nothing was measured)."""
        lat = sorted(self._recent)
        self._recent = []
        if not lat:
            return None
        return {"n": len(lat), "mean": 1e3 * sum(lat) / len(lat),
                "p99": 1e3 * lat[min(len(lat) - 1, int(0.99 * len(lat)))],
                "max": 1e3 * lat[-1], "run_max": 1e3 * self._max, "run_n": self._n}


class PacedLoop:
    """The paced run of the plant ``node``: its timer callback, the latest gates, counters."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.gates = np.zeros_like(node.open_gates)
        self.gates_tick = -1          # tick whose command ``gates`` holds
        self.overruns = 0
        self.failsafe_ticks = 0
        self.startup_failsafe = 0     # of which before the first gates arrived (start-up)
        self.failsafe_entries = 0     # times the fail-safe was entered after commands had flowed
        self.entry_ticks: list[int] = []         # the tick of each of those entries
        # the latest latency report, and when it was made [s]
        self._latency: dict[str, float] | None = None
        self._latency_at = -LATENCY_WINDOW
        self._failsafe = False
        self.round_trip = RoundTrip()
        self.wall0 = 0.0              # wall time [s] of tick tick0 (rebased on a rate change)
        self.tick0 = 0
        self.rate = node.values["rate"]

    def start(self, now: float) -> None:
        self.wall0, self.tick0 = now, 0
        self.rate = self.node.values["rate"]
        node = self.node
        self.timer = node.create_timer(node.plant.dt / self.rate, self.run_due,
                                       clock=node.steady_clock)

    def pause(self) -> None:
        """No further tick until :meth:`resume` (the plant is deactivated)."""
        self.timer.cancel()

    def resume(self, now: float) -> None:
        """Tick again from ``now`` [s]: the schedule starts over, the pause is no overrun."""
        self.wall0, self.tick0 = now, self.node.tick
        self.timer.reset()

    def set_rate(self, rate: float, started: bool) -> None:
        if started and rate != self.rate:
            # a new rate counts from now, so the tick schedule does not jump
            self.wall0 = self.node.now_steady()
            self.tick0 = self.node.tick
        self.rate = rate

    def on_gates(self, gates: npt.NDArray[np.float64]) -> None:
        """The latest (checked) gates: applied from the next tick on."""
        self.gates[:] = gates
        self.gates_tick = self.node.tick
        self.round_trip.answered(self.node.tick)

    def run_due(self) -> None:
        """Run the ticks that are due by now (timer callback)."""
        node = self.node
        if node.finished:
            return
        elapsed = node.now_steady() - self.wall0
        due = self.tick0 + int(elapsed * node.values["rate"] / node.plant.dt) + 1
        if due - node.tick > 1:
            self.overruns += min(due, node.n_ticks) - node.tick - 1
        batch = 0
        while node.tick < due and node.tick < node.n_ticks and batch < MAX_BATCH:
            if not node.publish_tick():
                return
            node.plant.tick(self._command())
            node.tick += 1
            batch += 1
        if node.tick >= node.n_ticks:
            node.finish()

    def _command(self):
        """The gates of this tick: the latest, or all switches open if they are stale."""
        node = self.node
        stale = node.tick - self.gates_tick > STALE_TICKS
        if stale:
            self.failsafe_ticks += 1
            if self.gates_tick < 0:
                self.startup_failsafe += 1
            if not self._failsafe and self.gates_tick >= 0:
                # every entry is reported (its tick on /diagnostics; the log at most every
                # few seconds), so a real outage after a late command is not hidden by it
                self.failsafe_entries += 1
                self.entry_ticks.append(node.tick)
                node.guard.error_throttled("failsafe", f"paced: no gates for more than "
                                           f"{STALE_TICKS} current-loop periods at tick "
                                           f"{node.tick}: all switches opened "
                                           f"({self.failsafe_entries} times so far)")
        elif self._failsafe:
            node.guard.mark()
        self._failsafe = stale
        return node.open_gates if stale else self.gates

    def failsafe_verdict(self, n_ticks: int) -> tuple[int, str]:
        """(level, text) on the run's fail-safe ticks after the start-up: level 0 none, 1 a
        warning (any), 2 an error (more than the plant's ``failsafe_error_share``)."""
        after = self.failsafe_ticks - self.startup_failsafe
        share = after / n_ticks if n_ticks else 0.0
        limit = self.node.values["failsafe_error_share"]
        text = (f"{after} of {n_ticks} ticks ({100 * share:.2f} %) ran fail-safe after the "
                f"start-up ({self.startup_failsafe} before the first gates); limit "
                f"{100 * limit:g} % (failsafe_error_share)")
        if after == 0:
            return 0, text
        return (2 if share > limit else 1), text

    def diagnostics(self) -> dict[str, Any]:
        """The paced figures of the plant's status: overruns, fail-safe ticks and entries
        (``failsafe_entry_ticks``: the tick of every entry, space-separated, none left out),
        and ``latency_ms`` over the latest window of LATENCY_WINDOW [s] with samples (the
        status may go out more often than that)."""
        out = {"overrun_ticks": self.overruns, "failsafe_ticks": self.failsafe_ticks,
               "startup_failsafe_ticks": self.startup_failsafe,
               "failsafe_entries": self.failsafe_entries,
               "failsafe_entry_ticks": " ".join(map(str, self.entry_ticks))}
        now = time.monotonic()
        if now - self._latency_at >= LATENCY_WINDOW:
            latency = self.round_trip.report()
            if latency is not None:
                self._latency, self._latency_at = latency, now
        if self._latency is not None:
            out["latency_ms"] = self._latency
        return out
