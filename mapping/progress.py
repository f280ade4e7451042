"""One progress bar for every long command (render, record, map on big rigs, assemble).

On a terminal (``stream.isatty()``) the bar is redrawn in place on stderr at most
ten times a second: what is being done, a bar when the total is known, items
done, elapsed time, the rate and the time left.  When stderr is not a terminal
(a pipe, a log, a test) nothing is drawn while the work goes on and one summary
line is written at the end, so logs stay readable.  A command's own messages
go through :meth:`Progress.say` so the bar never garbles them.  Standard library
only, so capture/, render/ and assist/ all use it.

    with Progress("render scene", total=40, unit="frames") as bar:
        for k in range(40):
            ...
            bar.update()
    # stderr, not a terminal:  "render scene: 40 frames in 6.5 s (6.2 frames/s)"

:meth:`Progress.ticking` serves work that has no items to count (one solver call):
a background thread redraws the elapsed time.
"""
from __future__ import annotations

import os
import sys
import threading
import time
from contextlib import contextmanager

REDRAW_S = 0.1          # at most ten redraws a second
BAR_WIDTH = 24          # characters of the bar


def clock(seconds: float) -> str:
    """``seconds`` as ``m:ss`` (or ``h:mm:ss``)."""
    s = int(max(0.0, seconds))
    h, m, s = s // 3600, s // 60 % 60, s % 60
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """A progress bar on ``stream`` (default stderr), or one summary line when it is not a terminal.

    Parameters
    ----------
    what : str
        What is being done, e.g. ``"render scene"``.
    total : int or None
        Items expected; None when unknown (no bar, no time left).
    unit : str
        Plural name of an item (``"frames"``, ``"samples"``).
    stream : file-like or None
        Where to draw (default ``sys.stderr``, looked up when created).
    tty : bool or None
        Draw the live bar; default: ``stream.isatty()``.
    quiet_under_s : float
        Work that ends sooner than this (seconds) shows nothing at all, no bar and no summary
        (0: always shown); for commands that are usually quick (``map`` on a small rig).
    timer : callable
        Monotonic clock in seconds (tests pass a fake one).
    """

    def __init__(self, what, total=None, unit="items", stream=None, tty=None, quiet_under_s=0.0,
                 timer=time.monotonic):
        self.what, self.total, self.unit = what, total, unit
        self.stream = sys.stderr if stream is None else stream
        if tty is None:
            isatty = getattr(self.stream, "isatty", None)
            tty = bool(isatty and isatty())
        self.tty, self.quiet_under_s, self.timer = tty, quiet_under_s, timer
        self.done = 0
        self.t0 = timer()
        self._last_draw = None
        self._drawn = False
        self._closed = False
        self._lock = threading.Lock()

    # -- figures ------------------------------------------------------------
    @property
    def elapsed_s(self) -> float:
        """Seconds since the bar was made."""
        return self.timer() - self.t0

    @property
    def rate(self) -> float:
        """Items per second so far (0 before the first)."""
        dt = self.elapsed_s
        return self.done / dt if dt > 0 else 0.0

    def _count(self) -> str:
        return f"{self.done}/{self.total} {self.unit}" if self.total else f"{self.done} {self.unit}"

    def line(self) -> str:
        """The bar as one line of text (no newline)."""
        parts = [f"{self.what}:"]
        if self.total:
            filled = min(BAR_WIDTH, int(BAR_WIDTH * self.done / self.total))
            parts.append("[" + "#" * filled + "." * (BAR_WIDTH - filled) + "]")
        if self.done or self.total:
            parts.append(self._count())
        parts.append(clock(self.elapsed_s))
        if self.done:
            parts.append(f"{self.rate:.1f} {self.unit}/s")
            if self.total and self.done < self.total and self.rate > 0:
                parts.append(f"{clock((self.total - self.done) / self.rate)} left")
        return "  ".join(parts)

    def summary(self, interrupted=False) -> str:
        """The closing line: what was done, in how long, at what rate."""
        dt = self.elapsed_s
        if interrupted:
            of = f" of {self.total}" if self.total else ""
            return f"{self.what}: interrupted after {self.done}{of} {self.unit} ({dt:.1f} s)"
        rate = f" ({self.rate:.1f} {self.unit}/s)" if self.done and dt > 0 else ""
        count = f"{self.done} {self.unit} in " if self.done else ""
        return f"{self.what}: {count}{dt:.1f} s{rate}"

    # -- drawing ------------------------------------------------------------
    def _write(self, text):
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):         # a closed or broken stderr never stops the work
            pass

    def _draw(self, force=False):
        now = self.timer()
        if now - self.t0 < self.quiet_under_s:
            return
        if not force and self._last_draw is not None and now - self._last_draw < REDRAW_S:
            return
        self._last_draw = now
        self._write("\r\x1b[K" + self.line()[: self._columns() - 1])   # one line: a wrapped bar cannot be redrawn
        self._drawn = True

    def _columns(self) -> int:
        try:
            n = os.get_terminal_size(self.stream.fileno()).columns
        except (AttributeError, OSError, ValueError):
            n = 0
        return n if n >= 20 else 80            # a terminal that reports no size (a fresh pty): 80

    def _clear(self):
        if self._drawn:
            self._write("\r\x1b[K")
            self._drawn = False

    def update(self, n=1) -> None:
        """``n`` more items done; redraws the bar on a terminal (at most every 0.1 s)."""
        with self._lock:
            self.done += n
            if self.tty and not self._closed:
                self._draw()

    def say(self, message: str, to=None) -> None:
        """Write a line of the command's own without garbling the bar: on the bar's stream, or on ``to``
        (stdout, say) with the bar cleared first."""
        with self._lock:
            self._clear()
            if to is None or to is self.stream:
                self._write(message.rstrip("\n") + "\n")
            else:
                print(message, file=to, flush=True)
            if self.tty and not self._closed:
                self._draw(force=True)

    def close(self, interrupted=False) -> str:
        """Clear the bar and write the summary line (see the class); returns it."""
        with self._lock:
            text = self.summary(interrupted)
            if self._closed:
                return text
            self._closed = True
            self._clear()
            if interrupted or self.elapsed_s >= self.quiet_under_s:
                self._write(text + "\n")
            return text

    def discard(self) -> None:
        """Clear the bar and write no summary (an error message of the command's own says what happened)."""
        with self._lock:
            self._closed = True
            self._clear()

    def __enter__(self):
        if self.tty:
            with self._lock:
                self._draw(force=True)
        return self

    def __exit__(self, kind, exc, tb):
        if kind is None or issubclass(kind, KeyboardInterrupt):
            self.close(interrupted=kind is not None)
        else:                                   # an error: its own message says what happened
            self.discard()
        return False

    @contextmanager
    def ticking(self, every_s=0.2):
        """Redraw the elapsed time from a background thread while the block runs (work with no items)."""
        stop = threading.Event()

        def tick():
            while not stop.wait(every_s):
                with self._lock:
                    if self.tty and not self._closed:
                        self._draw(force=True)
        t = threading.Thread(target=tick, name="waldo-progress", daemon=True)
        t.start()
        try:
            yield self
        finally:
            stop.set()
            t.join()
