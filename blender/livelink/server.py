"""The live-link listener: one network thread receives, ``tick()`` applies on the main thread.

One I/O thread runs a :mod:`selectors` loop over the listening socket and every
connection (non-blocking sockets, no thread per client).  It only frames, parses
and validates (:mod:`.protocol`) and puts valid messages in a bounded queue;
nothing touches Blender there.  ``tick()`` — run from ``bpy.app.timers`` on
Blender's main thread, or directly by tests — first takes what greeted clients
with nothing waiting have sent since (a non-blocking look at the same selector,
so a frame that arrives between two ticks is applied by the next one without
waiting for the I/O thread to be scheduled), then pops messages (each
connection's in arrival order, connections taking turns, so a flooding one
cannot starve another) and hands each to the ``apply`` callable.  Both threads
handle connections under one lock (the main thread never waits for it).

Limits (docs/protocol.md, "Limits"): at most ``max_clients`` greeted clients and
``max_handshakes`` connections still waiting to greet (the oldest waiting one is
closed to make room for a new one); a hello must arrive within
``hello_timeout_s``; after a wrong token no token is compared for
``token_delay_s`` (hellos wait); a connection has at most ``max_pose_frames``
pose frames waiting (its oldest is dropped, answered ``dropped`` when it asked
for an ack) and ``max_inflight`` commands waiting (beyond, the server stops
reading it until Blender catches up); a connection's commands are budgeted
(``command_rate`` per second, bursts of ``command_burst``: a person's presses
and voice come nowhere near; beyond, its reading pauses until the budget
refills), so a client flooding commands cannot take the CPU a good client's
frames need; a client whose replies not yet taken
(the server's buffer plus the kernel's send queue, SIOCOUTQ) exceed
``max_out_bytes`` does not read them and is disconnected.  Refused messages are
logged with their reason (rate-limited), counted and answered with an ``error``
message; the server keeps serving whatever one connection sends or raises.
This module imports no bpy: ``apply`` is supplied by :mod:`.apply`.
"""
from __future__ import annotations

import array
import collections
import errno
import hmac
import logging
import selectors
import socket
import threading
import time

from . import protocol as P

try:                                # SIOCOUTQ, to see a client that does not read (Linux, macOS)
    import fcntl
    import termios
except ImportError:                 # Windows: only the server's own buffer is bounded
    pass

log = logging.getLogger("waldo.livelink")

MIN_TOKEN_CHARS = 16
HELLO_MAX_BYTES = 4096          # a hello is small: before it, a connection may not buffer more
_RECV = 65536
_ACCEPT_ERRORS = (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM)


def check_token(token, min_chars=MIN_TOKEN_CHARS):
    """Refuse a token too short to resist guessing (raises ``ValueError``); returns it."""
    if not isinstance(token, str) or len(token) < min_chars:
        raise ValueError(f"the live-link token must be at least {min_chars} characters long")
    return token


def _kernel_queued(sock):
    """Bytes the kernel still holds for ``sock``'s peer (sent but not taken; Linux SIOCOUTQ), else 0."""
    try:
        buf = array.array("i", [0])
        fcntl.ioctl(sock, termios.TIOCOUTQ, buf, True)
        return buf[0]
    except (OSError, ValueError, NameError):
        return 0


def _printable(text, limit=400):
    """``text`` safe for any log stream and JSON encoder: lone surrogates escaped, at most ``limit`` chars."""
    text = str(text)
    if len(text) > limit:
        text = text[:limit] + "..."
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


class _Conn:
    """One client connection: buffers and counters, driven by the server's I/O thread."""

    def __init__(self, server, sock, peer, now):
        self.server, self.sock, self.peer = server, sock, peer
        self.reader = P.Reader(min(HELLO_MAX_BYTES, server.max_bytes))
        self.out = bytearray()
        self.lock = threading.Lock()
        self.authed = False
        self.open = True
        self.closing = False          # close once the replies already queued are sent
        self.opened = now
        self.bodies = collections.deque()   # a framed body not yet handled (its hello parked)
        self.parked = False           # its hello waits for the token gate
        self.q = collections.deque()  # its validated messages waiting for tick(), in arrival order
        self.turn = False             # it is in the server's turn order
        self.queued = 0               # its commands waiting in the server queue
        self.poses = 0                # its pose frames waiting in the server queue
        self.reading = True
        self.slow = False             # its replies piled up beyond the bound: to be dropped
        self.sent = 0                 # replies queued so far
        self.deadline = None          # a closing connection is dropped at this time (monotonic s)
        self.tokens = float(server.command_burst)   # its command budget (token bucket)
        self.tokens_t = now
        self.throttled_until = 0.0    # its reading waits for the budget until then (monotonic s)
        self.events = 0               # the selector events it is registered for

    def send(self, msg):
        """Queue one reply; sent at once when the socket takes it (any thread)."""
        try:
            data = P.encode(msg)
        except (TypeError, ValueError) as e:
            data = P.encode({"type": "error", "seq": msg.get("seq"), "reason": f"unencodable reply: {e}"})
        with self.lock:
            if not self.open or self.slow:
                return
            self.sent += 1
            if not self.out:
                try:
                    n = self.sock.send(data)
                except (BlockingIOError, InterruptedError):
                    n = 0
                except OSError:
                    n = len(data)         # the socket is gone: the I/O thread sees it on its next read
                data = data[n:]
            self.out += data
            waiting = len(self.out)
            if self.sent % 16 == 0 or waiting:      # replies the client has not taken, kernel's included
                waiting += _kernel_queued(self.sock)
            over = waiting > self.server.max_out_bytes
            if not over and not self.out:
                return
        if over:
            self.server._slow(self)
        else:
            self.server._poke(self)


class LiveLinkServer:
    """Loopback listener feeding a bounded queue drained by :meth:`tick`.

    Parameters
    ----------
    token : str
        Shared secret every client must present in its hello (non-empty;
        :func:`check_token` is the start-up check of at least 16 characters).
    apply : callable(msg) -> object
        Applies one validated message (runs inside :meth:`tick`); an exception
        refuses the message with its text as the reason.
    host : str
        Bind address (default ``127.0.0.1``; anything else only if the user asks).
    port : int
        TCP port (0 = any free port; see :attr:`address`).
    max_bytes : int
        Largest message body accepted after the welcome (bytes).
    max_pose_frames : int
        Pose frames of one connection kept waiting at most; beyond, its oldest is dropped.
    max_clients, max_handshakes : int
        Greeted connections at most; connections waiting to greet at most.
    hello_timeout_s : float
        Seconds a new connection has to deliver its hello.
    token_delay_s : float
        Seconds after a wrong token during which no token is compared.
    max_inflight : int
        Commands of one connection waiting at most before its reading pauses.
    max_out_bytes : int
        Reply bytes one connection has not taken (ours and the kernel's) at most; beyond, it
        is disconnected.
    command_rate, command_burst : float, int
        Commands per second one connection may send in the long run, and in a burst; beyond,
        the server stops reading it until its budget refills.
    backlog : int
        Listen backlog (connections the kernel holds before they are accepted).
    """

    def __init__(self, token, apply, host="127.0.0.1", port=P.DEFAULT_PORT, max_bytes=P.DEFAULT_MAX_BYTES,
                 max_pose_frames=64, max_clients=4, max_handshakes=4, hello_timeout_s=2.0, token_delay_s=0.5,
                 max_inflight=16, max_out_bytes=256 * 1024, backlog=128, command_rate=100.0, command_burst=50):
        if not token:
            raise ValueError("the live link needs a non-empty token")
        self.token, self.apply = token, apply
        self.host, self.port = host, port
        self.max_bytes, self.max_pose_frames = max_bytes, max_pose_frames
        self.max_clients, self.max_handshakes = max_clients, max_handshakes
        self.hello_timeout_s, self.token_delay_s = hello_timeout_s, token_delay_s
        self.max_inflight, self.max_out_bytes, self.backlog = max_inflight, max_out_bytes, backlog
        self.command_rate, self.command_burst = float(command_rate), command_burst
        self.min_greet_s = 0.1          # a waiting connection is not evicted before it had this long to greet
                                        # (while all have waited less, accepting pauses)
        self.running = False
        self.stats = collections.Counter()
        self.refusals = collections.deque(maxlen=100)      # (time, peer, reason)
        self._turns = collections.deque()    # connections with messages waiting, in turn order
        self._n = 0                            # messages waiting, all connections
        self._lock = threading.Lock()          # the message queue
        self._io_lock = threading.Lock()       # connections and the selector (I/O thread, tick's read)
        self._conns = set()
        self._sock = None
        self._thread = None
        self._sel = None
        self._wake_r = self._wake_w = None
        self._dirty = collections.deque()        # connections whose interest or state changed
        self._gate = 0.0                         # no token compared before this time (monotonic s)
        self._accept_paused_until = 0.0
        self._log_window = (0.0, 0)              # (window start, refusals logged in it)
        self._log_quiet = 0
        self._last_busy = -1e9

    # ------------------------------------------------------------ lifecycle
    def start(self):
        """Bind and start serving; returns ``(host, port)`` actually bound."""
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((self.host, self.port))
            s.listen(self.backlog)
            s.setblocking(False)
        except OSError:
            s.close()
            raise
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._sel = selectors.DefaultSelector()
        self._sel.register(s, selectors.EVENT_READ, "listen")
        self._sel.register(self._wake_r, selectors.EVENT_READ, "wake")
        self._sock, self.running = s, True
        self._thread = threading.Thread(target=self._loop, name="waldo-live-io", daemon=True)
        self._thread.start()
        log.info("live link listening on %s:%d", *self.address)
        return self.address

    @property
    def address(self):
        return self._sock.getsockname()[:2] if self._sock else (self.host, self.port)

    @property
    def clients(self):
        return sum(1 for c in list(self._conns) if c.authed)

    @property
    def connections(self):
        """Connections open now (greeted or not)."""
        return len(self._conns)

    def push(self, msg):
        """Send ``msg`` (a dict) to every greeted client; returns how many (Blender's own messages, e.g.
        ``follow``: docs/protocol.md).  Any thread; a client that does not read is dropped as for replies."""
        conns = [c for c in list(self._conns) if c.authed and not c.closing]
        for c in conns:
            c.send(msg)
        return len(conns)

    def stop(self):
        """Stop listening and close every connection (queued messages are discarded)."""
        self.running = False
        self._wake()
        if self._thread:
            self._thread.join(timeout=2)
        self._thread = None
        with self._lock:
            for c in self._turns:
                c.q.clear()
                c.turn = False
            self._turns.clear()
            self._n = 0

    def _wake(self):
        try:
            self._wake_w.send(b"x")
        except (OSError, AttributeError):
            pass

    def _poke(self, conn):
        """Ask the I/O thread to look at ``conn`` again (any thread)."""
        self._dirty.append(conn)
        if threading.current_thread() is not self._thread:
            self._wake()

    # ------------------------------------------------------------ I/O thread
    def _loop(self):
        try:
            while self.running:
                try:
                    self._step()
                except Exception:       # noqa: BLE001 - the loop must survive anything one step raises
                    self.stats["internal_errors"] += 1
                    log.exception("live link: internal error (still serving)")
                    time.sleep(0.01)
        finally:
            with self._io_lock:
                for c in list(self._conns):
                    self._drop(c)
                for s in (self._sock, self._wake_r, self._wake_w):
                    if s is not None:
                        s.close()
                self._sel.close()
                self._sock = None

    def _step(self):
        with self._io_lock:                 # (tick's read may close connections meanwhile)
            timeout = self._timeout(time.monotonic())
        events = self._sel.select(timeout)
        with self._io_lock:
            self._events(events)
            self._housekeeping(time.monotonic())

    def _events(self, events):
        for key, mask in events:
            if key.data == "listen":
                self._accept()
            elif key.data == "wake":
                try:
                    while self._wake_r.recv(4096):
                        pass
                except (BlockingIOError, InterruptedError):
                    pass
            else:
                conn = key.data
                self._guard(conn, self._io, conn, mask)

    def _timeout(self, now):
        t = 0.25
        for c in self._conns:
            if not c.authed and not c.parked and not c.closing:
                t = min(t, c.opened + self.hello_timeout_s - now)
            if c.deadline is not None:
                t = min(t, c.deadline - now)
            if c.throttled_until:
                t = min(t, c.throttled_until - now)
        if any(c.parked for c in self._conns):
            t = min(t, self._gate - now)
        if self._accept_paused_until:
            t = min(t, self._accept_paused_until - now)
        return max(t, 0.0) if not self._dirty else 0.0

    def _guard(self, conn, fn, *args):
        """Run ``fn(*args)`` for one connection; anything it raises closes that connection only."""
        try:
            fn(*args)
        except Exception as e:          # noqa: BLE001
            self.stats["internal_errors"] += 1
            log.exception("live link: internal error on %s (connection closed)", conn.peer)
            self._refuse(conn, f"internal error: {type(e).__name__}", fatal=True)

    def _waiting(self):
        """Connections still to greet (and not being closed), oldest first."""
        return sorted((c for c in self._conns if not c.authed and not c.closing), key=lambda c: c.opened)

    def _pause_accept(self, until):
        """Stop accepting until ``until`` (monotonic s): the kernel's backlog holds new connects meanwhile."""
        if not self._accept_paused_until:
            self._sel.unregister(self._sock)
        self._accept_paused_until = until

    def _accept(self):
        now = time.monotonic()
        while self.running:
            waiting = self._waiting()
            if len(waiting) >= self.max_handshakes and now - waiting[0].opened < self.min_greet_s:
                self.stats["accept_paused"] += 1        # a connect storm: take the next ones a bit later
                self._pause_accept(waiting[0].opened + self.min_greet_s)
                return
            try:
                sock, peer = self._sock.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as e:
                if e.errno in _ACCEPT_ERRORS:      # out of descriptors or memory: wait, keep listening
                    self.stats["accept_errors"] += 1
                    log.warning("live link: cannot accept a connection (%s); retrying", e.strerror or e)
                    self._pause_accept(now + 0.1)
                return
            try:
                self._setup(sock, f"{peer[0]}:{peer[1]}", now)
            except Exception as e:      # noqa: BLE001 - whatever setup raises, keep accepting
                self.stats["setup_errors"] += 1
                log.warning("live link: could not set up a connection from %s: %s", peer, _printable(e))
                try:
                    sock.close()
                except OSError:
                    pass

    def _setup(self, sock, peer, now):
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        waiting = self._waiting()
        conn = _Conn(self, sock, peer, now)
        if len(waiting) >= self.max_handshakes:              # (each has had min_greet_s: see _accept)
            self.stats["evicted"] += 1                        # make room: the oldest had the longest to greet
            self._refuse(waiting[0], f"closed to make room: no hello within {now - waiting[0].opened:.2f} s "
                                     f"while {len(waiting)} connections waited", fatal=True)
        conn.events = selectors.EVENT_READ
        self._sel.register(sock, conn.events, conn)
        self._conns.add(conn)
        self.stats["connections"] += 1

    def _io(self, conn, mask):
        if mask & selectors.EVENT_WRITE and conn.open:
            self._flush(conn)
        if mask & selectors.EVENT_READ and conn.open and conn.reading:
            try:
                data = conn.sock.recv(_RECV)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                data = b""
            if not data:
                self._drop(conn)
                return
            conn.reader.feed(data, 0)                  # framed as it is handled (_handle_bodies)
            self._handle_bodies(conn)

    def _flush(self, conn):
        with conn.lock:
            if conn.out:
                try:
                    n = conn.sock.send(conn.out)
                except (BlockingIOError, InterruptedError):
                    n = 0
                except OSError:
                    conn.out.clear()
                    n = 0
                    conn.closing = True
                del conn.out[:n]
            done = not conn.out
        if done and conn.closing:
            self._drop(conn)
        else:
            self._interest(conn)

    def _interest(self, conn):
        if not conn.open:
            return
        want = (selectors.EVENT_READ if conn.reading else 0) | (selectors.EVENT_WRITE if conn.out else 0)
        if want != conn.events:
            if conn.events and want:
                self._sel.modify(conn.sock, want, conn)
            elif want:
                self._sel.register(conn.sock, want, conn)
            else:
                self._sel.unregister(conn.sock)
            conn.events = want

    def _drop(self, conn):
        """Close ``conn`` now, unsent replies discarded."""
        with conn.lock:
            if not conn.open:
                return
            conn.open = False
            conn.out.clear()
        if conn.events:
            try:
                self._sel.unregister(conn.sock)
            except (KeyError, ValueError):
                pass
            conn.events = 0
        try:
            conn.sock.close()
        except OSError:
            pass
        self._conns.discard(conn)

    def _close_after_flush(self, conn, linger_s=1.0):
        conn.closing = True
        conn.reading = False
        conn.parked = False
        conn.bodies.clear()
        conn.deadline = time.monotonic() + linger_s
        self._flush(conn)

    def _slow(self, conn):
        """``conn`` let its replies pile up beyond the bound: it does not read; disconnect it."""
        with conn.lock:
            if not conn.open or conn.slow:
                return
            conn.slow = True
            conn.out.clear()                # a client that does not read gets no more
        self.stats["slow_clients"] += 1
        self._refused(conn.peer, f"the client does not read its replies (over {self.max_out_bytes} bytes waiting);"
                                 " disconnected")
        self._dirty.append(conn)
        self._wake()

    def _housekeeping(self, now):
        for c in self._conns:
            if c.throttled_until and now >= c.throttled_until:
                c.throttled_until = 0.0             # its command budget has refilled: read it again
                self._dirty.append(c)
        while self._dirty:
            conn = self._dirty.popleft()
            if not conn.open:
                continue
            if conn.slow:
                self._drop(conn)
                continue
            if conn.authed and not conn.reading and not conn.closing and conn.queued < self.max_inflight // 2 + 1 \
                    and not conn.throttled_until:
                conn.reading = True
                self.stats["resumed"] += 1
                self._handle_bodies(conn)
            self._interest(conn)
        if self._accept_paused_until and now >= self._accept_paused_until:
            self._accept_paused_until = 0.0
            self._sel.register(self._sock, selectors.EVENT_READ, "listen")
        for c in list(self._conns):
            if c.deadline is not None and now >= c.deadline:
                self._drop(c)                       # a refused client that does not take its error
            elif c.open and not c.authed and not c.parked and not c.closing \
                    and now - c.opened > self.hello_timeout_s:
                self.stats["hello_timeouts"] += 1
                self._refuse(c, f"no hello within {self.hello_timeout_s:g} s", fatal=True)
        for c in sorted((c for c in self._conns if c.parked), key=lambda c: c.opened):
            if time.monotonic() < self._gate:
                break
            c.parked = False
            c.reading = True
            self._guard(c, self._handle_bodies, c)
            self._interest(c)

    # ------------------------------------------------------------ messages (I/O thread)
    def _refuse(self, conn, reason, seq=None, fatal=False):
        self._refused(conn.peer, reason)
        msg = {"type": "error", "reason": _printable(reason)}
        if seq is not None:
            msg["seq"] = seq
        conn.send(msg)
        if fatal:
            self._close_after_flush(conn)

    def _handle_bodies(self, conn):
        """Handle ``conn``'s messages in order until it has none or must wait (paused, parked, closing).

        Bodies are framed one at a time from what was received, with the limit of the moment
        (4096 bytes before the welcome, ``max_bytes`` after), so what a paused or refused
        connection sent costs nothing more.
        """
        while conn.open and not conn.closing and not conn.parked:
            if conn.authed and (conn.queued >= self.max_inflight or conn.throttled_until):
                conn.reading = False              # back-pressure: read again once Blender caught up
                self.stats["paused" if not conn.throttled_until else "throttled"] += 1
                self._interest(conn)
                return
            if not conn.bodies:
                try:
                    conn.bodies.extend(conn.reader.feed(b"", 1))
                except P.ProtocolError as e:
                    self._refuse(conn, str(e), fatal=True)      # framing lost: close this connection
                    return
                if not conn.bodies:
                    return
            self._handle(conn, conn.bodies.popleft())

    def _spend(self, conn):
        """Take one command from ``conn``'s budget; an empty budget pauses its reading until it refills."""
        now = time.monotonic()
        conn.tokens = min(float(self.command_burst), conn.tokens + (now - conn.tokens_t) * self.command_rate)
        conn.tokens_t = now
        conn.tokens -= 1.0
        if conn.tokens < 0.0:
            conn.throttled_until = now + -conn.tokens / self.command_rate

    def _handle(self, conn, body):
        seq = None
        try:
            raw = P.decode(body)
            seq = P.seq_of(raw)
            msg = P.validate(raw)
        except P.ProtocolError as e:
            self._refuse(conn, str(e), seq, fatal=not conn.authed)
            return
        if not conn.authed:
            self._greet(conn, msg, seq, body)
            return
        if msg["type"] == "hello":
            self._refuse(conn, "already greeted", seq)
            return
        if msg["type"] not in P.POSE_TYPES:
            self._spend(conn)
        self._enqueue(conn, msg)

    def _greet(self, conn, msg, seq, body):
        if msg["type"] != "hello":
            self._refuse(conn, "the first message must be a hello", seq, fatal=True)
            return
        if time.monotonic() < self._gate:          # a wrong token was tried lately: wait
            conn.parked = True
            conn.reading = False                   # nothing more from it until its hello is answered
            conn.bodies.appendleft(body)
            self.stats["hellos_delayed"] += 1
            self._interest(conn)
            return
        if not hmac.compare_digest(msg["token"].encode("utf-8"), self.token.encode("utf-8")):
            self._gate = time.monotonic() + self.token_delay_s
            self.stats["wrong_tokens"] += 1
            self._refuse(conn, "wrong token", fatal=True)
            return
        if self.clients >= self.max_clients:
            self.stats["too_many_clients"] += 1
            self._refuse(conn, f"too many clients (at most {self.max_clients})", fatal=True)
            return
        conn.authed = True
        conn.reader.max_bytes = self.max_bytes
        conn.send({"type": "welcome", "protocol": P.PROTOCOL, "version": P.VERSION,
                   "max_bytes": self.max_bytes})

    def _refused(self, peer, reason):
        reason = _printable(reason)
        self.stats["refused"] += 1
        self.refusals.append((time.time(), peer, reason))
        now = time.monotonic()
        start, n = self._log_window
        if now - start > 1.0:
            if self._log_quiet:
                log.warning("live link: %d more refusals in the last second were not logged", self._log_quiet)
            start, n, self._log_quiet = now, 0, 0
        if n < 20:
            log.warning("live link: refused a message from %s: %s", peer, reason)
        else:
            self._log_quiet += 1
        self._log_window = (start, n + 1)

    def _enqueue(self, conn, msg):
        dropped = None
        with self._lock:
            self.stats["received"] += 1
            if msg["type"] in P.POSE_TYPES:
                if conn.poses >= self.max_pose_frames:
                    for i, m in enumerate(conn.q):
                        if m["type"] in P.POSE_TYPES:
                            del conn.q[i]
                            conn.poses -= 1
                            self._n -= 1
                            self.stats["dropped"] += 1
                            dropped = m
                            break
                conn.poses += 1
            else:
                conn.queued += 1
            conn.q.append(msg)
            self._n += 1
            if not conn.turn:
                conn.turn = True
                self._turns.append(conn)
        if dropped is not None and dropped.get("ack"):
            conn.send({"type": "dropped", "seq": dropped["seq"],
                       "reason": "a newer pose frame replaced it before Blender applied it"})

    def pending(self):
        with self._lock:
            return self._n

    def _pop(self):
        """The next message: connections take turns, each one's messages in arrival order."""
        with self._lock:
            if not self._turns:
                return None
            conn = self._turns.popleft()
            msg = conn.q.popleft()
            self._n -= 1
            if conn.q:
                self._turns.append(conn)
            else:
                conn.turn = False
            if msg["type"] in P.POSE_TYPES:
                conn.poses -= 1
            else:
                conn.queued -= 1
        if not conn.reading and conn.authed:
            self._poke(conn)
        return conn, msg

    # ------------------------------------------------------------ main thread
    def _read_now(self):
        """Read greeted connections that have nothing waiting, if the I/O thread is not at it (main thread).

        A connection with messages still queued (a flooding one) is left to the I/O thread, so the
        main thread spends its time applying, not parsing floods.
        """
        if not self.running or not self._io_lock.acquire(blocking=False):
            return
        try:
            ready = [(key, mask) for key, mask in self._sel.select(0)
                     if not isinstance(key.data, str) and key.data.authed and not key.data.q]   # not listen/wake
            self._events(ready)
        except (OSError, ValueError):       # the selector closed under us: the server is stopping
            return
        finally:
            self._io_lock.release()
        if self._dirty:
            self._wake()

    def tick(self, budget_s=0.008, active_interval_s=0.001, idle_interval_s=0.01, idle_after_s=0.5):
        """Apply queued messages in order (main thread); returns seconds until the next tick.

        Stops after ``budget_s`` seconds so Blender's UI stays responsive; what is
        left waits for the next tick.  Suitable for ``bpy.app.timers.register``:
        it asks to be called again after ``active_interval_s`` while messages
        arrived in the last ``idle_after_s`` seconds, else after ``idle_interval_s``
        (None once the server is stopped, which ends the timer).
        """
        now = time.perf_counter()
        end = now + budget_s
        self._read_now()
        if self.pending():
            self._last_busy = now
        while True:
            item = self._pop()
            if item is None:
                break
            conn, msg = item
            try:
                result = self.apply(msg)
            except Exception as e:      # noqa: BLE001 - any failure refuses this message only
                self._refused(conn.peer, f"{msg['type']} {msg.get('seq')}: {e}")
                conn.send({"type": "error", "seq": msg["seq"], "reason": _printable(e)})
            else:
                self.stats["applied"] += 1
                if msg["type"] == "command" or msg.get("ack"):
                    reply = {"type": "ack", "seq": msg["seq"]}
                    if result is not None:
                        reply["result"] = result
                    conn.send(reply)
            if time.perf_counter() > end:
                break
        if not self.running:
            return None
        busy = time.perf_counter() - self._last_busy < idle_after_s
        return active_interval_s if busy else idle_interval_s
