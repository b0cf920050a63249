# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The pytest plugin of halfev_ros (entry point ``pytest11``): the fixture ``halfev_graph``.

Installed with the package, so any test may ask for it::

    def test_my_node(halfev_graph):
        run = halfev_graph("short_test", nodes={"speed_pi": lambda ns: MyNode(namespace=ns)})
        assert run.exit_status == 0

``halfev_graph(...)`` takes the arguments of :func:`halfev_ros.testing.run_graph`.
The rclpy default context is initialised for the test (so the test may create its
nodes first) and shut down after it when the fixture initialised it; the runs'
temporary bags are removed after the test. Importing the plugin loads no ROS.
"""

import pytest


@pytest.fixture
def halfev_graph():
    """``run_graph`` for one test: default context ready, temporary bags removed after."""
    from halfev_ros.rosenv import apply_safe_defaults
    apply_safe_defaults()   # DDS on this host unless the user chose a discovery range
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from halfev_ros.testing import run_graph
    own = not rclpy.ok()
    if own:
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    runs = []

    def run(scenario, **kwargs):
        result = run_graph(scenario, **kwargs)
        runs.append(result)
        return result

    try:
        yield run
    finally:
        for result in runs:
            result.close()
        if own:
            rclpy.try_shutdown()
