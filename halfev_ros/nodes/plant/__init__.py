# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Plant node: inverter + BLDC in-wheel motor + tire + chassis; owns the sim time.

Publishes the sensors (``hall``, ``phase_currents`` every current-loop tick;
``wheel_speed``, ``vehicle_speed``, ``wheel_state``, ``dc_bus``, ``odom``,
``plant_state`` and ``/clock`` every speed-loop tick) and integrates one
current-loop tick under the six switch commands of ``gates``.

``lockstep`` (default): the plant publishes tick k, waits for the ``gates``
message of tick k (the n-th gates message belongs to tick n), then integrates
to k+1. It starts once every topic of the graph has its publishers and
subscribers (plus ``extra_subscribers`` per topic, e.g. a recorder). A
command missing for ``command_timeout`` seconds stops the run with an error
naming the topic and the node that should send it. The plant is a managed node: its
first ``activate`` starts the start handshake, ``deactivate`` pauses the run and
``activate`` resumes it (:mod:`halfev_ros.nodes.plant.node`).

``paced``: the run starts once the graph is connected (or after
``start_timeout`` anyway); ticks follow the wall clock times ``rate``; the latest gates are
applied; ticks that start late are counted as overruns. If no gates arrived
for more than two current-loop periods all switches are opened (fail-safe)
until commands resume. The plant measures the round trip from publishing a
speed-loop tick's ``hall`` to the arrival of the ``gates`` answering it (the
n-th gates message answers the n-th hall) and reports it on ``/diagnostics``
(``latency_ms.*``: mean, p99 and max over the last second, max over the run;
halls that were never answered, e.g. sent before the commutation's
subscription matched, are estimated as the fewest ever outstanding and skipped).

Faults (:mod:`halfev_ros.config.faults`): the scenario's ``events`` and the run-time
parameters ``fault_hall``, ``fault_current_*``, ``fault_dc_voltage`` and
``fault_road`` (``ros2 param set /plant fault_road ice``) change the sensors,
the DC bus or the road from the next speed-loop tick on; every start and end
is published on ``faults`` (diagnostic_msgs/DiagnosticArray, one status per
transition: WARN at a start, OK at an end, key-values with sim time ``t`` [s],
position ``x`` [m] and the fault's fields). At every speed-loop tick the state is checked (finite,
phase currents within ``divergence_current``, speeds within
``divergence_speed``); a diverged state stops the run with a diagnostic
instead of being published.
"""

from halfev_ros.nodes.plant.node import PLANT_NODE_PARAMS, PlantNode, main  # noqa: F401
