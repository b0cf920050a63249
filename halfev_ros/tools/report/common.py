# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""What the parts of ``halfev-report`` share: the error type, names, progress, statistics."""

import math
import sys
from collections.abc import Callable
from typing import IO, TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from halfev_ros.errors import UserError
from halfev_ros.sim.summary import add_duty_saturation, add_energy_figures

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from halfev_ros.tools.report.log import Log

FloatArray = npt.NDArray[np.float64]
Window = tuple[float, float]         # --window T0:T1 [s]
Summary = dict[str, Any]             # a summary: JSON values by key
# draws one panel of a log on a time axis
Panel = Callable[["Axes", "Log", "Window | None"], None]

DEFAULT_OUT = "report"
FIGURES = ("speed", "slip", "torque", "currents", "emf", "duty", "energy", "loads", "dc_bus")
LAYOUTS = ("half_ev", "three_wheeler", "motor_bench")
# three_wheeler: plant_state label suffix and legend name of each wheel
WHEELS_3W = (("front", "front wheel"), ("rear_left", "rear left wheel"),
             ("rear_right", "rear right wheel"))
SETTLE_BAND = 0.02                  # motor bench: settling band, fraction of the speed step
STEADY_S = 0.5                      # motor bench: steady-state window, last s of a segment


class ReportError(UserError):
    """A user error (bad bag, bad option); the message says what and how to fix it."""


class Progress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    def __init__(self, total: int, stream: IO[str] | None = None,
                 enabled: bool | None = None) -> None:
        self.stream = stream or sys.stderr
        self.enabled = (self.stream.isatty() if enabled is None else enabled)
        self.total = max(int(total), 1)
        self.done = 0

    def step(self, text: str) -> None:
        """Count one step done and show ``text`` as the current stage."""
        self.done = min(self.done + 1, self.total)
        if self.enabled:
            width = 24
            filled = int(width * self.done / self.total)
            self.stream.write(f"\rhalfev-report [{'#' * filled}{'.' * (width - filled)}] "
                              f"{100 * self.done // self.total:3d}% {text[:40]:<40}")
            self.stream.flush()

    def close(self) -> None:
        """Clear the bar's line (nothing to clear before the first step)."""
        if self.enabled and self.done:
            self.stream.write("\r" + " " * 90 + "\r")
            self.stream.flush()


def step_of(progress: Progress | None) -> Callable[[str], None]:
    """The ``step(text)`` callable of ``progress``, or one doing nothing."""
    return progress.step if progress else (lambda text: None)


def max_abs(x: npt.ArrayLike) -> float | None:
    """Largest ``|x|``, ``None`` without samples."""
    x = np.asarray(x)
    return float(np.max(np.abs(x))) if x.size else None


def finite(x: float | None) -> float | None:
    """JSON-safe float: ``None`` for NaN/inf."""
    return float(x) if x is not None and math.isfinite(x) else None


def coverage(t: FloatArray) -> float:
    """Sim time covered by samples ``t`` [s]: sum of the sample steps, gaps left out."""
    if t.size < 2:
        return 0.0
    dt = np.diff(t)
    step = float(np.median(dt))
    return float(np.sum(dt[dt <= 1.5 * step]) + step)


def add_log_energy_figures(log: "Log", out: Summary) -> None:
    """DC energies and efficiencies of ``log`` into the summary ``out`` (whole log and its
    ``segments`` items): :func:`halfev_ros.sim.summary.add_energy_figures`, the one energy
    computation of halfev-sim, halfev-launch and the report (motor_torque_mean; the
    instantaneous motor_torque in bags written before it existed)."""
    torque = log.column("motor_torque_mean" if "motor_torque_mean" in log.state
                        else "motor_torque")
    add_energy_figures(out, log.t, log.column("dc_power"), torque,
                       log.column("wheel_speed"), log.segments())


def add_current_loop_figures(log: "Log", out: Summary) -> None:
    """The peak phase current, the current-loop coverage and the duty saturation share
    (whole log and per segment of ``out["segments"]``) of ``log`` into ``out``."""
    if "phase_currents" in log.fast:
        tc, ic = log.fast["phase_currents"]
        out["peak_phase_current_A"] = max_abs(ic)
        out["current_loop_samples"] = int(tc.size)
        out["current_loop_coverage_s"] = coverage(tc)
    out["duty_saturation_share"] = None
    if "duty" in log.fast and log.duty_limit is not None:   # the log sets both or neither
        td, u = log.fast["duty"]
        out["duty_saturation_share"] = add_duty_saturation(
            out["segments"], td, u, log.duty_limit, log.segments(), missing=None)
