# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Plant physics and control laws as plain Python/numpy modules (no ROS imports).

The equations are in docs/model.md. The compiled (numba) functions take their
``njit`` from :mod:`.jit`, which keys the disk cache on every module of this
package; the plain data modules (:mod:`.plant.layout`) import without numba.
"""
