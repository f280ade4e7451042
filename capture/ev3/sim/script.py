"""Trajectories the simulated devices follow, in element units (degrees, metres, 0/1).

A script maps a port name ("A".."D", "1".."4") to a value: motors and gyro in
degrees, ultrasonic and infrared in metres, touch 0 or 1.  A gyro value may be a
dict ``{"angle": deg, "rate": deg/s}``.
"""
from __future__ import annotations

import bisect
import math
import threading


class StaticScript:
    """Values that change only when a test (or the CLI) sets them."""

    def __init__(self, values=None):
        self._lock = threading.Lock()
        self._values = dict(values or {})

    def set(self, port, value):
        """Set the value of ``port`` (element units)."""
        with self._lock:
            self._values[str(port)] = value

    def frame(self, now_s, index):
        """Values at time ``now_s`` (seconds) for the ``index``-th reading command."""
        with self._lock:
            return dict(self._values)


class FrameScript:
    """A list of frames played per reading command or against the clock.

    Parameters
    ----------
    frames : list of dict
        Each ``{"t": seconds, "<port>": value, ...}``; ``t`` is only used when
        ``clock="time"``.
    clock : {"request", "time"}
        ``"request"``: the k-th command that reads values gets frame k (the
        last frame repeats, or the script loops), so a test knows exactly which
        value each sample must carry.  ``"time"``: frames are played in real
        time from the first read, linearly interpolated (a replayed take).
    loop : bool
        Start again after the last frame.
    step : iterable of str
        Ports whose values are held, not interpolated, between frames (touch
        sensors: a press registers at its frame's time, not earlier).
    """

    def __init__(self, frames, clock="request", loop=False, step=()):
        if not frames:
            raise ValueError("a frame script needs at least one frame")
        if clock not in ("request", "time"):
            raise ValueError("clock must be 'request' or 'time'")
        self.frames = [dict(f) for f in frames]
        self.clock = clock
        self.loop = loop
        self._times = [float(f.get("t", i)) for i, f in enumerate(self.frames)]
        self.step = frozenset(str(p) for p in step)
        self._t0 = None

    def expected(self, index):
        """The frame the ``index``-th reading command gets (``clock="request"``)."""
        n = len(self.frames)
        k = index % n if self.loop else min(index, n - 1)
        return {p: v for p, v in self.frames[k].items() if p != "t"}

    def frame(self, now_s, index):
        """Values at time ``now_s`` (seconds) / for reading command ``index``."""
        if self.clock == "request":
            return self.expected(index)
        if self._t0 is None:
            self._t0 = now_s
        t = now_s - self._t0
        span = self._times[-1] - self._times[0]
        if self.loop and span > 0:
            t = self._times[0] + (t % span)
        else:
            t = self._times[0] + t
        i = bisect.bisect_right(self._times, t)
        if i <= 0:
            return self.expected(0)
        if i >= len(self.frames):
            return self.expected(len(self.frames) - 1)
        a, b = self.frames[i - 1], self.frames[i]
        ta, tb = self._times[i - 1], self._times[i]
        w = (t - ta) / (tb - ta) if tb > ta else 1.0
        out = {}
        for p, va in a.items():
            if p == "t":
                continue
            vb = b.get(p, va)
            if p in self.step:
                out[p] = vb if w >= 1.0 else va
            elif isinstance(va, (int, float)) and isinstance(vb, (int, float)):
                out[p] = va + w * (vb - va)
            else:
                out[p] = va
        return out


def sine_script(ports, period_s=4.0, rate_hz=100.0):
    """A looping demo script: every motor and gyro swings, distances breathe, touch blinks.

    Parameters
    ----------
    ports : dict
        Port name -> element type ("large", "gyro", ...).
    period_s : float
        Period of the motion in seconds.
    rate_hz : float
        Frame rate of the generated script.
    """
    n = max(2, int(period_s * rate_hz))
    frames = []
    for k in range(n + 1):
        t = k / rate_hz
        ph = 2 * math.pi * t / period_s
        f = {"t": t}
        for i, (port, kind) in enumerate(sorted(ports.items())):
            s = math.sin(ph + i)
            if kind in ("large", "medium"):
                f[port] = round(90 * s)
            elif kind == "gyro":
                f[port] = {"angle": round(45 * s), "rate": round(45 * 2 * math.pi / period_s * math.cos(ph + i))}
            elif kind == "ultrasonic":
                f[port] = round(0.5 + 0.3 * s, 3)
            elif kind == "infrared":
                f[port] = round(0.35 + 0.25 * s, 3)
            elif kind == "touch":
                f[port] = 1 if s > 0.7 else 0
        frames.append(f)
    return FrameScript(frames, clock="time", loop=True, step=touch_ports(ports))


def touch_ports(ports):
    """The ports of ``ports`` (port -> element type) that hold touch sensors (stepped, never interpolated)."""
    return {str(p).upper() for p, kind in ports.items() if kind == "touch"}
