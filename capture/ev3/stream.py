"""Element streams from a brick: timestamped, sequence-numbered samples in element units.

:class:`Poller` reads the whole kit with one direct command per sample, at a
set rate (or as fast as the link allows), flags stale data, turns touch-sensor
changes into events, and reconnects with exponential backoff when the brick
goes away - yielding stale samples (last values, ``stale=True``) through the
gap so consumers see it.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

from . import wire
from .devices import type_label
from .timing import wait_until
from .transport import BrickLost, NoBrick


@dataclass(frozen=True)
class Element:
    """One streamed element: id ("large1"), type, unit, port, EV3 mode."""
    id: str
    type: str
    unit: str
    port: str
    mode: int

    def header(self):
        """The element's entry in a take header."""
        return {"id": self.id, "type": self.type, "unit": self.unit, "port": self.port}


def elements_for(inventory, modes=None):
    """Elements of the connected devices, numbered per type in port order A-D then 1-4.

    Parameters
    ----------
    inventory : list of PortInfo
    modes : dict, optional
        Sensor port -> mode name ("rate" for a gyro in degrees per second).
    """
    modes = modes or {}
    counts, out = {}, []
    for info in inventory:
        kind = info.kind
        if kind is None or kind.element_type is None:
            continue
        name = modes.get(info.port)
        mode = kind.modes[name] if name in kind.modes else next(iter(kind.modes.values()))
        n = counts[kind.element_type] = counts.get(kind.element_type, 0) + 1
        out.append(Element(f"{kind.element_type}{n}", kind.element_type, kind.unit(mode), info.port, mode))
    return out


@dataclass
class Sample:
    """Values of every element at one instant.

    Attributes
    ----------
    t : float
        Seconds since the poller started (midpoint of the round trip).
    seq : int
    values : dict
        Element id -> value (degrees, metres, 0/1) or None.
    stale : bool
        True when these values are not fresh from the brick (no or bad reply,
        disconnected, or older than ``stale_after_s``).
    rtt_s : float or None
        Round-trip time of the command, seconds.
    """
    t: float
    seq: int
    values: dict
    stale: bool = False
    rtt_s: float | None = None


@dataclass
class Event:
    """Something changed at one sample (``seq``: the sample that saw it).

    ``kind`` "touch": a touch sensor was "pressed" or "released".  ``kind``
    "device": the port of ``element`` now holds another device ("changed":
    its readings are ``None`` from this sample on) or its own again
    ("restored"); ``device`` says what is plugged in, in words.
    """
    t: float
    seq: int
    element: str
    state: str
    kind: str = "touch"
    device: str | None = None


@dataclass
class Stats:
    polls: int = 0
    good: int = 0
    stale: int = 0
    reconnects: int = 0
    gaps: list = field(default_factory=list)      # (t_start, t_end) seconds

    def as_dict(self):
        return {"polls": self.polls, "good": self.good, "stale": self.stale,
                "reconnects": self.reconnects, "gaps": list(self.gaps)}


class Poller:
    """Poll a brick into samples and events.

    Parameters
    ----------
    connect : callable
        Returns a connected :class:`~capture.ev3.client.Client`; called again to reconnect.
    rate_hz : float or None
        Samples per second; None = as fast as possible.
    modes : dict, optional
        Sensor port -> mode name.
    stale_after_s : float
        A sample whose round trip took longer than this is flagged stale.
    backoff_s : (float, float)
        First and longest wait between reconnect attempts, seconds.
    give_up_after_s : float or None
        Raise :class:`BrickLost` after this long without a good reply.
    """

    def __init__(self, connect, rate_hz=100.0, modes=None, stale_after_s=0.1,
                 backoff_s=(0.05, 2.0), give_up_after_s=None, clock=time.perf_counter):
        self._connect = connect
        self.rate_hz = rate_hz
        self.modes = modes or {}
        self.stale_after_s = stale_after_s
        self.backoff_s = backoff_s
        self.give_up_after_s = give_up_after_s
        self.clock = clock
        self.client = None
        self.elements = None
        self.stats = Stats()
        self.rejected = {}
        self.timeouts = 0
        self._plan = None
        self._stop = threading.Event()
        self._t0 = None
        self._last = {}
        self._last_good = None
        self._seq = 0
        self._gap_start = None
        self._expect = {}            # port -> PortInfo of the first inventory (what the elements are)
        self.changed = {}            # element id -> EV3 type now on its port, while it is another device
        self._pending = []           # device changes not yet reported as events

    @property
    def t0(self):
        """The clock value that is t = 0 of the samples (None before :meth:`open`)."""
        return self._t0

    # ------------------------------------------------------------ connection
    def open(self):
        """Connect the first time and fix the element list (raises if no brick)."""
        self._t0 = self.clock()
        self._attach(self._connect())
        self._last_good = self.clock()
        return self

    def _attach(self, client):
        """Read the port inventory (every connect and reconnect) and plan the reads of our elements."""
        inventory = client.inventory()
        if self.elements is None:
            self.elements = elements_for(inventory, self.modes)
            self._expect = {i.port: i for i in inventory}
        now = {i.port: i.type_id for i in inventory}
        # read each element's port as the device it was; the plan's type check marks a different one
        self._plan = client.plan([self._expect[e.port] for e in self.elements], self.modes)
        by_port = {e.port: e.id for e in self.elements}
        self._ids = [by_port.get(p) for p in self._plan.ports]
        self.client = client
        self._note_devices(now)

    def _note_devices(self, found):
        """Compare the device types ``found`` (port -> EV3 type) with our elements'; queue device events."""
        for e in self.elements:
            if e.port not in found:
                continue
            want = self._expect[e.port].type_id
            got = found[e.port]
            if got != want and got < 125 and e.id not in self.changed:      # 125-127: detecting, nothing, error
                self.changed[e.id] = got
                self._pending.append((e, "changed", f"port {e.port} now holds an {type_label(got)} "
                                                     f"(type {got}), not the {type_label(want)} of {e.id}"))
            elif got == want and e.id in self.changed:
                del self.changed[e.id]
                self._pending.append((e, "restored", f"port {e.port} holds the {type_label(want)} of {e.id} again"))

    def _device_events(self, t, seq):
        out = [Event(t, seq, e.id, state, "device", text) for e, state, text in self._pending]
        self._pending.clear()
        return out

    def _detach(self):
        if self.client is not None:
            for k, v in self.client.rejected.items():
                self.rejected[k] = self.rejected.get(k, 0) + v
            self.timeouts += self.client.timeouts
            self.client.close()
        self.client = None

    def totals(self):
        """Rejected replies by kind and timeouts, over every connection so far."""
        rej = dict(self.rejected)
        to = self.timeouts
        if self.client is not None:
            for k, v in self.client.rejected.items():
                rej[k] = rej.get(k, 0) + v
            to += self.client.timeouts
        return rej, to

    def stop(self):
        """Make :meth:`records` return after the current sample."""
        self._stop.set()

    def close(self):
        self._detach()

    # ------------------------------------------------------------ polling
    def _stale_sample(self, now):
        self.stats.stale += 1
        s = Sample(now - self._t0, self._seq, dict(self._last), True)
        self._seq += 1
        return s

    def poll(self):
        """One poll: returns (Sample, [Event, ...]); never raises for link trouble."""
        self.stats.polls += 1
        now = self.clock()
        if self.client is None:
            try:
                self._attach(self._connect())
                self.stats.reconnects += 1
                if self._gap_start is not None:
                    self.stats.gaps.append((self._gap_start, now - self._t0))
                    self._gap_start = None
            except (NoBrick, BrickLost, OSError, TimeoutError, wire.ReplyError):
                self._check_give_up(self.clock())
                return self._stale_sample(now), []
        sent = self.clock()
        try:
            raw = self._plan.decode_checked(self.client.call(self._plan.ops, self._plan.global_size))
        except BrickLost:
            self._detach()
            self._gap_start = sent - self._t0
            self._check_give_up(self.clock())
            return self._stale_sample(sent), []
        except (TimeoutError, wire.ReplyError):
            self._check_give_up(self.clock())
            return self._stale_sample(sent), []
        got = self.clock()
        raw, found = raw
        self._note_devices(found)
        values = {eid: raw[p] for eid, p in zip(self._ids, self._plan.ports) if eid}
        for eid in self.changed:
            values[eid] = None
        for e in self.elements:
            values.setdefault(e.id, None)
        t = (sent + got) / 2 - self._t0
        events = self._device_events(t, self._seq)
        for e in self.elements:
            if e.type == "touch":
                old, new = self._last.get(e.id), values.get(e.id)
                if old is not None and new is not None and bool(old) != bool(new):
                    events.append(Event(t, self._seq, e.id, "pressed" if new else "released"))
        self._last = values
        self._last_good = got
        self.stats.good += 1
        s = Sample(t, self._seq, values, got - sent > self.stale_after_s, got - sent)
        self._seq += 1
        return s, events

    def _check_give_up(self, now):
        if self.give_up_after_s is not None and now - self._last_good >= self.give_up_after_s:
            raise BrickLost(f"the brick stopped answering ({now - self._last_good:.1f} s without a reply)")

    def _back_off(self, wait_s):
        """Wait ``wait_s`` before reconnecting, waking at once on :meth:`stop` and at the give-up time."""
        due = self.clock() + wait_s
        if self.give_up_after_s is not None:
            due = min(due, self._last_good + self.give_up_after_s)
        self._stop.wait(max(0.0, due - self.clock()))
        if not self._stop.is_set():
            self._check_give_up(self.clock())

    def records(self, duration_s=None):
        """Yield Samples and Events until :meth:`stop`, ``duration_s`` or a give-up."""
        if self.client is None and self.elements is None:
            self.open()
        period = 1.0 / self.rate_hz if self.rate_hz else 0.0
        backoff = self.backoff_s[0]
        next_due = self.clock()
        end = None if duration_s is None else self.clock() + duration_s
        while not self._stop.is_set():
            if end is not None and self.clock() >= end:
                return
            sample, events = self.poll()
            if sample.stale and self.client is None:
                self._back_off(backoff)                  # reconnecting: back off (not past the give-up)
                backoff = min(backoff * 2, self.backoff_s[1])
                next_due = self.clock()
            else:
                backoff = self.backoff_s[0]
            yield sample
            yield from events
            if period:
                next_due += period
                now = self.clock()
                if next_due < now - period:     # fell behind: do not burst to catch up
                    next_due = now
                if next_due - now > 0.005:          # a slow rate: sleep where stop() can wake us
                    self._stop.wait(next_due - now - 0.003)
                wait_until(next_due)


def write_record(writer, rec):
    """Append a Sample or an Event to a :class:`~capture.take.TakeWriter`."""
    if isinstance(rec, Sample):
        writer.sample(rec.t, rec.seq, rec.values, rec.stale)
    else:
        writer.event(rec.t, rec.seq, rec.element, rec.state, kind=getattr(rec, "kind", "touch"),
                     device=getattr(rec, "device", None))


def record(poller, writer, duration_s=None, on_sample=None):
    """Write the poller's samples and events to a :class:`~capture.take.TakeWriter`.

    Returns when the poller stops (duration, :meth:`Poller.stop`, give-up);
    the writer is not closed here.
    """
    for rec in poller.records(duration_s):
        write_record(writer, rec)
        if on_sample and isinstance(rec, Sample):
            on_sample(rec)
