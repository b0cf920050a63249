# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The traction figure of ``halfev-report`` (``traction.png``): the driven wheel's slip
against the road's peak slip over time, and the road's Fx-slip curve with the run's
operating points on it (docs/model.md sec. 3).

Drawn when the log has ``slip`` and ``tire_force`` (layout half_ev); when it has
``traction_ref`` (the traction node ran) a third panel draws it against speed_pi's
``current_ref``: where the traction control cut the demand. The
road of each sample is the one whose peak friction is nearest to the logged
``road_peak_mu`` (so low-friction fault patches count as their road); each road's curve
is drawn as the utilised friction Fx/Fz, each operating point at its own normal load.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from halfev_ros.model.plant.roads import ROADS, TIRE_MODELS

if TYPE_CHECKING:
    from typing import Any

    import numpy.typing as npt
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from halfev_ros.tools.report.common import Window
    from halfev_ros.tools.report.log import Log

MAX_POINTS = 4000           # operating points drawn per road
ROAD_COLORS = {"dry": "tab:brown", "wet": "tab:blue", "snow": "tab:gray", "ice": "tab:cyan"}
DEFAULT_TIRE_MODEL = "pacejka89"


def has_traction(log: Log) -> bool:
    """True when the log can draw the traction figure: layout half_ev (one driven tire
    whose load is normal_load_front; the three-wheeler's common slots are axle totals of
    two tires) with slip and tire_force."""
    return (log.layout == "half_ev" and "slip" in log.state and "tire_force" in log.state
            and "normal_load_front" in log.state)


def _tire_model(log: Log) -> str:
    model = log.plant_param("tire_model")
    return model if model in TIRE_MODELS else DEFAULT_TIRE_MODEL


def road_of_samples(log: Log, model: str, fz: float) -> npt.NDArray[np.object_]:
    """Road name per sample, from ``road_peak_mu`` (all ``dry`` when it is not logged)."""
    from halfev_ros.model.plant.tire import peak  # compiled: loaded where it draws
    mu = log.state.get("road_peak_mu")
    if mu is None:
        return np.full(log.t.shape, "dry", dtype=object)
    ref = np.array([peak(model, road, fz)[0] for road in ROADS])
    idx = np.argmin(np.abs(np.asarray(mu)[:, None] - ref[None, :]), axis=1)
    return np.array(ROADS, dtype=object)[idx]


def traction_data(log: Log, window: Window | None = None) -> dict[str, dict[str, Any]]:
    """{road: dict(t, slip, force, fz, peak_slip, peak_mu)} of the samples in ``window``."""
    from halfev_ros.model.plant.tire import peak  # compiled: loaded where it draws
    model = _tire_model(log)
    keep = np.ones(log.t.shape, dtype=bool)
    if window is not None:
        keep = (log.t >= window[0]) & (log.t <= window[1])
    fz_all = np.asarray(log.state["normal_load_front"])
    # no tire on the road (no load logged, e.g. a hand-made log): nothing to draw
    keep &= fz_all > 0.0
    if not keep.any():
        return {}
    roads = road_of_samples(log, model, float(np.median(fz_all[keep])))
    out = {}
    for road in ROADS:
        m = keep & (roads == road)
        if not m.any():
            continue
        fz = float(np.median(fz_all[m]))
        mu, slip_peak = peak(model, road, fz)
        out[road] = {"t": log.t[m], "slip": np.asarray(log.state["slip"])[m],
                     "force": np.asarray(log.state["tire_force"])[m], "fz": fz,
                     "fz_samples": fz_all[m],
                     "peak_slip": slip_peak, "peak_mu": mu}
    return out


def _thin(n: int) -> int:
    """Index step that keeps at most MAX_POINTS of ``n`` samples."""
    return max(n // MAX_POINTS, 1)


def _slip_panel(ax: Axes, data: dict[str, dict[str, Any]]) -> None:
    t_all = np.sort(np.concatenate([d["t"] for d in data.values()]))
    for road, d in data.items():
        color = ROAD_COLORS.get(road, "k")
        k = _thin(d["t"].size)
        ax.plot(d["t"][::k], d["slip"][::k], ".", ms=1.5, color=color, label=f"slip, {road}")
        # the peak slip only where this road is under the wheel (NaN breaks the line)
        line = np.where(np.isin(t_all, d["t"]), d["peak_slip"], np.nan)
        k = _thin(t_all.size)
        for sign in (1.0, -1.0):
            ax.plot(t_all[::k], sign * line[::k], "--", color=color, lw=1.0,
                    label=f"peak slip {d['peak_slip']:.3f}, {road}" if sign > 0 else None)
    ax.set_ylabel("slip ratio [1]")
    ax.set_xlabel("time [s]")
    ax.set_title("driven wheel slip and the road's peak slip (+-)", fontsize=9)


def _curve_panel(ax: Axes, data: dict[str, dict[str, Any]], model: str) -> None:
    """Every operating point at its own normal load: the utilised friction Fx/Fz against
    the slip, over the road's curve Fx(s, Fz)/Fz drawn at the loads the points had (the
    band spans their 5-95 % range of Fz; the line is at the median)."""
    # compiled code, imported where a figure is drawn (a forked worker of render_all):
    # the report's own process loads no numba
    from halfev_ros.model.plant.tire import tire_coefficients, tire_force
    lim = max(max(float(np.abs(d["slip"]).max()), 2.0 * d["peak_slip"]) for d in data.values())
    grid = np.linspace(-min(lim, 1.0), min(lim, 1.0), 801)
    for road, d in data.items():
        color = ROAD_COLORS.get(road, "k")
        coeffs = tire_coefficients(model, road)
        fz_lo, fz_hi = (float(np.percentile(d["fz_samples"], q)) for q in (5, 95))

        def mu(fz, coeffs=coeffs):
            return np.asarray([tire_force(TIRE_MODELS[model], s, fz, coeffs)
                               for s in grid]) / fz

        ax.fill_between(grid, mu(fz_lo), mu(fz_hi), color=color, alpha=0.2, linewidth=0,
                        label=f"{road}: Fx/Fz at Fz = {fz_lo / 1e3:.2f} to {fz_hi / 1e3:.2f} kN")
        ax.plot(grid, mu(d["fz"]), "-", color=color, lw=1.0,
                label=f"{road} at the median Fz = {d['fz'] / 1e3:.2f} kN "
                      f"(mu peak {d['peak_mu']:.2f})")
        k = _thin(d["t"].size)
        ax.plot(d["slip"][::k], d["force"][::k] / d["fz_samples"][::k], ".", ms=2,
                color=color, alpha=0.5, label=f"operating points, {road} (own Fz)")
        for sign in (1.0, -1.0):
            ax.axvline(sign * d["peak_slip"], color=color, ls="--", lw=0.8)
    ax.set_xlabel("slip ratio [1]")
    ax.set_ylabel("utilised friction Fx/Fz [1]")
    ax.set_title(f"Fx-slip curve of the road ({model}) with the operating points, each at "
                 "its own normal load", fontsize=9)


def _limit_panel(ax: Axes, log: Log, window: Window | None) -> None:
    """speed_pi's demand ``current_ref`` and the traction control's ``traction_ref`` [A]."""
    keep = np.ones(log.t.shape, dtype=bool)
    if window is not None:
        keep = (log.t >= window[0]) & (log.t <= window[1])
    t = log.t[keep]
    k = _thin(t.size)
    if log.current_ref is not None:
        ax.plot(t[::k], log.current_ref[keep][::k], "-", color="tab:gray", lw=1.0,
                label="current_ref (speed_pi's demand)")
    if log.traction_ref is not None:
        ax.plot(t[::k], log.traction_ref[keep][::k], "-", color="tab:red", lw=1.0,
                label="traction_ref (after traction control)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("pair current [A]")
    ax.set_title("current reference before and after traction control", fontsize=9)


def draw_traction(fig: Figure, log: Log, window: Window | None = None) -> bool:
    """The panels into the matplotlib ``fig``; returns False when there is nothing to draw."""
    data = traction_data(log, window)
    if not data:
        return False
    limited = getattr(log, "traction_ref", None) is not None
    axes = fig.subplots(3 if limited else 2, 1, squeeze=True)
    slip_ax, curve_ax = axes[0], axes[1]
    _slip_panel(slip_ax, data)
    _curve_panel(curve_ax, data, _tire_model(log))
    if limited:
        _limit_panel(axes[2], log, window)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        # right of the panel: a legend inside covers the points of some scenario
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.005, 1.0), frameon=False,
                  markerscale=4)
    return True
