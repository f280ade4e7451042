"""The assistant's web server: one page and one WebSocket on 127.0.0.1 (aiohttp).

Security (docs/assistant.md): the server binds 127.0.0.1 unless told otherwise; every request needs the
one-time ``token`` (a query parameter, compared in constant time); the WebSocket also needs an ``Origin``
equal to the page's own (``http://HOST:PORT``), so another site open in the same browser cannot drive it;
requests are limited to :data:`MAX_REQUEST` bytes and WebSocket messages to :data:`MAX_MESSAGE`; only the
files named in :data:`FILES` are served (no path from the request reaches the file system); a received
message is parsed as JSON and only its ``action`` name is looked up in a fixed table (nothing received is
evaluated).  Each client has a bounded frame queue: a client that stalls loses its oldest frames
(:class:`ClientQueue`), never grows the server's memory.
"""
from __future__ import annotations

import asyncio
import hmac
import json
import secrets
import time
from collections import deque
from pathlib import Path

from aiohttp import WSMsgType, web

STATIC = Path(__file__).resolve().parent / "static"
FILES = {"app.js": "application/javascript", "style.css": "text/css"}   # the page's own files, nothing else
MAX_REQUEST = 16 * 1024          # bytes of a request body
MAX_MESSAGE = 4 * 1024           # bytes of one WebSocket message from the page
FRAME_QUEUE = 2                  # frames waiting per client (older ones are dropped)
IN_FLIGHT = 2                    # frames sent to a page and not yet shown by it (its "shown" replies)
IN_FLIGHT_S = 1.0                # a frame the page never reports shown stops counting after this (s)
ACTIONS = ("next", "back", "register", "stage", "configuration", "keyframe", "shown")


class ClientQueue:
    """What waits to be sent to one page: at most ``maxlen`` frames (drop-oldest), each with the state
    composited with it, and the latest state without a picture.

    Frames are paced by the page: at most ``in_flight`` are sent that the page has not reported shown
    (:meth:`shown`), so a page that draws slower than frames come gets the newest frame next, not a
    backlog in the socket's buffers (each buffered frame is latency: on loopback the kernel holds dozens).
    ``dropped`` counts the frames thrown away because the client did not keep up.
    """

    def __init__(self, maxlen=FRAME_QUEUE, in_flight=IN_FLIGHT):
        self.frames = deque(maxlen=maxlen)
        self.state = None
        self.dropped = 0
        self.in_flight = in_flight
        self.sent = {}                   # frame id -> when it was sent (perf_counter, s), not yet shown
        self.event = asyncio.Event()

    def put_frame(self, frame_id, jpeg, state=None):
        if len(self.frames) == self.frames.maxlen:
            self.dropped += 1
        self.frames.append((frame_id, jpeg, state))
        self.event.set()

    def put_state(self, text):
        self.state = text
        self.event.set()

    def shown(self, frame_id):
        """The page drew ``frame_id``: it and every earlier frame no longer count as in flight."""
        for f in [f for f in self.sent if f <= frame_id]:
            del self.sent[f]
        if self.frames:
            self.event.set()

    def take(self):
        """(state text or None, [(frame id, jpeg, its state text)]) that may go now: the newest frames the
        page has room for (older waiting ones are dropped); the rest keep waiting for a "shown"."""
        st, self.state = self.state, None
        now = time.perf_counter()
        for f in [f for f, t in self.sent.items() if now - t > IN_FLIGHT_S]:
            del self.sent[f]
        n = min(max(0, self.in_flight - len(self.sent)), len(self.frames))
        fr = list(self.frames)[len(self.frames) - n:] if n else []
        if n:
            self.dropped += len(self.frames) - n
            self.frames.clear()
        for fid, _j, _s in fr:
            self.sent[fid] = now
        self.event.clear()
        return st, fr

    def pending_bytes(self):
        return sum(len(j) + len(t or "") for _, j, t in self.frames) + len(self.state or "")


def parse_message(text: str):
    """A page message -> (action, args) or None.  JSON only; the action must be one of :data:`ACTIONS`."""
    if len(text) > MAX_MESSAGE:
        return None
    try:
        msg = json.loads(text)
    except ValueError:
        return None
    if not isinstance(msg, dict) or msg.get("action") not in ACTIONS:
        return None
    args = {k: v for k, v in msg.items() if k != "action" and isinstance(v, (str, int, float, bool))
            and (not isinstance(v, str) or len(v) <= 200)}
    return msg["action"], args


class AssistantServer:
    """Serves the page; ``on_action(action, args)`` is called (in the event loop) for each accepted message.

    Run it with :meth:`start` in a running asyncio loop; :meth:`publish` (thread-safe) hands a frame and the
    state to every connected page.
    """

    def __init__(self, on_action=None, host="127.0.0.1", port=0, token=None):
        self.host, self.port = host, port
        self.token = token or secrets.token_urlsafe(16)
        self.on_action = on_action or (lambda action, args: None)
        self.clients = set()
        self.refused = {"token": 0, "origin": 0, "message": 0}
        self.loop = None
        self._runner = None
        self.latest_state = None

    # ------------------------------------------------------------ app
    def app(self) -> web.Application:
        app = web.Application(client_max_size=MAX_REQUEST, middlewares=[self._guard])
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._ws)
        app.router.add_get("/static/{name}", self._static)
        return app

    @web.middleware
    async def _guard(self, request, handler):
        given = request.query.get("token", "")
        if not hmac.compare_digest(given.encode(), self.token.encode()):
            self.refused["token"] += 1
            raise web.HTTPForbidden(text="waldo: this page needs the one-time link printed by 'waldo assist'\n")
        resp = await handler(request)
        if isinstance(resp, web.Response):
            resp.headers["Cache-Control"] = "no-store"
            resp.headers["X-Content-Type-Options"] = "nosniff"
            resp.headers["Referrer-Policy"] = "no-referrer"
            resp.headers["Content-Security-Policy"] = ("default-src 'self'; img-src 'self' blob: data:; "
                                                       "connect-src 'self'; style-src 'self'; script-src 'self'")
        return resp

    @property
    def origin(self):
        return f"http://{self.host}:{self.port}"

    @property
    def url(self):
        return f"{self.origin}/?token={self.token}"

    async def _index(self, request):
        html = (STATIC / "index.html").read_text(encoding="utf-8").replace("{{TOKEN}}", self.token)
        return web.Response(text=html, content_type="text/html")

    async def _static(self, request):
        name = request.match_info["name"]
        if name not in FILES:
            raise web.HTTPNotFound()
        return web.Response(body=(STATIC / name).read_bytes(), content_type=FILES[name])

    async def _ws(self, request):
        if request.headers.get("Origin") != self.origin:
            self.refused["origin"] += 1
            raise web.HTTPForbidden(text="waldo: wrong origin\n")
        ws = web.WebSocketResponse(max_msg_size=MAX_MESSAGE, heartbeat=10.0, compress=False)
        await ws.prepare(request)
        q = ClientQueue()
        if self.latest_state is not None:
            q.put_state(self.latest_state)
        self.clients.add(q)
        sender = asyncio.ensure_future(self._send_loop(ws, q))
        try:
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    self.refused["message"] += 1
                    continue
                parsed = parse_message(msg.data)
                if parsed is None:
                    self.refused["message"] += 1
                    continue
                if parsed[0] == "shown":
                    try:
                        q.shown(int(parsed[1]["frame"]))
                    except (KeyError, TypeError, ValueError):
                        pass
                self.on_action(*parsed)
        finally:
            sender.cancel()
            self.clients.discard(q)
        return ws

    async def _send_loop(self, ws, q):
        try:
            while not ws.closed:
                try:        # woken by a frame, a state or a "shown"; a lost "shown" expires in IN_FLIGHT_S
                    await asyncio.wait_for(q.event.wait(), IN_FLIGHT_S)
                except asyncio.TimeoutError:
                    pass
                state, frames = q.take()
                if state is not None:
                    await ws.send_str(state)
                for fid, jpeg, text in frames:
                    if text is not None:
                        await ws.send_str(text)
                    await ws.send_bytes(fid.to_bytes(4, "little") + jpeg)
        except (ConnectionError, RuntimeError, asyncio.CancelledError):
            pass

    # ------------------------------------------------------------ publishing
    def publish(self, frame_id=None, jpeg=None, state=None):
        """Thread-safe: queue a frame (bytes) and/or a state (dict) for every page."""
        text = None if state is None else json.dumps(state, separators=(",", ":"))
        if self.loop is None:
            return
        self.loop.call_soon_threadsafe(self._publish, frame_id, jpeg, text)

    def _publish(self, frame_id, jpeg, text):
        if text is not None:
            self.latest_state = text
        for q in self.clients:
            if jpeg is not None:
                q.put_frame(frame_id, jpeg, text)
            elif text is not None:
                q.put_state(text)

    # ------------------------------------------------------------ life cycle
    async def start(self):
        self.loop = asyncio.get_running_loop()
        self._runner = web.AppRunner(self.app(), access_log=None, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port, backlog=16)
        await site.start()
        self.port = site._server.sockets[0].getsockname()[1]
        return self

    async def stop(self):
        if self._runner is not None:
            await self._runner.cleanup()
