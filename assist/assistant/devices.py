"""The devices behind the assistant: the EV3 brick and the camera, each read in its own thread.

Neither thread ever raises into the session: a device that goes away is reported in ``fault`` (one
sentence) within a poll period (well under a second) and reconnected in the background; the session
shows the fault and carries on.  Only the latest camera frame and the latest readings are kept.
"""
from __future__ import annotations

import threading
import time

from waldo.capture.ev3.stream import elements_for

from .worker import Worker

BRICK_RATE_HZ = 30.0
INVENTORY_EVERY_S = 0.25
RETRY_S = 0.3
CAMERA_SILENT_S = 0.8            # no frame for this long: the camera is said to be gone
FAULT_HOLD_S = 1.5               # a camera fault stays said at least this long (a replayed recording's end)


class BrickFeed(Worker):
    """Polls a brick: port inventory (every :data:`INVENTORY_EVERY_S`), every element's reading, touch presses.

    ``connect()`` returns a :class:`capture.ev3.client.Client`; it is called again after a failure.
    """

    def __init__(self, connect, rate_hz=BRICK_RATE_HZ, name="brick", take=None):
        self._connect, self.period, self.name = connect, 1.0 / rate_hz, name
        self.take_path, self.take = take, None         # a take file recorded from the first connection on
        self._seq, self._t0 = 0, time.perf_counter()
        self.client = None
        self.inventory = None
        self.elements = []
        self.values = {}
        self.presses = []
        self.fault = "connecting to the brick…"
        self.connected = False
        self._plan = None
        self._inv_t = 0.0
        self._lock = threading.Lock()
        Worker.__init__(self, "waldo-assist-brick")

    def _stopped(self):
        self._drop()
        if self.take is not None:
            self.take.close()

    def _record(self, values, stale=False, presses=()):
        """Append to the take (flushed per record: a crash or a lost brick loses nothing written)."""
        if self.take is None:
            return
        t = time.perf_counter() - self._t0
        self.take.sample(t, self._seq, values, stale=stale)
        for e in presses:
            self.take.event(t, self._seq, e, "pressed")
        self._seq += 1

    def take_status(self):
        if self.take_path is None:
            return None
        return f"recording {self.take_path}: {0 if self.take is None else self.take.records} records"

    def _drop(self):
        c, self.client = self.client, None
        if c is not None:
            try:
                c.close()
            except OSError:
                pass

    def _refresh(self):
        inv = self.client.inventory()
        key = [(i.port, i.type_id) for i in inv]
        if self.inventory is None or key != [(i.port, i.type_id) for i in self.inventory]:
            self._plan = self.client.plan(inv)
            els = elements_for(inv)
            with self._lock:
                self.inventory, self.elements = inv, els
                self.values = {e.id: self.values.get(e.id) for e in els}
        self._inv_t = time.perf_counter()

    def _run(self):
        while not self._stop.is_set():
            t0 = time.perf_counter()
            try:
                if self.client is None:
                    self.client = self._connect()
                    self.inventory = None
                    self._refresh()
                    self.connected, self.fault = True, None
                    if self.take_path is not None and self.take is None:
                        from waldo.capture.take import TakeWriter
                        self.take = TakeWriter(self.take_path, [e.header() for e in self.elements])
                elif t0 - self._inv_t > INVENTORY_EVERY_S:
                    self._refresh()
                raw = self.client.read(self._plan) if self._plan.ports else {}
                by_port = {e.port: e for e in self.elements}
                pressed = []
                with self._lock:
                    for port, v in raw.items():
                        e = by_port.get(port)
                        if e is None:
                            continue
                        old = self.values.get(e.id)
                        if e.type == "touch" and v is not None and old is not None and bool(v) and not bool(old):
                            self.presses.append(e.id)
                            pressed.append(e.id)
                        self.values[e.id] = v
                    snapshot = dict(self.values)
                self._record(snapshot, presses=pressed)
            except Exception as e:           # noqa: BLE001 - any link trouble: say so, reconnect
                self._drop()
                self.connected = False
                self._record(dict(self.values), stale=True)      # the gap is in the take, not a hole
                self.fault = f"the brick is gone ({type(e).__name__}: {e}); plug it back in or switch it on"
                self._stop.wait(RETRY_S)
                continue
            self._stop.wait(max(0.0, self.period - (time.perf_counter() - t0)))

    def snapshot(self):
        """(connected, fault, inventory or None, {element id: value}, [touch presses since the last call])."""
        with self._lock:
            p, self.presses = self.presses, []
            return self.connected, self.fault, self.inventory, dict(self.values), p


class CameraFeed(Worker):
    """Reads frames from ``open_source()`` (an object with ``read()`` -> RGBDFrame, or an iterable of them).

    The latest frame waits in :meth:`wait`; the end of a recording, an error or silence longer than
    :data:`CAMERA_SILENT_S` sets ``fault``; the source is opened again after :data:`RETRY_S` (a recording
    plays again from its start) and the fault is cleared by the next frame, once it has been said for
    :data:`FAULT_HOLD_S`.
    """

    def __init__(self, open_source, name="camera", reopen=True):
        self._open, self.name, self.reopen = open_source, name, reopen
        self.fault = "opening the camera…"
        self._hold_until = 0.0
        self.frames = 0
        self.last_t = None
        self._frame = None
        self._new = threading.Condition()
        Worker.__init__(self, "waldo-assist-camera")

    def _wake(self):
        with self._new:
            self._new.notify_all()

    def _run(self):
        while not self._stop.is_set():
            src = None
            try:
                src = self._open()
                read = src.read if hasattr(src, "read") else iter(src).__next__
                while not self._stop.is_set():
                    f = read()
                    with self._new:
                        self._frame = (time.perf_counter(), time.time(), f)
                        self.frames += 1
                        self.last_t = time.perf_counter()
                        if self.fault is not None and self.last_t >= self._hold_until:
                            self.fault = None
                        self._new.notify_all()
            except StopIteration:
                self._say("the recording has ended" + ("; playing it again from the start" if self.reopen else ""))
            except Exception as e:           # noqa: BLE001 - unplugged, unreadable: say so, try again
                self._say(f"the camera is gone ({e})")
            finally:
                if src is not None and hasattr(src, "close"):
                    try:
                        src.close()
                    except Exception:      # noqa: BLE001 - closing a broken source
                        pass
            if not self.reopen:
                return
            self._stop.wait(RETRY_S)

    def _say(self, fault):
        self.fault, self._hold_until = fault, time.perf_counter() + FAULT_HOLD_S

    def wait(self, after_frames, timeout):
        """The latest (perf time, wall time, frame) once more than ``after_frames`` frames came, or None."""
        with self._new:
            if self.frames <= after_frames:
                self._new.wait(timeout)
            if self.frames <= after_frames or self._frame is None:
                if self.last_t is not None and time.perf_counter() - self.last_t > CAMERA_SILENT_S \
                        and self.fault is None:
                    self.fault = "the camera sends no frames"
                return None
            return self._frame
