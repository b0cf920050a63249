# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Parameter sweeps and Monte Carlo runs of the offline runner (the library of ``halfev-sweep``).

:mod:`.spec` parses and checks a spec, :mod:`.points` expands it into
validated points with content hashes, :mod:`.point` runs one point on a
worker, :mod:`.table` writes the results, :mod:`.executor` runs a sweep on
Dask and :mod:`.bench` measures its throughput. docs/sweep.md is the guide.
"""
