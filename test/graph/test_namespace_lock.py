# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The namespace lock of halfev-launch: one holder per ROS domain and namespace."""

import subprocess
import sys

import pytest

from halfev_ros.graph.namespace_lock import NamespaceLock, lock_name
from halfev_ros.graph.refused import NamespaceTaken


def test_a_held_namespace_refuses_a_second_holder_naming_the_first(tmp_path):
    first = NamespaceLock(["/car1", "/car2"], domain="7", directory=str(tmp_path))
    with pytest.raises(NamespaceTaken) as err:
        NamespaceLock(["/car3", "/car2"], domain="7", directory=str(tmp_path))
    text = str(err.value)
    assert "/car2" in text and "domain 7" in text and "pid" in text
    assert "another simulation runs in this ROS domain and namespace" in text
    # the refused one holds nothing: /car3 is free, as is /car2 in another domain
    NamespaceLock(["/car3"], domain="7", directory=str(tmp_path)).release()
    NamespaceLock(["/car2"], domain="8", directory=str(tmp_path)).release()
    first.release()
    NamespaceLock(["/car2"], domain="7", directory=str(tmp_path)).release()


def test_the_lock_goes_with_its_process_however_it_ends(tmp_path):
    code = ("import sys, time\n"
            "from halfev_ros.graph.namespace_lock import NamespaceLock\n"
            f"lock = NamespaceLock(['/tw'], domain='7', directory={str(tmp_path)!r})\n"
            "print('held', flush=True)\n"
            "time.sleep(60)\n")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(NamespaceTaken, match=f"pid {holder.pid}"):
            NamespaceLock(["/tw"], domain="7", directory=str(tmp_path))
    finally:
        holder.kill()
        holder.wait()
    NamespaceLock(["/tw"], domain="7", directory=str(tmp_path)).release()


def test_lock_names_keep_namespaces_apart():
    """ROS names hold no dot: the "/" -> "." mapping is one to one."""
    names = {lock_name("0", ns) for ns in ("/", "/a", "/a/b", "/a_b", "/ab")}
    assert len(names) == 5
