"""The assistant's server under misuse: token, Origin, size limits, paths, messages, a stalled client.

Clients: aiohttp's own HTTP/WebSocket client and raw sockets (a WebSocket handshake written by hand, RFC 6455).
The server runs in-process with a publisher pushing 60 KB frames at 100 Hz; no GL, no browser.
"""
import asyncio
import base64
import json
import os
import socket
import threading
import time

import aiohttp
import pytest

from waldo.assist.assistant.runner import Running
from waldo.assist.assistant.server import FRAME_QUEUE, MAX_MESSAGE, parse_message


class Recorder:
    """A stand-in session: records actions, publishes frames (random bytes, as big as a JPEG) and a state."""

    def __init__(self, publish):
        self.publish, self.actions = publish, []
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self.frame = 0

    def action(self, name, args):
        self.actions.append((name, args))

    def start(self):
        self._t.start()

    def stop(self):
        self._stop.set()
        self._t.join(2)

    def _run(self):
        blob = os.urandom(60_000)
        while not self._stop.is_set():
            self.frame += 1
            self.publish(self.frame, blob, {"frame": self.frame, "stage": "assembly"})
            time.sleep(0.01)


@pytest.fixture(scope="module")
def srv():
    with Running(Recorder) as r:
        yield r


def _get(url, headers=None, method="GET", data=None):
    async def go():
        async with aiohttp.ClientSession() as s:
            async with s.request(method, url, headers=headers, data=data) as resp:
                return resp.status, await resp.text()
    return asyncio.run(go())


def _ws(url, origin, send=(), recv=1):
    async def go():
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(url, headers={"Origin": origin}, max_msg_size=0) as ws:
                got = []
                for m in send:
                    await ws.send_str(m)
                for _ in range(recv):
                    got.append(await ws.receive(timeout=5))
                return got
    return asyncio.run(go())


def test_binds_loopback_and_needs_the_token(srv):
    s = srv.server
    assert s.host == "127.0.0.1" and s.url.startswith("http://127.0.0.1:")
    base = s.origin
    assert _get(s.url)[0] == 200
    for bad in ("/", "/?token=", "/?token=x" + s.token, f"/?token={s.token[:-1]}", "/static/app.js"):
        assert _get(base + bad)[0] == 403, bad
    assert _get(f"{base}/static/app.js?token={s.token}")[0] == 200


def test_no_path_outside_the_page_files(srv):
    s = srv.server
    for path in ("/static/server.py", "/static/..%2Fserver.py", "/static/%2e%2e/engine.py", "/static/index.html",
                 "/etc/passwd", "/static/../../../../etc/passwd", "/static/.%2F.%2Fapp.js"):
        code, body = _get(f"{s.origin}{path}?token={s.token}")
        assert code in (403, 404), (path, code)
        assert "import" not in body and "root:" not in body


def test_websocket_needs_token_and_the_page_origin(srv):
    s = srv.server
    ws = f"ws://127.0.0.1:{s.port}/ws?token={s.token}"
    for origin in ("http://evil.example", f"http://localhost:{s.port}", "null", f"http://127.0.0.1:{s.port + 1}"):
        with pytest.raises(aiohttp.WSServerHandshakeError) as e:
            _ws(ws, origin)
        assert e.value.status == 403
    with pytest.raises(aiohttp.WSServerHandshakeError):
        _ws(f"ws://127.0.0.1:{s.port}/ws?token=nope", s.origin)
    got = _ws(ws, s.origin, recv=3)
    assert any(m.type == aiohttp.WSMsgType.TEXT and json.loads(m.data)["stage"] == "assembly" for m in got)


def test_size_limits(srv):
    s = srv.server
    code, _ = _get(f"{s.origin}/?token={s.token}&pad={'x' * 20000}")
    assert code in (400, 414, 431)
    code, _ = _get(f"{s.origin}/?token={s.token}", method="POST", data=b"x" * 100_000)
    assert code in (405, 413)
    got = _ws(f"ws://127.0.0.1:{s.port}/ws?token={s.token}", s.origin,
              send=[json.dumps({"action": "next", "pad": "x" * (MAX_MESSAGE + 10)})], recv=40)
    assert any(m.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.ERROR) for m in got)


def test_nothing_received_is_evaluated(srv):
    s = srv.server
    before = list(srv.session.actions)
    evil = ["__import__('os').system('touch /tmp/waldo-pwned')", '{"action": "eval", "code": "1+1"}',
            '{"action": "__class__"}', "[1, 2]", '{"action": ["next"]}', "not json",
            '{"action": "stage", "name": {"__proto__": 1}}']
    _ws(f"ws://127.0.0.1:{s.port}/ws?token={s.token}", s.origin, send=evil + ['{"action": "next"}'], recv=5)
    time.sleep(0.2)
    new = srv.session.actions[len(before):]
    assert new == [("next", {})] or new == [("stage", {}), ("next", {})]
    assert not os.path.exists("/tmp/waldo-pwned")
    assert parse_message('{"action": "stage", "name": "posing"}') == ("stage", {"name": "posing"})
    assert parse_message('{"action": "rm -rf"}') is None


def test_a_stalled_client_cannot_grow_the_server(srv):
    s = srv.server
    sock = socket.create_connection(("127.0.0.1", s.port))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET /ws?token={s.token} HTTP/1.1\r\nHost: 127.0.0.1:{s.port}\r\nUpgrade: websocket\r\n"
                  f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                  f"Origin: {s.origin}\r\n\r\n").encode())
    assert b"101" in sock.recv(200)
    time.sleep(3.0)                                            # 300 frames of 60 KB offered; none read
    queued = [q.pending_bytes() for q in s.clients]
    dropped = [q.dropped for q in s.clients]
    sock.close()
    assert queued and max(queued) <= FRAME_QUEUE * 60_004 + 1000
    assert max(dropped) > 100


def test_the_assistant_runs_numpys_blas_on_one_thread():
    """OpenBLAS's spare threads spin between calls: on a 2-core machine they took the core the browser
    showing the page needs (bench/assist.py).  Read back by threadpoolctl in a fresh interpreter."""
    import subprocess
    import sys
    code = ("import json, numpy; from threadpoolctl import threadpool_info\n"
            "blas = lambda: [i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas']\n"
            "before = blas()\n"
            "from waldo.assist.assistant.runner import Running\n"
            "class S:\n"
            "    def __init__(self, publish): pass\n"
            "    def action(self, *a): pass\n"
            "    def start(self): pass\n"
            "    def stop(self): pass\n"
            "with Running(S): during = blas()\n"
            "print(json.dumps([before, during]))\n")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="2")       # as on a 2-core machine, whatever this one has
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    before, during = json.loads(out.stdout.strip().splitlines()[-1])
    assert before and max(before) == 2
    assert during and max(during) == 1
