"""The live-link server under attack and faults (issue 10): hostile connections, floods, odd frames.

No bpy: the server is driven with a plain ``apply`` callable; every client here is a raw socket
speaking docs/protocol.md, or the real :class:`LiveLinkClient`.
"""
import json
import socket
import struct
import threading
import time

import pytest

from waldo.blender.livelink import protocol as P
from waldo.blender.livelink import server as S
from waldo.blender.livelink.client import LiveLinkClient
from waldo.blender.livelink.server import LiveLinkServer

TOKEN = "a-token-of-16-chars-or-more"


def _frame(obj):
    body = obj if isinstance(obj, bytes) else json.dumps(obj).encode()
    return struct.pack(">I", len(body)) + body


def _hello(token=TOKEN):
    return _frame({"type": "hello", "protocol": "waldo-live", "version": 1, "token": token})


def _read_all(s, timeout=3.0):
    """Messages until the server closes ``s`` (or ``timeout``): (list of dicts, closed)."""
    s.settimeout(timeout)
    r, out = P.Reader(1 << 20), []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            data = s.recv(65536)
        except socket.timeout:
            return out, False
        except OSError:
            return out, True
        if not data:
            return out, True
        out += [json.loads(b) for b in r.feed(data)]
    return out, False


class Ticker:
    """Stands in for Blender's timer: ticks the server on a thread until stopped."""

    def __init__(self, server):
        self.server, self.stop = server, threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self.stop.is_set():
            self.server.tick()
            time.sleep(0.0005)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(5)


@pytest.fixture()
def make_server():
    made = []

    def make(apply=lambda msg: None, **kw):
        s = LiveLinkServer(TOKEN, apply, port=0, **kw)
        s.start()
        made.append(s)
        return s
    yield make
    for s in made:
        s.stop()


def _good_client_works(server, timeout=3.0):
    c = LiveLinkClient(TOKEN, port=server.address[1], timeout=timeout)
    c.connect()
    with Ticker(server):
        c.command("ping")              # raises on an error reply or a timeout
    c.close()


def test_half_frames_time_out_and_are_capped(make_server):
    """200 connections holding half a hello were kept forever: now at most max_handshakes wait, and
    each is closed with an error once its hello_timeout_s has passed."""
    server = make_server(hello_timeout_s=0.4, max_handshakes=4)
    port = server.address[1]
    socks = []
    for _ in range(30):
        s = socket.create_connection(("127.0.0.1", port), timeout=3)
        s.sendall(struct.pack(">I", 100) + b'{"type": "hel')        # a frame that never completes
        socks.append(s)
    end = time.monotonic() + 2
    while server.connections > 4 and time.monotonic() < end:
        time.sleep(0.01)
    assert server.connections <= 4                      # the oldest waiting ones made room
    t0 = time.monotonic()
    for s in socks:                                      # every one is told why, then closed
        msgs, closed = _read_all(s, 3.0)
        assert closed and msgs and msgs[-1]["type"] == "error"
        assert "no hello" in msgs[-1]["reason"] or "closed to make room" in msgs[-1]["reason"]
        s.close()
    assert time.monotonic() - t0 < 2.0
    end = time.monotonic() + 1
    while server.connections and time.monotonic() < end:
        time.sleep(0.01)
    st = server.stats
    assert server.connections == 0 and st["hello_timeouts"] >= 4 and st["evicted"] >= 26 and st["accept_paused"]
    _good_client_works(server)


def test_accept_survives_a_connection_whose_setup_raises(make_server, monkeypatch):
    """A failure while setting up one connection (no thread, no memory) used to kill the accept thread."""
    real, calls = S._Conn, []

    def flaky(*a, **k):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("can't start new thread")
        return real(*a, **k)
    monkeypatch.setattr(S, "_Conn", flaky)
    server = make_server()
    s = socket.create_connection(("127.0.0.1", server.address[1]), timeout=3)
    _msgs, closed = _read_all(s, 3.0)
    assert closed                                   # that one is closed ...
    s.close()
    _good_client_works(server)                      # ... and the next is served
    assert len(calls) == 2


def test_listen_backlog_holds_a_burst_of_connects(monkeypatch):
    """With the server not accepting (busy), the kernel must still complete a burst of 40 connects;
    with the old backlog of 4 only 5 completed and the rest waited a 1 s SYN retry."""
    for name in ("_loop", "_accept"):                 # the I/O thread does nothing here
        monkeypatch.setattr(LiveLinkServer, name, lambda self: None, raising=False)
    server = LiveLinkServer(TOKEN, lambda m: None, port=0)
    port = server.start()[1]
    socks, ok = [], 0
    try:
        for _ in range(40):
            s = socket.socket()
            s.settimeout(0.3)
            try:
                s.connect(("127.0.0.1", port))
                ok += 1
            except OSError:
                pass
            socks.append(s)
    finally:
        for s in socks:
            s.close()
        server.running = False
        for sock in (server._sock, server._wake_r, server._wake_w):
            sock.close()
        server._sel.close()
    assert ok == 40


def test_too_many_clients_are_refused(make_server):
    server = make_server(max_clients=2)
    a, b = LiveLinkClient(TOKEN, port=server.address[1]), LiveLinkClient(TOKEN, port=server.address[1])
    a.connect()
    b.connect()
    s = socket.create_connection(("127.0.0.1", server.address[1]), timeout=3)
    s.sendall(_hello())
    msgs, closed = _read_all(s)
    s.close()
    assert closed and msgs[-1]["type"] == "error" and "too many clients" in msgs[-1]["reason"]
    a.close()
    end = time.monotonic() + 2
    while server.clients > 1 and time.monotonic() < end:
        time.sleep(0.01)
    _good_client_works(server)
    b.close()


def test_wrong_tokens_are_throttled_and_short_tokens_refused(make_server):
    server = make_server(token_delay_s=0.4)
    port = server.address[1]
    times = []
    for _ in range(3):
        s = socket.create_connection(("127.0.0.1", port), timeout=3)
        t0 = time.monotonic()
        s.sendall(_hello("guess-" + "x" * 12))
        msgs, closed = _read_all(s)
        times.append(time.monotonic() - t0)
        assert closed and msgs[-1]["reason"] == "wrong token"
        s.close()
    assert times[1] >= 0.35 and times[2] >= 0.35          # one guess per token_delay_s at most
    assert server.stats["wrong_tokens"] == 3
    _good_client_works(server)                             # the right token still gets in
    from waldo.blender.livelink.server import check_token
    with pytest.raises(ValueError, match="16 characters"):
        check_token("short-token")
    assert check_token("x" * 16) == "x" * 16


@pytest.mark.parametrize("case", ["deep_before_hello", "deep_after_hello", "surrogate_token", "surrogate_bone"])
def test_reader_crashes_become_documented_refusals(make_server, case):
    """Deep nesting (RecursionError) and a lone surrogate (UnicodeEncodeError) killed the reader thread
    with no reply; now each is an error reply, counted, and the connection stays as the docs say."""
    got = []
    server = make_server(apply=got.append)
    deep = b'{"type": "pose", "seq": 3, "bones": ' + b"[" * 1500 + b"]" * 1500 + b"}"
    surrogate_hello = b'{"type": "hello", "protocol": "waldo-live", "version": 1, "token": "\\ud800abc"}'
    surrogate_bone = b'{"type": "pose", "seq": 3, "bones": {"\\udc80": {"loc": [0, 0, 0]}}}'
    s = socket.create_connection(("127.0.0.1", server.address[1]), timeout=3)
    if case == "deep_before_hello":
        s.sendall(_frame(deep))
    elif case == "surrogate_token":
        s.sendall(_frame(surrogate_hello))
    else:
        s.sendall(_hello() + _frame(deep if case == "deep_after_hello" else surrogate_bone)
                  + _frame({"type": "command", "seq": 4, "name": "ping", "args": {}}))
    with Ticker(server):
        msgs, closed = _read_all(s, 1.0)
    s.close()
    errors = [m for m in msgs if m["type"] == "error"]
    assert len(errors) == 1 and server.stats["refused"] == 1 and server.stats["internal_errors"] == 0
    reason = errors[0]["reason"]
    if case.startswith("deep"):
        assert "nests too deeply" in reason
    else:
        assert "UTF-8" in reason
    if case in ("deep_before_hello", "surrogate_token"):      # a failed handshake closes the connection
        assert closed and got == []
    else:                                                     # after the welcome it stays open
        assert not closed and [m["type"] for m in msgs] == ["welcome", "error", "ack"]
        assert [m["seq"] for m in got] == [4]
        assert errors[0].get("seq") == (3 if case == "surrogate_bone" else None)   # unparsable: no seq known
    _good_client_works(server)


def test_every_acked_pose_frame_gets_a_reply_even_when_dropped(make_server):
    """A burst of 300 pose frames asking for acks, Blender too slow: 64 of 300 were answered before;
    now each is answered ``ack`` (applied) or ``dropped`` (replaced by a newer frame)."""
    applied = []
    server = make_server(apply=applied.append, max_pose_frames=8)
    c = LiveLinkClient(TOKEN, port=server.address[1], timeout=5)
    c.connect()
    seqs = [c.send_pose({"Base": {"rot": [1, 0, 0, 0]}}, ack=True) for _ in range(300)]
    end = time.monotonic() + 5
    while server.stats["received"] < 300 and time.monotonic() < end:
        time.sleep(0.005)                                     # Blender busy: nothing ticks meanwhile
    with Ticker(server):
        replies = {s: c.wait_ack(s, timeout=5)[1]["type"] for s in seqs}
    kinds = list(replies.values())
    assert kinds.count("ack") == len(applied) and kinds.count("dropped") == 300 - len(applied)
    assert kinds.count("dropped") == server.stats["dropped"] >= 300 - 8 - 1
    assert [m["seq"] for m in applied] == sorted(s for s, k in replies.items() if k == "ack")
    c.close()


def test_a_client_that_never_reads_is_disconnected(make_server):
    """An authenticated client that never read grew the server by tens of MB of acks; now its unsent
    replies are bounded and it is disconnected, while another client is served."""
    big = "r" * 1000
    server = make_server(apply=lambda msg: big, max_out_bytes=64 * 1024)
    port = server.address[1]
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect(("127.0.0.1", port))
    s.sendall(_hello())
    ping = _frame({"type": "command", "seq": 1, "name": "ping", "args": {}})
    peak = 0
    with Ticker(server):
        s.settimeout(0.5)
        t_end = time.monotonic() + 20
        try:
            while time.monotonic() < t_end:                  # 20 000 pings = 20 MB of replies at most
                s.sendall(ping * 100)
                peak = max([peak] + [len(c.out) for c in list(server._conns)])
                if server.stats["slow_clients"]:
                    break
        except OSError:
            pass
        end = time.monotonic() + 3
        while server.connections and time.monotonic() < end:
            time.sleep(0.01)
        assert server.stats["slow_clients"] == 1 and server.connections == 0
        assert peak <= 64 * 1024 + 2000
        _good_client_works(server)
    s.close()


def test_a_flooding_client_does_not_starve_another(make_server):
    """A client flooding commands is read only as fast as Blender applies them: the queue stays
    bounded and a second client's frames still get through promptly."""
    server = make_server(max_inflight=16)
    port = server.address[1]
    flood = LiveLinkClient(TOKEN, port=port)
    flood.connect()
    stop = threading.Event()

    def pump():
        ping = _frame({"type": "command", "seq": 1, "name": "ping", "args": {}})
        while not stop.is_set():
            try:
                flood.sock.sendall(ping * 50)
            except OSError:
                return
    th = threading.Thread(target=pump, daemon=True)
    th.start()
    try:
        good = LiveLinkClient(TOKEN, port=port)
        good.connect()
        with Ticker(server):
            for _ in range(20):
                seq = good.send_pose({"B": {"loc": [0, 0, 0]}}, ack=True)
                assert good.wait_ack(seq, timeout=2)[1]["type"] == "ack"
                assert server.pending() <= 16 + 64 + 2
        good.close()
    finally:
        stop.set()
        flood.close()
        th.join(5)


def test_a_large_frame_right_behind_the_hello_is_served(make_server):
    """Frames are limited to 4096 bytes only before the welcome: one pipelined right behind the hello
    (in the same packet) is held until the hello is handled, then judged by the full limit."""
    got = []
    server = make_server(apply=got.append)
    big = {"type": "pose", "seq": 7, "ack": True, "bones": {f"b{i:04d}": {"loc": [0, 0, 0]} for i in range(400)}}
    assert len(json.dumps(big)) > 4096
    s = socket.create_connection(("127.0.0.1", server.address[1]), timeout=3)
    s.sendall(_hello() + _frame(big))
    with Ticker(server):
        msgs, closed = _read_all(s, 1.0)
    s.close()
    assert [m["type"] for m in msgs] == ["welcome", "ack"] and not closed and len(got[0]["bones"]) == 400


def test_a_command_flood_is_read_only_at_the_command_budget(make_server):
    """A greeted client flooding pings made Blender's main thread apply them as fast as it could (all
    its CPU, so a good client's frames waited for the scheduler); now a connection's commands are
    budgeted (burst, then ``command_rate`` per second) and a pose frame of another client still passes."""
    applied = []
    server = make_server(apply=lambda msg: applied.append((time.monotonic(), msg["type"])),
                         command_rate=100.0, command_burst=10)
    port = server.address[1]
    flood = socket.create_connection(("127.0.0.1", port))
    flood.sendall(_hello())
    flood.sendall(_frame({"type": "command", "seq": 1, "name": "ping", "args": {}}) * 200)
    good = LiveLinkClient(TOKEN, port=port, timeout=2)
    good.connect()
    with Ticker(server):
        t0 = time.monotonic()
        time.sleep(0.5)
        seq = good.send_pose({"B": {"loc": [0, 0, 0]}}, ack=True)
        assert good.wait_ack(seq)[1]["type"] == "ack"
        pings = [t for t, kind in applied if kind == "command" and t - t0 <= 0.5]
    # 10 at once, then one per 10 ms: about 60 in 0.5 s (not 200), and the reading only paused
    assert 10 + 0.2 * 100 <= len(pings) <= 10 + 0.5 * 100 + 5
    assert server.stats["throttled"] > 0 and flood.fileno() != -1 and server.connections == 2
    good.close()
    flood.close()


def test_tick_reads_a_frame_itself_when_the_io_thread_is_not_scheduled(make_server):
    """The hand-off: a frame sent between two ticks is applied by the next tick, without waiting for
    the I/O thread to run (here it is kept from running at all)."""
    applied = []
    server = make_server(apply=applied.append)
    c = LiveLinkClient(TOKEN, port=server.address[1], timeout=2)
    c.connect()
    server._step = lambda: time.sleep(0.01)     # the I/O thread's loop now does nothing
    server._wake()                               # (once the select it is in returns)
    time.sleep(0.05)
    c.send_pose({"B": {"loc": [0.5, 0, 0]}})
    end = time.monotonic() + 2
    while not applied and time.monotonic() < end:
        server.tick()
        time.sleep(0.001)
    assert [m["bones"] for m in applied] == [{"B": {"loc": [0.5, 0, 0]}}]
    c.close()
