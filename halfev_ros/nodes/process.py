# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A node process: init, spin, signals, clean shutdown and its exit status.

:func:`main_for` is the ``main()`` of every node executable: exit status 2 for bad
parameters or arguments (one line naming them, no traceback), 1 for a failed run or an
activation that timed out, 0 otherwise. SIGINT/SIGTERM only end the node's run
(:class:`halfev_ros.nodes.signals.StopOnSignal`), so spinning returns between two
callbacks; at the end the node's reliable publishers are flushed (bounded) so a reader
that lags still gets the last samples.
"""

import sys
import time
from collections.abc import Sequence
from typing import Protocol

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from halfev_ros.config import params as P
from halfev_ros.nodes.base import HalfevNode, TransitionError
from halfev_ros.nodes.parameters import check_params_files, check_unknown_parameters
from halfev_ros.nodes.qos import refuse_lockstep_qos_overrides
from halfev_ros.nodes.signals import StopOnSignal
from halfev_ros.nodes.simtime import share_clock_subscription
from halfev_ros.procexit import collect_once_at_exit
from halfev_ros.rosenv import apply_safe_defaults


class NodeClass(Protocol):
    """A node class :func:`main_for` runs: its name (for messages) and its constructor."""

    node_name: str

    def __call__(self) -> HalfevNode: ...


def spin_node(node: HalfevNode, executor: Executor | None = None, poll: float = 0.2) -> None:
    """Spin ``node`` until it finishes or rclpy shuts down (EventsExecutor, always with a
    timeout)."""
    from rclpy.experimental import EventsExecutor
    ex = executor or EventsExecutor(context=node.context)
    ex.add_node(node)
    try:
        while rclpy.ok(context=node.context) and not node.finished:
            ex.spin_until_future_complete(node.done, timeout_sec=poll)
    finally:
        ex.remove_node(node)


def main_for(node_cls: NodeClass, args: Sequence[str] | None = None) -> int:
    """The ``main()`` of one node: init, run, clean shutdown, exit code (2 for bad parameters).

    The node waits unconfigured for its lifecycle services, or with ``autostart`` configures
    and activates itself first (exit status 2 when configure refuses, 1 when activation
    times out)."""
    collect_once_at_exit()
    stopper = _NodeStopper()
    with StopOnSignal(stopper) as signals:
        return _main_for(node_cls, args, stopper, signals)


class _NodeStopper:
    """The signal handler's action in a node process: once the node exists a signal only
    ends its run (``node.stop()``), so spinning returns between two callbacks and the node is
    destroyed cleanly (rclpy's own handler would shut the context down under a callback that
    is publishing); before the node exists a signal interrupts its start-up."""

    def __init__(self) -> None:
        self.node: HalfevNode | None = None

    def __call__(self) -> None:
        if self.node is None:
            raise KeyboardInterrupt
        self.node.stop(self.node.exit_code)


def _main_for(node_cls: NodeClass, args: Sequence[str] | None,
              stopper: _NodeStopper, signals: StopOnSignal) -> int:
    apply_safe_defaults()
    try:
        check_params_files(args)
        rclpy.init(args=None if args is None else list(args),
                   signal_handler_options=SignalHandlerOptions.NO)
    except P.ConfigError as exc:
        print(f"{node_cls.node_name}: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # rcl refused the arguments (RCLError derives from RuntimeError)
        unknown = type(exc).__name__ == "UnknownROSArgsError"
        what = "unknown ROS arguments" if unknown else "bad command-line arguments"
        print(f"{node_cls.node_name}: {what}: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    node: HalfevNode | None = None
    code = 0
    try:
        node = node_cls()
        share_clock_subscription([node])   # sim time from the plant's /clock only
        check_unknown_parameters(node)
        refuse_lockstep_qos_overrides(node)
        stopper.node = node
        # a signal during the start whose interrupt Python dropped: it was raised in a
        # finalizer (numba's compiler frees objects while a node starts)
        if signals.requested is not None:
            raise KeyboardInterrupt
        if node.values["autostart"]:
            node.bring_up()
        spin_node(node)
        code = node.exit_code
    except P.ConfigError as exc:
        print(f"{node_cls.node_name}: {exc}", file=sys.stderr)
        code = 2
    except TransitionError as exc:   # autostart: configure refuses parameters (2), else 1
        print(f"{node_cls.node_name}: {exc}", file=sys.stderr)
        code = 2 if exc.transition == "configure" else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except Exception as exc:  # rclpy refuses a parameter type from a params file, etc.
        from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
        if isinstance(exc, (InvalidParameterTypeException, InvalidParameterValueException)):
            print(f"{node_cls.node_name}: {exc}", file=sys.stderr)
            code = 2
        elif not rclpy.ok():
            # SIGINT/SIGTERM: rclpy shut the context down under the node (a clean stop once
            # it runs; before, a start that did not finish)
            if node is None:
                print(f"{node_cls.node_name}: interrupted while starting", file=sys.stderr)
            code = 0
        else:
            raise
    finally:
        if node is not None:
            flush_publishers(node)
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


# Longest wait of a node process at its end for its readers to acknowledge what it sent [s].
FLUSH_TIMEOUT = 2.0


def flush_publishers(node: Node, timeout: float = FLUSH_TIMEOUT) -> bool:
    """Wait (bounded) until every reliable publisher of ``node`` has its samples acknowledged
    by the matched readers. A node process that exits right after its last publish takes the
    writer's unacknowledged samples along: a reader that lags (the recorder, a few messages
    behind at the end of a run) would never receive them. Returns False when the time ran out."""
    from rclpy.duration import Duration
    deadline = time.monotonic() + timeout
    done = True
    for pub in list(node.publishers):
        left = deadline - time.monotonic()
        try:
            done = pub.wait_for_all_acked(Duration(seconds=max(left, 0.0))) and done
        except Exception:  # noqa: BLE001 - a publisher already destroyed has nothing to flush
            continue
    return done
