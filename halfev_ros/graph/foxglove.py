# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The Foxglove bridge process of ``halfev-launch --processes --foxglove`` (nodes.foxglove_bridge).

Started before the graph, in a process of its own (the graph's processes get no extra
work), ended with the launcher; its death is reported and the graph runs on. In one
process the view is fed by the nodes' publish calls instead (graph.inprocess_view):
:func:`start_live_view` picks the one of the launch.
"""

import os
import subprocess
import sys
import threading
from collections.abc import Iterable
from typing import TYPE_CHECKING

from halfev_ros.graph.processes import _end_with_the_launcher
from halfev_ros.io.foxglove import FoxgloveError

if TYPE_CHECKING:
    from halfev_ros.graph.inprocess_view import InProcessView

START_TIMEOUT_S = 20.0      # wall time for the bridge to say it serves (imports, bind)


class BridgeProcess:
    """A running bridge: :attr:`address` (``ws://HOST:PORT``), :meth:`stop`."""

    def __init__(self, host: str, port: int, namespaces: Iterable[str],
                 current_rate: float) -> None:
        cmd = [sys.executable, "-m", "halfev_ros.nodes.foxglove_bridge", "--host", host,
               "--port", str(port), "--current-rate", repr(float(current_rate))]
        for ns in namespaces:
            cmd += ["--namespace", ns]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, process_group=0,
                                     preexec_fn=_end_with_the_launcher, env=dict(os.environ))
        assert self.proc.stdout is not None and self.proc.stderr is not None   # PIPE, above
        stdout, self._stderr = self.proc.stdout, self.proc.stderr
        # the bridge's stderr is drained (a full pipe would stop it), its last lines kept
        self.errors: list[str] = []
        self._drain_thread: threading.Thread | None = None
        drain = self._drain_thread = threading.Thread(target=self._drain, daemon=True)
        drain.start()
        line: list[str] = []
        reader = threading.Thread(target=lambda: line.append(stdout.readline()),
                                  daemon=True)
        reader.start()
        reader.join(START_TIMEOUT_S)
        text = line[0].strip() if line else ""
        if not text.startswith("serving "):
            self.stop()
            drain.join(1.0)
            last = [x for x in self.errors if x.strip()]
            raise FoxgloveError(last[-1].split(": ", 1)[-1] if last else
                                f"--foxglove {host}:{port}: the bridge did not start within "
                                f"{START_TIMEOUT_S:g} s")
        self.address = text.split()[1]
        threading.Thread(target=stdout.read, daemon=True).start()

    def _drain(self):
        for text in self._stderr:
            self.errors = (self.errors + [text.rstrip()])[-20:]

    def stop(self) -> list[str]:
        """End the bridge (SIGTERM, then SIGKILL after 3 s); returns its last stderr lines
        (``served: TOPIC N, ...`` among them)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(3.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self._drain_thread is not None:
            self._drain_thread.join(2.0)
        return list(self.errors)



def start_live_view(host: str, port: int, namespaces: Iterable[str], current_rate: float, *,
                    processes: bool) -> "BridgeProcess | InProcessView":
    """The live view of a launch, serving: with ``processes`` a bridge process reading the
    graph; in one process a view fed by the nodes' publish calls (started: installed as
    the process's tap, so the nodes made from now on feed it; no DDS reader of a tick
    topic, whose writers would pay for it)."""
    if processes:
        return BridgeProcess(host, port, namespaces, current_rate)
    from halfev_ros.graph.inprocess_view import InProcessView
    return InProcessView(host, port, namespaces, current_rate).start()
