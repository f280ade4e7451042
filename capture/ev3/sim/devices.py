"""Devices plugged into the simulated brick's ports.

A motor follows its script (the animator turning it by hand) until a command
moves or brakes it; a sensor reports its script value in the units of its
current EV3 mode.  Ramps are not modelled: a step move runs at constant speed
(the rated speeds, :data:`MAX_SPEED_DEG_S`).  A braked motor yields up to
``give_deg`` to the hand; ``stops`` puts an obstacle in the way of powered moves
(the motor stalls there: its tacho stops while the move stays busy).
"""
from __future__ import annotations

import math

from .. import opcodes as op
from ..devices import IR_METRES_PER_PERCENT, BY_ELEMENT

MAX_SPEED_DEG_S = {op.TYPE_LARGE_MOTOR: 1050.0, op.TYPE_MEDIUM_MOTOR: 1560.0}


def type_id_of(name):
    """EV3 type number of an element type name ("large", "gyro", ...) or "none"."""
    if name in (None, "none", ""):
        return op.TYPE_NONE
    if name == "color":
        return op.TYPE_COLOR
    try:
        return BY_ELEMENT[name].type_id
    except KeyError:
        raise ValueError(f"unknown device {name!r}; use one of {sorted(BY_ELEMENT)} or none") from None


class SimMotor:
    """A tacho motor: position in degrees, tacho count = round(position) - zero."""

    def __init__(self, type_id):
        self.type_id = type_id
        self.mode = 0
        self.state = "free"      # free | hold | run | step
        self.offset = 0.0        # free position = script value + offset
        self.zero = 0            # set by opOutput_Clr_Count
        self.speed_pct = 0
        self._t0 = 0.0
        self._p0 = 0.0
        self._v = 0.0            # deg/s, signed
        self._total = None       # degrees of a step move, None for run
        self._brake = False
        self._hand0 = 0.0        # script value when the brake took hold
        self.give_deg = 0.0      # how far the hand can turn the braked motor (a real hold yields a little)
        self.stops = None        # (lo, hi) degrees: an obstacle no powered move gets past (a stall)
        self.stalled_at = None   # brick time (s) the last move ran into the obstacle
        self.stop_times = []     # brick time (s) of every opOutput_Stop

    def position(self, now, script_value):
        """Position in degrees at time ``now`` (s) given the script value (deg)."""
        if self.state == "free":
            return float(script_value) + self.offset
        if self.state == "hold":
            return self._p0 + max(-self.give_deg, min(self.give_deg, float(script_value) - self._hand0))
        travelled = abs(self._v) * (now - self._t0)
        if self.state == "step" and travelled >= self._total:
            travelled = self._total
            end = self._p0 + math.copysign(travelled, self._v)
            if self._blocked(end) is None:
                self._finish(end, script_value, self._brake)
                return end
        p = self._p0 + math.copysign(travelled, self._v)
        wall = self._blocked(p)
        if wall is None:
            return p
        if self.stalled_at is None:             # powered against the obstacle: the tacho stops, still busy
            self.stalled_at = self._t0 + abs(wall - self._p0) / abs(self._v)
        return wall

    def _blocked(self, p):
        """The obstacle ``p`` runs into (its position), or None."""
        if self.stops is None:
            return None
        lo, hi = self.stops
        if p < lo and self._v < 0 <= self._p0 - lo:
            return lo
        if p > hi and self._v > 0 <= hi - self._p0:
            return hi
        return None

    def _finish(self, pos, script_value, brake):
        if brake:
            self.state, self._p0, self._hand0 = "hold", pos, float(script_value)
        else:
            self.state, self.offset = "free", pos - float(script_value)

    def tacho(self, now, script_value):
        """Tacho count (integer degrees since the last Clr_Count)."""
        return int(round(self.position(now, script_value))) - self.zero

    def busy(self, now, script_value):
        self.position(now, script_value)
        return self.state in ("run", "step")

    def clear_count(self, now, script_value):
        self.zero = int(round(self.position(now, script_value)))

    def stop(self, now, script_value, brake):
        self.stop_times.append(now)
        self._finish(self.position(now, script_value), script_value, bool(brake))

    def start(self, now, script_value):
        """opOutput_Start after opOutput_Speed: run until stopped."""
        if self.speed_pct == 0:
            return
        self._move(now, script_value, self.speed_pct, None, False)

    def step(self, now, script_value, speed_pct, degrees, brake):
        """opOutput_Step_Speed: move ``degrees`` (>= 0) at ``speed_pct`` (sign = direction)."""
        self._move(now, script_value, speed_pct, float(max(0, degrees)), brake)

    def _move(self, now, script_value, speed_pct, total, brake):
        p = self.position(now, script_value)
        speed_pct = max(-100, min(100, int(speed_pct)))
        if speed_pct == 0 or total == 0:
            self._finish(p, script_value, brake)
            return
        self.state = "run" if total is None else "step"
        self._t0, self._p0, self._total, self._brake = now, p, total, brake
        self.stalled_at = None
        self._v = MAX_SPEED_DEG_S[self.type_id] * speed_pct / 100.0

    def read(self, mode, now, script_value, nvalues):
        """SI values in ``mode``: 0 degrees, 1 rotations, 2 speed percent."""
        count = self.tacho(now, script_value)
        if mode in (0, -1):
            return [float(count)] * nvalues, [count] * nvalues
        if mode == 1:
            return [count / 360.0] * nvalues, [count] * nvalues
        speed = 0 if self.state in ("free", "hold") else int(100 * self._v / MAX_SPEED_DEG_S[self.type_id])
        return [float(speed)] * nvalues, [speed] * nvalues


class SimSensor:
    """A sensor reporting its script value (element units) in the units of its EV3 mode."""

    def __init__(self, type_id, mode=0):
        self.type_id = type_id
        self.mode = mode

    def read(self, mode, value, nvalues):
        """(SI values, RAW values) for a READY_SI / READY_RAW in ``mode``."""
        if mode != -1:
            self.mode = mode
        si = self._si(value)
        si = (si + [math.nan] * nvalues)[:nvalues]
        raw = [self._raw(v) for v in si]
        return si, raw

    def _si(self, value):
        t, m = self.type_id, self.mode
        if t == op.TYPE_GYRO:
            angle, rate = (value.get("angle", 0), value.get("rate", 0)) if isinstance(value, dict) else (value, 0)
            return {0: [angle], 1: [rate], 3: [angle, rate], 4: [angle]}.get(m, [math.nan])
        v = float(value if value is not None else 0)
        if t == op.TYPE_ULTRASONIC:
            return [round(v * 100.0, 1)] if m == 0 else [round(v * 100.0 / 2.54, 1)] if m == 1 else [math.nan]
        if t == op.TYPE_INFRARED:
            return [float(max(0, min(100, round(v / IR_METRES_PER_PERCENT))))] if m == 0 else [math.nan]
        if t == op.TYPE_TOUCH:
            return [1.0 if v else 0.0] if m == 0 else [0.0]
        if t == op.TYPE_COLOR:
            return [v]
        return [math.nan]

    def _raw(self, si):
        if math.isnan(si):
            return -2147483648
        if self.type_id == op.TYPE_ULTRASONIC:
            return int(round(si))         # centimetres, as ev3-dc's Ultrasonic expects
        return int(round(si))
