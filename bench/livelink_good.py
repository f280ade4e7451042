"""The good live-link client of ``bench/blender.py``, in its own process as ``waldo live`` is in use.

``python bench/livelink_good.py PORT TOKEN --frames N [--rate HZ] [--throughput]`` connects with the
real :class:`LiveLinkClient`, prints ``connected``, waits for a line on stdin, then sends ``N``
38-bone pose frames and prints one JSON line of results:

* latency (default): one frame every ``1/HZ`` s, each asking for an ack and waiting for it;
  ``frames`` is ``[[seq, sent, reply], ...]``: ``sent`` in ``time.monotonic()`` seconds (one clock
  for every process on Linux, so the bench compares it with the time Blender applied the frame),
  ``reply`` the ack's round trip in seconds;
* ``--throughput``: the frames are encoded first, then sent back to back, the last asking for an
  ack; ``elapsed`` is the seconds from the first send to that ack.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from waldo.blender.livelink import protocol as P  # noqa: E402
from waldo.blender.livelink.client import LiveLinkClient  # noqa: E402

N_BONES = 38


def pose(rng):
    """A random pose of the bench rig's bones b00..b37: unit quaternions, 6 decimals."""
    q = rng.normal(size=(N_BONES, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return {f"b{i:02d}": {"rot": [round(float(x), 6) for x in q[i]]} for i in range(N_BONES)}


def latency(client, frames, rate_hz, rng):
    out = []
    for _ in range(frames):
        p = pose(rng)
        t_mono, t0 = time.monotonic(), time.perf_counter()
        seq = client.send_pose(p, ack=True)
        t_reply, msg = client.wait_ack(seq)
        out.append([seq, t_mono, t_reply - t0, msg["type"]])
        time.sleep(max(0.0, 1.0 / rate_hz - (time.perf_counter() - t0)))
    return {"frames": out}


def throughput(client, frames, rng):
    data = [P.encode({"type": "pose", "seq": i + 1, "bones": pose(rng), "ack": i + 1 == frames})
            for i in range(frames)]
    t0 = time.perf_counter()
    for d in data:
        client.sock.sendall(d)
    t_reply, msg = client.wait_ack(frames, timeout=60)
    return {"elapsed": t_reply - t0, "last": msg["type"]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("port", type=int)
    ap.add_argument("token")
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--throughput", action="store_true")
    a = ap.parse_args()
    rng = np.random.default_rng(3)
    client = LiveLinkClient(a.token, port=a.port, timeout=10)
    client.connect()
    print("connected", flush=True)
    sys.stdin.readline()
    res = throughput(client, a.frames, rng) if a.throughput else latency(client, a.frames, a.rate, rng)
    client.close()
    print(json.dumps(res), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
