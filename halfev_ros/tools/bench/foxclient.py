# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""A Foxglove client for ``halfev-bench``: subscribes to every channel and reads until the
server closes (``python -m halfev_ros.tools.bench.foxclient ws://HOST:PORT``); prints how
many messages it read."""

import asyncio
import json
import sys

SUBPROTOCOL = "foxglove.sdk.v1"


async def read_all(url):
    import websockets
    n = 0
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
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


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    print(f"read {asyncio.run(read_all(argv[0]))} messages", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
