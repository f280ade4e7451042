"""Hostile live-link clients for ``bench/blender.py`` (a separate process, so its memory is not counted).

``python bench/livelink_hostile.py PORT TOKEN [--half N] [--deaf N]`` keeps ``N`` connections
holding half a hello (no token) and ``N`` authenticated clients that send pings as fast as they
can and never read a reply; each reconnects 0.1 s after the server closes it.  Runs until
stdin closes.  Prints one JSON line of counts when it ends.
"""
from __future__ import annotations

import argparse
import json
import socket
import struct
import sys
import threading


def _frame(obj):
    body = json.dumps(obj).encode()
    return struct.pack(">I", len(body)) + body


def _keep(port, stop, counts, kind, first, act):
    """Connect, send ``first``, then ``act(sock)`` until it returns False; again 0.1 s after a close."""
    while not stop.is_set():
        try:
            s = socket.create_connection(("127.0.0.1", port), timeout=5)
            s.sendall(first)
            counts[kind] += 1
            s.settimeout(0.5)
            while not stop.is_set():
                try:
                    if act(s) is False:
                        break
                except socket.timeout:
                    continue
            s.close()
        except OSError:
            pass
        stop.wait(0.1)


def half(port, stop, counts):
    """Send half a frame and hold it (the server must time it out)."""
    _keep(port, stop, counts, "half", struct.pack(">I", 200) + b'{"type": "hello", "proto',
          lambda s: bool(s.recv(4096)))


def deaf(port, token, stop, counts):
    """Greet with the token, then flood pings and never read."""
    burst = _frame({"type": "command", "seq": 1, "name": "ping", "args": {}}) * 200
    _keep(port, stop, counts, "deaf", _frame({"type": "hello", "protocol": "waldo-live", "version": 1,
                                              "token": token}), lambda s: s.sendall(burst))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("port", type=int)
    ap.add_argument("token")
    ap.add_argument("--half", type=int, default=25)
    ap.add_argument("--deaf", type=int, default=25)
    a = ap.parse_args()
    stop, counts = threading.Event(), {"half": 0, "deaf": 0}
    threads = [threading.Thread(target=half, args=(a.port, stop, counts), daemon=True) for _ in range(a.half)]
    threads += [threading.Thread(target=deaf, args=(a.port, a.token, stop, counts), daemon=True)
                for _ in range(a.deaf)]
    for t in threads:
        t.start()
    print("started", flush=True)
    sys.stdin.read()                # until the bench closes our stdin
    stop.set()
    for t in threads:
        t.join(2)
    print(json.dumps(counts), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
