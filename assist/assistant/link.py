"""The live link to Blender from the assistant: connects (and reconnects) in the background.

Blender closed or not listening is a ``fault`` (one sentence), said on the page within a second; the
session goes on and links again when Blender is back.  Readings go out through
:class:`assist.live.LiveSession` (the same path as ``waldo live``).
"""
from __future__ import annotations

import threading
import time

from waldo.assist.live import LiveSession, SessionError
from waldo.capture.ev3.stream import Event, Sample

from .worker import Worker

RETRY_S = 1.0


class BlenderLink(Worker):
    def __init__(self, rigmap_doc, token, host="127.0.0.1", port=11000, configuration=None):
        self.doc, self.token, self.host, self.port = rigmap_doc, token, host, port
        self.config = configuration
        self.session = None
        self.fault = "linking to Blender…"
        self.state = "connecting"
        self._seq = 0
        self._lock = threading.Lock()
        self._pending = None
        Worker.__init__(self, "waldo-assist-blender")

    def _stopped(self):
        self._drop()

    def _drop(self):
        s, self.session = self.session, None
        if s is not None:
            try:
                s.client.close()
            except OSError:
                pass

    def _run(self):
        from waldo.blender.livelink.client import LiveLinkClient, LiveLinkError
        while not self._stop.is_set():
            if self.session is None:
                try:
                    c = LiveLinkClient(self.token, host=self.host, port=self.port, timeout=1.0)
                    c.connect()
                    s = LiveSession(self.doc, c, self._ids(), self.config)
                    s.start()
                    with self._lock:
                        self.session, self.config = s, s.config["name"]
                    self.fault, self.state = None, "linked"
                except (OSError, LiveLinkError, SessionError) as e:
                    self.fault = f"Blender is not linked ({e}); open the Waldo panel and start the live link"
                    self.state = "not linked"
            elif self.session.client.closed:
                self._drop()
                self.fault, self.state = "Blender closed the live link", "not linked"
                continue
            self._stop.wait(RETRY_S if self.session is None else 0.2)

    def _ids(self):
        from waldo.assist.live import bound_elements
        return bound_elements(self.doc)

    def _call(self, fn):
        with self._lock:
            s = self.session
        if s is None:
            return None
        try:
            return fn(s)
        except (OSError, SessionError, Exception) as e:      # noqa: BLE001 - the link broke: say so, relink
            self.fault = f"Blender link error: {e}"
            self._drop()
            self.state = "not linked"
            return None

    def values(self, values):
        self._seq += 1
        self._call(lambda s: s.on_sample(Sample(time.perf_counter(), self._seq, dict(values), False)))

    def register(self, values):
        self._call(lambda s: s.register(values))

    def press(self, element):
        self._call(lambda s: s.on_event(Event(time.perf_counter(), self._seq, element, "pressed")))

    def command(self, name, **args):
        self._call(lambda s: s.client.command(name, wait=False, **args))

    def configuration(self, name):
        def go(s):
            confs = s.doc["configurations"]
            if name == "+1":
                i = [c["name"] for c in confs].index(s.config["name"])
                target = confs[(i + 1) % len(confs)]["name"]
            else:
                target = name
            s.config = s._find(target)
            self.config = s.config["name"]
            return s.client.command("configuration", wait=False, name=self.config)
        self._call(go)
