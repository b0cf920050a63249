# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-sim``: the offline runner from the command line.

``halfev-sim --scenario paper_2022 [--vehicle half_ev] --out DIR`` runs the same
model and controllers at the same rates as the node graph
(:mod:`halfev_ros.sim.runner`) and writes the trajectory plus a one-screen
summary (for the motor_bench layout: the bench's step-response table).
``--controller ROLE=pkg.module:Class`` runs a Python law of the user's in place
of the built-in one of any role (:mod:`halfev_ros.laws`): one that does not load
is refused (status 2), one that raises or answers garbage stops the run (status 1).
The outputs hold the speed-loop signals (``--current-signals``: every current-loop
tick too). ``--out DIR`` must be new, empty, or hold one earlier run's outputs,
replaced as a whole once the new run is complete (temporary names, then renamed).
The outputs and their options in full: docs/bags.md. The first run after an install
compiles the model kernels (about 30 s, then cached).
"""

import argparse
import contextlib
import json
import math
import os
import shutil
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

import numpy as np

from halfev_ros.config.params import loop_ratio
from halfev_ros.errors import EXIT_INTERRUPTED, UserError
from halfev_ros.io.atomic import TEMP_PREFIX, LockedError, OutputFolder, exclusive_lock
from halfev_ros.laws import load_law_class, parse_controllers
from halfev_ros.model.faults import DivergenceError
from halfev_ros.procexit import collect_once_at_exit
from halfev_ros.sim.runner import run, write_npz
from halfev_ros.sim.summary import format_summary, summary
from halfev_ros.tools.runargs import (
    ToolParser,
    check_duration,
    check_positive,
    fail,
    layout_of,
    load_run_inputs,
)

if TYPE_CHECKING:
    from halfev_ros.config.params import Config
    from halfev_ros.config.scenario import Scenario
    from halfev_ros.sim.runner import Result

PROG = "halfev-sim"
# A first stretch of the run slower than this [s] of wall time is (almost always) the
# compile of the model kernels: say so once.
COMPILE_NOTICE_S = 8.0
# Last share of a bench segment whose mean is its steady state.
BENCH_STEADY_SHARE = 0.1
# What a run writes into --out; summary.json marks a folder as an earlier run's.
OUTPUTS = ("trajectory.npz", "summary.json", "bag")
SUMMARY = "summary.json"
LOCK_NAME = ".halfev-sim.lock"
# Share of the machine's memory a run's recording may take.
MEMORY_SHARE = 0.5
# Bytes a run records per speed-loop tick (state row, references) and per current-loop tick
# (Hall code, three currents, duty, six gates), as halfev_ros.sim.runner allocates them.
BYTES_PER_SPEED_TICK = 8 * 32
BYTES_PER_CURRENT_TICK = 8 * (1 + 3 + 1 + 6)


def load_run_inputs_of(args: argparse.Namespace) -> tuple["Config", "Scenario"]:
    """(config, scenario) of the command line's scenario, vehicle, --set and --params."""
    return load_run_inputs(args.scenario, args.vehicle, args.set, args.params)


def _parser() -> ToolParser:
    ap = ToolParser(prog=PROG, description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--scenario", default="paper_2022",
                    help="scenario name in config/scenarios or a YAML path (default paper_2022)")
    ap.add_argument("--vehicle", default=None,
                    help="vehicle name in config/ or a YAML path (default: the scenario's; "
                         "another vehicle must have the same layout)")
    ap.add_argument("--params", action="append", help="extra params file(s) in params-file shape")
    ap.add_argument("--set", action="append", metavar="NODE.KEY=VALUE",
                    help="override one parameter")
    ap.add_argument("--duration", type=float, default=None,
                    help="sim time [s] (default: the scenario's)")
    ap.add_argument("--out", default=None,
                    help="output directory (trajectory.npz, summary.json, bag)")
    ap.add_argument("--format", choices=("npz", "mcap", "both"), default="npz",
                    help="trajectory format (default npz: OUT/trajectory.npz; mcap: a "
                         "rosbag2 MCAP bag in OUT/bag, for halfev-report, halfev-replay "
                         "and halfev-bag; both)")
    signals = ap.add_mutually_exclusive_group()
    signals.add_argument("--current-signals", action="store_true",
                         help="also write the current-loop signals (hall, phase_currents, duty, "
                              "gates at every current-loop tick: about 4x the output)")
    signals.add_argument("--no-current-signals", action="store_true",
                         help="do not keep the current-loop signals at all (less memory, "
                              "faster; the summary then has no peak phase current and no "
                              "duty saturation)")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    ap.add_argument("--controller", action="append", metavar="ROLE=pkg.module:Class",
                    help="run a Python law of your own in place of the built-in one (roles "
                         "driver, speed_pi, traction, current_pi, commutation; repeat it, or "
                         "ROLE=...,ROLE=..., for several; docs/testing.md); the run goes "
                         "tick by tick from Python (slower)")
    return ap


def load_controller(texts: Sequence[str] | None) -> dict[str, type] | None:
    """{role: law class} of the ``--controller`` options; ConfigError when one is not a law."""
    laws = {role: load_law_class(target) for role, target in parse_controllers(texts).items()}
    return laws or None


def check_out(path: str | None) -> None:
    """Create the output directory and check what it holds (before the run, so a bad path
    costs no run time and nothing is written): new, empty, or one earlier run's outputs."""
    if path is None:
        return
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {path!r}: cannot create the directory ({exc.strerror})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise UserError(f"--out {path!r}: the directory is not writable")
    held = sorted(e for e in os.listdir(path) if e != LOCK_NAME and not e.startswith(TEMP_PREFIX))
    foreign = [e for e in held if e not in OUTPUTS]
    if foreign or (held and SUMMARY not in held):
        raise UserError(f"--out {path!r}: holds {foreign or held}, not an earlier {PROG} run's "
                        f"outputs ({', '.join(OUTPUTS)} with {SUMMARY}); choose a new or empty "
                        "directory")


@contextlib.contextmanager
def out_lock(path: str | None) -> Iterator[None]:
    """Hold --out for this run: a second halfev-sim on the same folder is refused."""
    if path is None:
        yield
        return
    try:
        with exclusive_lock(os.path.join(path, LOCK_NAME)):
            yield
    except LockedError:
        raise UserError(f"--out {path!r}: another {PROG} is writing to it; wait for it or "
                        "choose another directory") from None


def remove_leftovers(path: str | None) -> None:
    """Remove what a killed run left under temporary names (no other run holds the lock)."""
    if path is None:
        return
    for name in os.listdir(path):
        if name.startswith(TEMP_PREFIX):
            target = os.path.join(path, name)
            if os.path.isdir(target):
                shutil.rmtree(target, ignore_errors=True)
            else:
                os.unlink(target)


def check_memory(config: "Config", duration: float, record_current: bool) -> None:
    """Refuse a run whose recording would not fit in memory (before it is allocated)."""
    vals = config["plant"]
    n_speed = duration * vals["speed_loop_rate"]
    need = n_speed * BYTES_PER_SPEED_TICK
    if record_current:
        need += n_speed * loop_ratio(vals) * BYTES_PER_CURRENT_TICK
    try:
        have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError):
        return
    if need > MEMORY_SHARE * have:
        hint = " (try --no-current-signals)" if record_current else ""
        raise UserError(f"--duration {duration:g} s: the run would record {need / 1e9:.1f} GB, "
                        f"more than {MEMORY_SHARE:.0%} of this machine's memory "
                        f"({have / 1e9:.1f} GB){hint}")


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float as None (JSON has no NaN: null)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class Progress:
    """The run's progress on stderr (a terminal only), and a one-time notice when the first
    stretch is slow because the model kernels are being compiled."""

    def __init__(self, total: float, tty: bool) -> None:
        self.total, self.tty = total, tty
        self.t0 = time.monotonic()
        self.calls = 0
        self.timer = threading.Timer(COMPILE_NOTICE_S, self._compile_notice)
        self.timer.daemon = True

    def _compile_notice(self) -> None:
        sys.stderr.write(("\n" if self.tty else "") + f"{PROG}: compiling the model kernels (a "
                         "first run after an install takes about 30 s; later runs load them "
                         "from the cache)\n")
        sys.stderr.flush()

    def __call__(self, t: float, _index: int) -> None:
        self.calls += 1
        if self.calls == 1:
            self.timer.start()
        elif self.calls == 2:
            self.timer.cancel()
        if self.tty:
            share = 100.0 * t / self.total if self.total > 0 else 100.0
            sys.stderr.write(f"\r{PROG}: t {t:8.2f} / {self.total:.2f} s ({share:3.0f} %), "
                             f"{time.monotonic() - self.t0:6.1f} s wall ")
            sys.stderr.flush()

    def close(self) -> None:
        """Stop the compile notice's timer and end the progress line."""
        self.timer.cancel()
        if self.tty and self.calls:
            sys.stderr.write("\n")


def bench_table(res: "Result", config: "Config") -> str:
    """The motor-bench summary as text: per segment the rotor speed (rad/s) against its
    reference, the steady torque against the load, and the peaks (``config``: the run's)."""
    t, w = res.t, res.column("wheel_speed")
    te = res.column("motor_torque")
    r = float(config["plant"]["wheel_radius"])
    lines = [f"scenario {res.scenario.name} (motor bench): {res.duration:.2f} s, real-time "
             f"factor {res.duration / res.wall_time if res.wall_time > 0 else math.nan:.1f}x",
             f"{'segment':<18} {'w_ref':>8} {'w_end':>8} {'max|e|':>8} {'T_load':>7} "
             f"{'T_end':>7} {'T_peak':>7}"]
    for seg in res.scenario.segments:
        m = (t >= seg.start) & (t < seg.start + seg.duration)
        if not m.any():
            continue
        ws, ts = w[m], te[m]
        steady = slice(int(ws.size * (1.0 - BENCH_STEADY_SHARE)), None)
        w_ref = res.speed_ref[m] / r
        lines.append(f"{seg.name[:18]:<18} {seg.v1 / r:8.2f} {np.mean(ws[steady]):8.2f} "
                     f"{np.max(np.abs(ws - w_ref)):8.2f} {seg.load_torque:7.2f} "
                     f"{np.mean(ts[steady]):7.3f} {np.max(np.abs(ts)):7.3f}")
    lines.append(f"(speeds in rad/s, torques in N m; '_end' = mean over the last "
                 f"{100 * BENCH_STEADY_SHARE:.0f} % of the segment)")
    return "\n".join(lines)


def write_outputs(res: "Result", s: dict[str, Any], out: str, fmt: str, *,
                  current_loop: bool = False) -> None:
    """Write the outputs into a staging folder in ``out``, then swap them in as one set
    (``current_loop``: with the current-loop signals, when the run kept them).

    With ``--format both`` the npz is written in a thread of its own while the bag is
    written: zlib and zstd release the GIL, so the two share the machine's cores.
    """
    with OutputFolder(out, OUTPUTS) as folder, ThreadPoolExecutor(1) as pool:
        npz = None
        if fmt in ("npz", "both"):
            npz = pool.submit(write_npz, res, folder.stage("trajectory.npz"),
                              current_loop=current_loop)
        if fmt in ("mcap", "both"):
            from halfev_ros.sim.bag import write_bag
            write_bag(res, folder.stage("bag"), current_loop=current_loop)
        with open(folder.stage(SUMMARY), "w", encoding="utf-8") as fh:
            json.dump(json_safe(s), fh, indent=2, allow_nan=False)
        if npz is not None:
            npz.result()   # its error, if any, before the outputs are swapped in


def _run(args: argparse.Namespace, config: "Config", scenario: "Scenario",
         controller: dict[str, type] | None = None) -> tuple["Result", dict[str, Any]]:
    duration = args.duration or scenario.duration
    check_memory(config, duration, not args.no_current_signals)
    progress = Progress(duration, sys.stderr.isatty())
    try:
        res = run(config, scenario, args.duration, record_current=not args.no_current_signals,
                  progress=progress, controller=controller)
    finally:
        progress.close()
    s = summary(res)
    if args.out:
        write_outputs(res, s, args.out, args.format, current_loop=args.current_signals)
    return res, s


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``halfev-sim``; returns the exit status (0 ok, 1 the model diverged, 2 bad input,
    130 interrupted)."""
    collect_once_at_exit()
    args = _parser().parse_args(argv)
    try:
        check_positive("--duration", args.duration)
        config, scenario = load_run_inputs_of(args)
        check_duration(args.duration, scenario, config)
        controller = load_controller(args.controller)
        check_out(args.out)
        with out_lock(args.out):
            check_out(args.out)   # again under the lock: another run may have written
            remove_leftovers(args.out)
            res, s = _run(args, config, scenario, controller)
    except KeyboardInterrupt:
        kept = f"; {args.out} is as it was" if args.out else ""
        print(f"{PROG}: interrupted{kept}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except UserError as exc:
        return fail(PROG, exc)
    except OSError as exc:
        return fail(PROG, UserError(f"--out {args.out!r}: cannot write ({exc})"))
    except DivergenceError as exc:
        print(f"{PROG}: {exc} (try a smaller integration_step)", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(json_safe(s), indent=2))
    elif layout_of(config) == "motor_bench":
        print(bench_table(res, config))
    else:
        print(format_summary(s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
