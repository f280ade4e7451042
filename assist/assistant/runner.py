"""Run the server's event loop in a background thread beside a session (the command, the tests, the demo)."""
from __future__ import annotations

import asyncio
import threading

from threadpoolctl import threadpool_limits

from .server import AssistantServer


class Running:
    """``with Running(make_session) as r:`` serves the page; ``r.url``, ``r.server``, ``r.session``.

    ``make_session(publish)`` builds the (not yet started) :class:`.engine.Assistant`.
    """

    def __init__(self, make_session, host="127.0.0.1", port=0, token=None):
        self.server = AssistantServer(host=host, port=port, token=token)
        self.make_session = make_session
        self.session = None
        self.loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._error = None
        self._thread = threading.Thread(target=self._serve, name="waldo-assist-server", daemon=True)

    def _serve(self):
        asyncio.set_event_loop(self.loop)
        try:
            self.loop.run_until_complete(self.server.start())
        except OSError as e:
            self._error = e
            self._ready.set()
            return
        self._ready.set()
        self.loop.run_forever()
        self.loop.run_until_complete(self.server.stop())
        self.loop.close()

    @property
    def url(self):
        return self.server.url

    def start(self):
        # One BLAS thread: the tracking's small products gain nothing from more, and OpenBLAS's spare
        # threads spin between calls, taking the core the browser showing the page needs (bench/assist.py:
        # the process at 117-130 % of a core on its one pinned core plus a spare, displayed p99 240-283 ->
        # 122-178 ms on 2 cores).
        threadpool_limits(1, user_api="blas")
        self._thread.start()
        self._ready.wait(10)
        if self._error is not None:
            raise self._error
        self.session = self.make_session(self.server.publish)
        self.server.on_action = self.session.action
        self.session.start()
        return self

    def stop(self):
        if self.session is not None:
            self.session.stop()
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(5)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
