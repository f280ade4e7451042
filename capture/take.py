"""The "waldo-take" v1 format: timestamped element values, JSON Lines, append-only.

Line 1 is the header ``{"format": "waldo-take", "version": 1, "created": ISO-8601,
"rate_hz": float|null, "elements": [{"id", "type", "unit", "port"}, ...]}``;
each further line is a sample ``{"t": s, "seq": n, "values": {id: value}}``
(optionally ``"stale": true``) or an event ``{"t", "seq", "event": "touch",
"element": id, "state": "pressed"|"released"}`` (or ``"event": "device"``,
``"state": "changed"|"restored"``, ``"device": text``: the element's port holds
another device, whose readings are null).  See docs/take-format.md.

Crash safety: :class:`TakeWriter` hands every record to the OS as it is
written (``flush_interval_s=0``), so a killed process loses at most the
record being written; readers ignore a cut-off final line and count (and skip)
malformed ones.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import time
from dataclasses import dataclass, field

from waldo.mapping.outfile import backup_existing

FORMAT = "waldo-take"
VERSION = 1
STATES = ("pressed", "released")
EVENT_STATES = {"touch": STATES, "device": ("changed", "restored")}


class TakeError(ValueError):
    """The file is not a waldo take this reader understands."""


def _clean(values):
    return {k: (None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v)
            for k, v in values.items()}


class TakeWriter:
    """Append samples and events to a new take file.

    Parameters
    ----------
    path : str or os.PathLike
        An existing file there is first renamed to ``<path>.bak`` (never overwritten).
    elements : list of dict
        ``{"id", "type", "unit", "port"}`` per element.
    rate_hz : float or None
        Nominal sample rate (None: as fast as the source went).
    flush_interval_s : float
        Seconds between flushes to the OS; 0 flushes every record (a killed
        process then loses nothing already written).
    fsync_interval_s : float or None
        Seconds between ``os.fsync`` (survives power loss); None: only on close.

    Attributes
    ----------
    backup : str or None
        Where an existing file was moved.
    """

    def __init__(self, path, elements, rate_hz=None, flush_interval_s=0.0, fsync_interval_s=None,
                 created=None):
        self.path = os.fspath(path)
        bak = backup_existing(self.path)
        self.backup = None if bak is None else os.fspath(bak)
        self._f = open(self.path, "x", encoding="utf-8", newline="\n")
        self.flush_interval_s = flush_interval_s
        self.fsync_interval_s = fsync_interval_s
        self._last_flush = self._last_sync = time.monotonic()
        self.records = 0
        created = created or _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="microseconds")
        self.header = {"format": FORMAT, "version": VERSION, "created": created,
                       "rate_hz": None if rate_hz is None else float(rate_hz),
                       "elements": [dict(e) for e in elements]}
        self._write(self.header, force=True)

    def _write(self, obj, force=False):
        self._f.write(json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n")
        now = time.monotonic()
        if force or now - self._last_flush >= self.flush_interval_s:
            self._f.flush()
            self._last_flush = now
            if self.fsync_interval_s is not None and now - self._last_sync >= self.fsync_interval_s:
                os.fsync(self._f.fileno())
                self._last_sync = now

    def sample(self, t, seq, values, stale=False):
        """Append one sample: ``t`` seconds since the take started, element id -> value."""
        rec = {"t": round(float(t), 6), "seq": int(seq), "values": _clean(values)}
        if stale:
            rec["stale"] = True
        self._write(rec)
        self.records += 1

    def event(self, t, seq, element, state, kind="touch", device=None):
        """Append one event: a touch sensor "pressed" or "released"; or (``kind="device"``) the
        element's port "changed" to another device or "restored", ``device`` saying what it holds."""
        if state not in EVENT_STATES.get(kind, STATES):
            raise ValueError(f"state must be one of {EVENT_STATES.get(kind, STATES)}")
        rec = {"t": round(float(t), 6), "seq": int(seq), "event": kind, "element": element, "state": state}
        if device is not None:
            rec["device"] = str(device)
        self._write(rec)
        self.records += 1

    def close(self):
        """Flush, fsync and close (idempotent)."""
        if self._f.closed:
            return
        self._f.flush()
        try:
            os.fsync(self._f.fileno())
        except OSError:
            pass
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@dataclass
class Take:
    """A take read back from disk.

    Attributes
    ----------
    header : dict
    records : list of dict
        Samples and events in file order.
    malformed : int
        Lines skipped because they are not valid records.
    partial : bool
        True when a cut-off final line was ignored.
    """
    header: dict
    records: list = field(default_factory=list)
    malformed: int = 0
    partial: bool = False

    @property
    def elements(self):
        return self.header["elements"]

    @property
    def samples(self):
        return [r for r in self.records if "values" in r]

    @property
    def events(self):
        return [r for r in self.records if "event" in r]


def _number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _valid(rec):
    if not isinstance(rec, dict) or not _number(rec.get("t")) or not isinstance(rec.get("seq"), int) \
            or isinstance(rec.get("seq"), bool):
        return False
    if "values" in rec:
        vals = rec["values"]
        return isinstance(vals, dict) and all(isinstance(k, str) and (v is None or _number(v))
                                              for k, v in vals.items()) \
            and rec.get("stale", False) in (True, False)
    return isinstance(rec.get("event"), str) and isinstance(rec.get("element"), str) \
        and rec.get("state") in EVENT_STATES.get(rec["event"], STATES) and isinstance(rec.get("device", ""), str)


def parse_header(line):
    """Check and return the header object of a take (raises :class:`TakeError`)."""
    try:
        h = json.loads(line)
    except ValueError:
        raise TakeError("the first line is not a JSON take header") from None
    if not isinstance(h, dict) or h.get("format") != FORMAT:
        raise TakeError("not a waldo take (the header lacks \"format\": \"waldo-take\")")
    if h.get("version") != VERSION:
        raise TakeError(f"take version {h.get('version')!r} is not supported (this reader knows {VERSION})")
    els = h.get("elements")
    if not isinstance(els, list) or not all(isinstance(e, dict) and isinstance(e.get("id"), str) for e in els):
        raise TakeError("the take header's \"elements\" is not a list of {\"id\": ...} objects")
    return h


def read_take(path):
    """Read a take; malformed lines are counted and skipped, a cut-off last line ignored.

    Raises
    ------
    TakeError
        When the file is empty or its header is not a waldo-take v1 header.
    OSError
        When the file cannot be read.
    """
    with open(path, "rb") as f:
        data = f.read()
    lines = data.split(b"\n")
    tail = lines.pop()             # b"" when the file ends with a newline
    if not lines and not tail:
        raise TakeError(f"{os.fspath(path)} is empty")
    if not lines:                  # only a partial header
        raise TakeError(f"{os.fspath(path)} has no complete header line")
    header = parse_header(lines[0].decode("utf-8", "replace"))
    take = Take(header)
    body = [(raw, False) for raw in lines[1:]] + ([(tail, True)] if tail else [])
    for raw, is_tail in body:
        try:
            rec = json.loads(raw.decode("utf-8"))
        except ValueError:
            rec = None
        if rec is None or not _valid(rec):
            if is_tail:
                take.partial = True
            elif raw.strip():
                take.malformed += 1
            continue
        take.records.append(rec)
    return take


def replay(take, speed=1.0, clock=time.perf_counter, sleep=time.sleep):
    """Yield the take's records at their times.

    Parameters
    ----------
    take : Take
    speed : float or None
        1.0 = real time, 2.0 = twice as fast; ``None`` = as fast as possible.
    """
    start = clock()
    t0 = None
    for rec in take.records:
        if speed is not None:
            if t0 is None:
                t0 = rec["t"]
            due = start + (rec["t"] - t0) / speed
            wait = due - clock()
            if wait > 0:
                sleep(wait)
        yield rec
