# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A launch refused at its start leaves no bag that opens as a run.

The recorders start first, so when the bring-up is refused (a node name taken twice: the
same namespace in another graph of this ROS domain) or the plant's start handshake refuses
(a second producer on a tick topic), the bag holds only the other graph's traffic, never
a run of this launch. :func:`discard_refused_bags` removes each such bag directory (this
launch created it, new or empty: ``record_plan`` checks that) once its recorder is closed,
and returns the lines that say so. A directory holding anything a recorder does not write
is left alone and named.
"""

import os
import shutil

# What a recorder writes into its bag directory: the MCAP file(s) and metadata.yaml.
BAG_FILES = (".mcap", "metadata.yaml")


def discard_refused_bags(recs, why):
    """Remove the bag directories of ``recs`` ([(namespace, recorder parameters)]) of a
    launch refused at its start (``why``: the refusal); returns one line per bag."""
    lines = []
    for _, params in recs or ():
        path = params["output"]
        if not os.path.isdir(path):
            continue
        names = os.listdir(path)
        if any(not n.endswith(BAG_FILES) for n in names):
            lines.append(f"{path}: kept (it holds files a recorder does not write), but it is "
                         f"no run of this launch: {why}")
            continue
        shutil.rmtree(path, ignore_errors=True)
        lines.append(f"{path}: removed, the launch was refused at its start (the bag held no "
                     f"run of this launch)")
    return lines
