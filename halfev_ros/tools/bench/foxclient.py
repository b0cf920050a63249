# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A Foxglove client for ``halfev-bench``: subscribes to every channel and reads until the
server closes (``python -m halfev_ros.tools.bench.foxclient ws://HOST:PORT``); prints how
many messages it read."""

import asyncio
import json
import sys
from collections.abc import Sequence

SUBPROTOCOL = "foxglove.sdk.v1"


async def read_all(url: str) -> int:
    """Subscribe to every channel the Foxglove bridge at ``url`` advertises and read until it
    closes; returns the number of data (binary) messages read."""
    import websockets
    n = 0
    from websockets.typing import Subprotocol
    async with websockets.connect(url, subprotocols=[Subprotocol(SUBPROTOCOL)],
                                  max_size=None) as ws:
        sid = 0
        while True:
            try:
                m = await ws.recv()
            except websockets.ConnectionClosed:
                return n
            if isinstance(m, str):
                d = json.loads(m)
                if d.get("op") == "advertise":
                    subs = []
                    for c in d["channels"]:
                        sid += 1
                        subs.append({"id": sid, "channelId": c["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            else:
                n += 1


def main(argv: Sequence[str] | None = None) -> int:
    """``foxclient URL``: read the bridge at URL, print the message count."""
    argv = sys.argv[1:] if argv is None else argv
    print(f"read {asyncio.run(read_all(argv[0]))} messages", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
