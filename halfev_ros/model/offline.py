"""Compiled inner loop of the offline runner: current PI + commutation + plant per tick.

The ROS nodes run the same compiled functions (``sensor_hall``,
``current_pi_sample``, ``decode_gates``, ``advance``) on the values
they receive, in the same order, so the graph in lockstep reproduces this
loop bit for bit.
"""

from numba import njit
import numpy as np

from .commutation import decode_gates
from .control import current_pi_sample
from .plant import advance, sensor_hall


@njit(cache=True, error_model="numpy")
def run_current_ticks(y, p, env, pi_state, pi_p, current_ref, k0, n, period_ns,
                      rec_hall, rec_currents, rec_duty, rec_gates, rec_offset, record):
    """Run ``n`` current-loop ticks from tick ``k0`` at a fixed pair-current reference [A].

    With ``record`` the Hall code, the phase currents published at the start
    of each tick, the command u and the gates are written at
    ``rec_offset + j``.
    """
    gates = np.empty(6)
    dt = period_ns / 1e9
    for j in range(n):
        k = k0 + j
        code = sensor_hall(y, p)
        u = current_pi_sample(pi_state, pi_p, code, y[0], y[1], y[2], current_ref)
        decode_gates(code, u, gates)
        if record:
            m = rec_offset + j
            rec_hall[m] = code
            rec_currents[m, 0] = y[0]
            rec_currents[m, 1] = y[1]
            rec_currents[m, 2] = y[2]
            rec_duty[m] = u
            for i in range(6):
                rec_gates[m, i] = gates[i]
        advance(y, p, env, gates, (k * period_ns) / 1e9, dt)
