"""The app's end of the live link: a plain-Python client (never imports bpy).

>>> c = LiveLinkClient(token="…", port=11000); c.connect()       # doctest: +SKIP
>>> c.send_pose({"Head": {"rot": [1, 0, 0, 0]}})                 # doctest: +SKIP
>>> c.command("keyframe", what="both")                            # doctest: +SKIP
"""
from __future__ import annotations

import collections
import itertools
import queue
import socket
import threading
import time

from . import protocol as P
from .pushes import PUSH_TYPES                # what Blender sends on its own (docs/protocol.md, "follow v1")


REPLY_TYPES = ("ack", "error", "dropped")     # the answers to one seq (docs/protocol.md)


class LiveLinkError(RuntimeError):
    """The server refused us or went away."""


class LiveLinkClient:
    """Length-prefixed JSON client; replies are read by a background thread.

    Parameters
    ----------
    token : str
        The token configured in Blender's Waldo preferences.
    host, port : str, int
        Server address (loopback by default).
    timeout : float
        Seconds to wait for the welcome and for command acks.
    """

    def __init__(self, token, host="127.0.0.1", port=P.DEFAULT_PORT, timeout=5.0, max_bytes=P.DEFAULT_MAX_BYTES):
        self.token, self.host, self.port, self.timeout = token, host, port, timeout
        self.max_bytes = max_bytes
        self.sock = None
        self.replies = queue.Queue()
        self.pushes = collections.deque(maxlen=64)    # Blender's own messages (PUSH_TYPES), newest kept
        self.errors = []
        self._seq = itertools.count(1)
        self._acks = {}
        self._cv = threading.Condition()
        self._thread = None
        self.closed = False

    def connect(self):
        """Open the connection and do the token handshake; returns the welcome message."""
        self.sock = socket.create_connection((self.host, self.port), timeout=self.timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.sendall(P.encode({"type": "hello", "protocol": P.PROTOCOL, "version": P.VERSION,
                                    "token": self.token, "client": "waldo"}))
        reader = P.Reader(self.max_bytes)
        bodies = []
        while not bodies:
            data = self.sock.recv(65536)
            if not data:
                raise LiveLinkError("the server closed the connection during the handshake")
            bodies = reader.feed(data)
        msg = P.decode(bodies[0])
        if msg.get("type") != "welcome":
            self.sock.close()
            raise LiveLinkError(f"refused by the server: {msg.get('reason', msg)}")
        self.sock.settimeout(None)
        self._thread = threading.Thread(target=self._read, args=(self.sock, reader, bodies[1:]), daemon=True)
        self._thread.start()
        return msg

    def _read(self, sock, reader, pending):
        # the socket itself, not self.sock: close() sets that to None while this thread may be in recv
        for b in pending:
            self._dispatch(P.decode(b))
        while True:
            try:
                data = sock.recv(65536)
            except OSError:
                break
            if not data:
                break
            try:
                for b in reader.feed(data):
                    self._dispatch(P.decode(b))
            except P.ProtocolError:
                break
        with self._cv:
            self.closed = True
            self._cv.notify_all()

    def _dispatch(self, msg):
        if msg.get("type") in PUSH_TYPES:
            self.pushes.append(msg)
            return
        if msg.get("type") == "error":
            self.errors.append(msg)
        with self._cv:
            if "seq" in msg and msg.get("type") in REPLY_TYPES:
                self._acks[msg["seq"]] = (time.perf_counter(), msg)
                self._cv.notify_all()
        self.replies.put(msg)

    def _send(self, msg):
        msg.setdefault("seq", next(self._seq))
        self.sock.sendall(P.encode(msg))
        return msg["seq"]

    def send_pose(self, bones, ack=False, t=None):
        """Send one pose frame: ``{bone: {"rot": [w, x, y, z], "loc": [x, y, z]}}``; returns its seq."""
        msg = {"type": "pose", "bones": bones, "ack": ack}
        if t is not None:
            msg["t"] = t
        return self._send(msg)

    def send_values(self, values, ack=False, t=None):
        """Send element values (id → reading) for Blender's rig map; returns the seq."""
        msg = {"type": "values", "values": values, "ack": ack}
        if t is not None:
            msg["t"] = t
        return self._send(msg)

    def wait_ack(self, seq, timeout=None):
        """Wait for the reply to ``seq``: ``(perf_counter time, message)``.

        The message is an ``ack``, an ``error`` or (a pose frame replaced by a
        newer one before Blender applied it) ``dropped``.
        """
        deadline = time.perf_counter() + (self.timeout if timeout is None else timeout)
        with self._cv:
            while seq not in self._acks:
                if self.closed:
                    raise LiveLinkError("the server closed the connection")
                left = deadline - time.perf_counter()
                if left <= 0:
                    raise LiveLinkError(f"no reply to message {seq} within {self.timeout} s")
                self._cv.wait(left)
            return self._acks.pop(seq)

    def command(self, name, /, wait=True, **args):
        """Send a command; with ``wait`` return its result (raises on an error reply)."""
        seq = self._send({"type": "command", "name": name, "args": args})
        if not wait:
            return seq
        _t, msg = self.wait_ack(seq)
        if msg["type"] == "error":
            raise LiveLinkError(msg.get("reason", "refused"))
        return msg.get("result")

    def close(self):
        if self.sock is not None:
            try:
                self.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            self.sock.close()
            self.sock = None
