# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
""":class:`GraphRun`: what one :func:`halfev_ros.testing.run_graph` gives back."""

import math

from halfev_ros.config.params import ConfigError
from halfev_ros.io import bag as bagio


class GraphRun:
    """The outcome of one graph run, read from its bag.

    ``exit_status``: 0 when the plant completed its run, 1 when a node failed (the user's
    node never answered, the graph did not connect, ...), as ``halfev-launch`` exits;
    ``failures``: one line per failed node; ``notes``: messages the nodes dropped (foreign,
    lost, stale) and similar warnings; ``bag``: the bag directory; ``sim_time`` [s];
    ``startup_s``: wall time from the call to the first tick [s]; ``overhead_s``: the
    call's wall time beyond the ticking (start-up, drain, shut-down) [s].
    """

    def __init__(self, bag, namespace, config, scenario, outcome):
        self._bag = bag
        self.bag = bag.path
        self.namespace = namespace
        self.config = config
        self.scenario = scenario
        self.exit_status = outcome["exit_status"]
        self.failures = list(outcome["failures"])
        self.notes = list(outcome["notes"])
        self.sim_time = outcome.get("sim_time", 0.0)
        self.wall_time_s = outcome["wall_total"]
        first, last = outcome["first_tick"], outcome["last_tick"]
        self.startup_s = first - outcome["t_call"] if first is not None else math.nan
        self.overhead_s = (self.wall_time_s - (last - first)
                           if first is not None and last is not None else math.nan)
        self._topics = {}
        self._summary = None

    def __repr__(self):
        return (f"GraphRun(exit_status={self.exit_status}, sim_time={self.sim_time:.3f} s, "
                f"bag={self.bag!r})")

    def _full(self, name):
        if name.startswith("/"):
            return name
        return f"{self.namespace.rstrip('/')}/{name}"

    def topic(self, name):
        """``(times_s, values)`` of a recorded topic as numpy arrays: ``name`` relative to the
        run's namespace (``current_ref``) or absolute (``/clock``). A Float64 topic gives its
        ``data`` per message, a multi-array ``(n, k)`` rows, ``plant_state`` a dict
        {label: values} (contract.PLANT_STATE_LABELS)."""
        full = self._full(name)
        if full not in self._topics:
            if self._bag.removed:
                raise ConfigError(f"topic {name!r}: the run's bag was removed (close())")
            types = bagio.topic_types(self.bag)
            if full not in types:
                raise ConfigError(f"topic {name!r}: not in the run's bag ({full}); recorded: "
                                  f"{', '.join(sorted(types))}")
            if types[full] not in bagio.ARRAY_TYPES:
                raise ConfigError(f"topic {name!r} has type {types[full]}; topic() reads "
                                  f"{', '.join(bagio.ARRAY_TYPES)} (use halfev_ros.io.bag."
                                  "read_messages(run.bag) for the others)")
            arrays = bagio.read_arrays(self.bag, full)
            values = arrays.data
            if arrays.labels:
                values = {label: arrays.data[:, i] for i, label in enumerate(arrays.labels)}
            self._topics[full] = (arrays.time, values)
        return self._topics[full]

    @property
    def summary(self):
        """halfev-sim's summary dict of the run (per-segment ``tracking_metrics``, peaks,
        energy), from the bag."""
        if self._summary is None:
            from halfev_ros.graph.summary import bag_summary
            self._summary = bag_summary(self.bag, self.namespace, self.config, self.scenario,
                                        self.wall_time_s)
        return self._summary

    def close(self):
        """Remove the temporary bag (a ``record`` directory stays)."""
        self._bag.remove()
