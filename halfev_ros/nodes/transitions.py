# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Lifecycle transitions during a run: named in the log and on ``/diagnostics``.

halfev-launch makes no transition once the run has begun, so one then comes from
outside (``ros2 lifecycle set``, a user's manager). :class:`RunTransitions` (a base of
:class:`halfev_ros.nodes.base.HalfevNode`) logs it as a WARN naming the transition,
tick and sim time, lists it in the node's status (``transitions.N``) and reports the
ticks answered inactive (``inactive_ticks``, ``inactive_output``).
"""


from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rclpy.lifecycle import LifecycleNode as _Node
else:
    _Node = object


class RunTransitions(_Node):
    """The bookkeeping of transitions during the run (a mix-in of the managed nodes)."""

    inactive_ticks: int
    finished: bool
    run_transitions: list[str]
    safe_output: str

    def run_under_way(self) -> bool:
        """True once the run has begun for this node: the plant started, a lockstep tick or
        an inactive tick was answered, or the sim clock left 0. halfev-launch makes no
        transition then, so one now comes from outside (``ros2 lifecycle``, a user's
        manager)."""
        if getattr(self, "started", False) or getattr(self, "tick", 0) or self.inactive_ticks:
            return True
        try:
            return bool(self.get_parameter("use_sim_time").value) and \
                self.get_clock().now().nanoseconds > 0
        except Exception:  # noqa: BLE001 - a node without the parameter or a clock
            return False

    def where_in_run(self) -> str:
        """``tick N`` (and the sim time) for the log."""
        tick = getattr(self, "tick", None)
        t = getattr(self, "sim_time", None)
        if t is None:
            try:
                t = self.get_clock().now().nanoseconds / 1e9
            except Exception:  # noqa: BLE001
                t = None
        out = f"tick {tick}" if isinstance(tick, int) else "the run under way"
        return out + (f", t = {t:.4f} s" if t is not None else "")

    def _note_transition(self, label: str, consequence: str) -> bool:
        """A transition during the run is named in the log (WARN) and in the node's
        ``/diagnostics`` status (``transitions.N``, WARN; recorded in the bag); returns
        whether the run was under way."""
        if self.finished or not self.run_under_way():
            return False   # before the run, or after its end: the launcher's business
        text = f"{label} at {self.where_in_run()}"
        self.run_transitions.append(text)
        self.get_logger().warning(f"lifecycle {label} during the run, from outside "
                                  f"({self.where_in_run()}): {consequence}")
        guard = getattr(self, "guard", None)
        if guard is not None:
            guard.mark()
            guard.publish_diagnostics(force=True)
        return True

    def lifecycle_diagnostics(self) -> dict[str, Any]:
        """The node's lifecycle fields of ``/diagnostics``: ``inactive_ticks`` (ticks
        answered with the safe output) and ``transitions`` during the run."""
        out: dict[str, Any] = {}
        if self.inactive_ticks:
            out["inactive_ticks"] = self.inactive_ticks
            out["inactive_output"] = self.safe_output
        if self.run_transitions:
            out["transitions"] = list(self.run_transitions)
        return out
