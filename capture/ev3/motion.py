"""Driving the prop's motors: moves to targets at a bounded speed and travel, brakes at joint limits, stalls.

:class:`Motion` shares the brick connection of the :class:`~capture.ev3.stream.Poller`
(one connection per brick) and runs in the same thread: the live loop calls
:meth:`Motion.update` with every fresh sample, so stall and limit checks cost no
extra polling.  Its rules (docs/ev3.md, "Motion"):

* a move never runs faster than the speed asked nor than ``max_speed_deg_s`` (the
  EV3 speed percent is rounded down), and a target more than ``max_travel_deg`` away
  is refused (reported, the motor left alone);
* a motor whose tacho has not changed for ``stall_s`` while its move is still busy
  (``opOutput_Test``) has stalled: it is stopped (released) and reported, so at a
  60 Hz sample rate it stops within about ``stall_s`` + 2 round trips + one sample;
* a motor at a joint limit (``set_limits``: readings ``lo``/``hi``) is braked there
  (moved back onto the limit if it overshot) and released when the hand turns it back
  by ``release_deg``;
* a move is given in steps of at most ``chunk_s`` of travel, the next while the last
  runs, so a motor whose brick link is lost stops by itself within ``chunk_s`` (an EV3
  finishes the step it was given and has no link watchdog);
* :meth:`stop_all` (a lost live link, the end of the session) releases every motor
  at once; after a lost brick connection the moves are abandoned and every motor is
  stopped as soon as the connection is back.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

from . import opcodes as op
from . import wire
from .sim.devices import MAX_SPEED_DEG_S
from .transport import BrickLost

#: shaft speed at 100 %, degrees per second: the simulator's table is the one statement of them (docs/ev3.md)
RATED_DEG_S = {"large": MAX_SPEED_DEG_S[op.TYPE_LARGE_MOTOR], "medium": MAX_SPEED_DEG_S[op.TYPE_MEDIUM_MOTOR]}
MIN_SPEED_DEG_S = 20.0      # slower, a stall could not be told from a move within stall_s
LINK_ERRORS = (BrickLost, OSError, TimeoutError, wire.ReplyError)


@dataclass
class _Move:
    target: float
    hold: bool
    pct: int
    started: float
    last_value: float
    last_change: float
    corrections: int = 0
    limit: bool = False        # a move back onto a joint limit
    end: float | None = None   # reading where the step given last ends (None: one step to the target)
    speed: float = 0.0         # degrees per second it was given


class Motion:
    """Moves, brakes and releases the motors of the live session.

    Parameters
    ----------
    client_of : callable
        Returns the connected :class:`~capture.ev3.client.Client`, or None while the
        brick is disconnected (``lambda: poller.client``).
    motors : dict
        Element id -> ``(port, type)``: ``("A", "large")``.
    max_speed_deg_s : float
        No move runs faster (degrees of motor shaft per second).
    max_travel_deg : float
        No move turns a motor further than this from where it is (degrees).
    tolerance_deg : float
        A motor within this of its target has arrived.
    stall_s : float
        Seconds without a tacho change, while powered, that make a stall.
    release_deg : float
        A motor braked at a limit is released when the hand turns it this far back.
    chunk_s : float
        A move is given to the brick in steps of at most this many seconds of travel, the next one
        while the last runs: when the brick link is lost, a motor stops by itself within ``chunk_s``.
    clock : callable
        Seconds (the samples' clock).
    """

    def __init__(self, client_of, motors, max_speed_deg_s=500.0, max_travel_deg=360.0, tolerance_deg=1.0,
                 stall_s=0.1, release_deg=1.0, chunk_s=0.25, clock=time.perf_counter):
        self.chunk_s = chunk_s
        self.settle_s = 0.03       # a tacho still this long has stopped (about 2 samples at 60 Hz)
        self.client_of, self.motors = client_of, dict(motors)
        self.max_speed_deg_s, self.max_travel_deg = float(max_speed_deg_s), float(max_travel_deg)
        self.tolerance_deg, self.stall_s, self.release_deg = tolerance_deg, stall_s, release_deg
        self.clock = clock
        self.moves = {}            # element -> _Move
        self.limits = {}           # element -> (lo, hi) readings
        self.braked = {}           # element -> the limit reading it is braked at
        self.reports = []          # sentences for the console (stalls, refusals, arrivals)
        self.stalls = []           # (element, reading, target, time)
        self.lost = False          # the brick went away during a move: stop all when it is back
        self.rtt_s = 0.0           # round trip of a step command (s), smoothed: a moving motor's reading is that old

    # ------------------------------------------------------------ commands
    def _call(self, fn, *args):
        client = self.client_of()
        if client is None:
            self._abandon()
            return None
        try:
            return fn(client, *args)
        except LINK_ERRORS as e:
            self._abandon(e)
            return None

    def _abandon(self, err=None):
        if self.moves or self.braked:
            self.reports.append("the brick link was lost during a move" + (f" ({err})" if err else "")
                                + "; every motor is stopped when it is back")
        if self.moves or self.braked or err is not None:
            self.lost = True
        self.moves.clear()
        self.braked.clear()

    def _port(self, e):
        return self.motors[e][0]

    def _pct(self, e, speed_deg_s):
        rated = RATED_DEG_S[self.motors[e][1]]
        return max(1, min(100, math.floor(100.0 * min(speed_deg_s, self.max_speed_deg_s) / rated)))

    def go(self, targets, current, speed_deg_s, hold=False):
        """Start moving motors to ``targets`` (element -> reading, degrees of tacho count).

        Parameters
        ----------
        targets : dict
            Element -> target reading; elements that are not motors here are ignored.
        current : dict
            Element -> its latest reading (a motor without one is not moved).
        speed_deg_s : float
            Shaft speed asked for (capped by ``max_speed_deg_s``).
        hold : bool
            Keep the motors braked at their targets (else release them there).

        Returns
        -------
        list of str
            The motors started.
        """
        speed = min(float(speed_deg_s), self.max_speed_deg_s)
        if not speed >= MIN_SPEED_DEG_S:
            self.reports.append(f"speed {speed_deg_s:g}°/s is below {MIN_SPEED_DEG_S:g}°/s (a stall could not "
                                "be told from a slow move): nothing moved")
            return []
        now, started, steps = self.clock(), [], {}
        for e, target in sorted(targets.items()):
            if e not in self.motors:
                continue
            cur = current.get(e)
            if cur is None or not math.isfinite(target):
                self.reports.append(f"{e}: no reading yet, not moved")
                continue
            if abs(target - cur) > self.max_travel_deg:
                self.reports.append(f"{e}: {abs(target - cur):.0f}° to go is beyond the travel limit "
                                    f"{self.max_travel_deg:g}°: not moved (turn it by hand)")
                continue
            self.braked.pop(e, None)
            pct = self._pct(e, speed)
            if abs(target - cur) <= self.tolerance_deg:
                self._call(lambda c, p: (c.hold if hold else c.release)([p]), self._port(e))
                self.moves.pop(e, None)
                continue
            mv = _Move(float(target), hold, pct, now, float(cur), now, speed=self._deg_s(e, pct))
            steps[self._port(e)] = (self._chunk(mv, cur), pct)     # from the sample: one command for all
            self.moves[e] = mv
            started.append(e)
        if steps and self._step(steps) is None:
            return []
        return started

    def _step(self, steps):
        """``Client.step_many`` (braking at the end), timing its round trip."""
        t = self.clock()
        n = self._call(lambda c: c.step_many(steps, brake=True))
        if n is not None:
            self.rtt_s += 0.25 * ((self.clock() - t) - self.rtt_s)
        return n

    def _deg_s(self, e, pct):
        return RATED_DEG_S[self.motors[e][1]] * pct / 100.0

    def _chunk(self, mv, cur):
        """The next step (signed whole degrees) of ``mv`` from reading ``cur``; notes where it ends."""
        most = max(1, math.floor(mv.speed * self.chunk_s))
        step = int(max(-most, min(most, round(mv.target) - round(cur))))
        mv.end = round(cur) + step
        return step

    def link_lost(self):
        """The poller lost the brick: the moves are abandoned (each motor stops at the end of its step)."""
        self._abandon()

    def set_limits(self, limits):
        """Joint limits as readings: element -> ``(lo, hi)`` (None: unlimited that side); ``{}`` clears them."""
        self.limits = {e: lim for e, lim in limits.items() if e in self.motors}
        for e in [e for e in self.braked if e not in self.limits]:
            self.braked.pop(e)
            self._call(lambda c, p: c.release([p]), self._port(e))

    def stop_all(self, reason=None):
        """Release every motor now (one command); moves and brakes are forgotten."""
        self.moves.clear()
        self.braked.clear()
        ports = sorted({p for p, _ in self.motors.values()})
        client = self.client_of()
        if client is None or not ports:
            return False
        try:
            client.release(ports)
        except LINK_ERRORS:
            self.lost = True
            return False
        self.lost = False
        if reason:
            self.reports.append(f"every motor stopped: {reason}")
        return True

    # ------------------------------------------------------------ samples
    def update(self, values, now=None):
        """Check moves and limits against one fresh sample (element -> reading)."""
        now = self.clock() if now is None else now
        if self.client_of() is None:
            if self.moves or self.braked:
                self._abandon()
            return
        if self.lost:
            self.stop_all("the brick link came back after a loss")
        steps = {}
        for e, mv in list(self.moves.items()):
            v = values.get(e)
            if v is None:
                continue
            if v != mv.last_value:
                mv.last_value, mv.last_change = v, now
            still = now - mv.last_change
            if abs(v - mv.target) <= self.tolerance_deg and mv.end in (None, round(mv.target)) \
                    and still >= self.settle_s:                      # its last step has ended here
                if round(v) != round(mv.target) and mv.corrections < 2:    # a count off: one more small step
                    mv.corrections += 1
                    mv.last_change = now
                    steps[self._port(e)] = (round(mv.target) - round(v), mv.pct)
                    continue
                del self.moves[e]
                if not mv.hold:
                    self._call(lambda c, p: c.release([p]), self._port(e))
            elif abs(v - mv.target) > self.tolerance_deg and still >= self.stall_s:
                self._settle(e, mv, v, now)
            elif mv.end is not None and mv.end != round(mv.target) \
                    and abs(mv.end - v) <= mv.speed * self.chunk_s / 2:      # the step runs out: give the next
                ahead = v + math.copysign(mv.speed * self.rtt_s, mv.end - v)  # where it is when the step arrives
                steps[self._port(e)] = (self._chunk(mv, ahead), mv.pct)
        if steps:
            self._step(steps)
        for e, (lo, hi) in self.limits.items():
            if e not in self.moves and values.get(e) is not None:
                self._limit(e, float(values[e]), lo, hi, now)

    def _settle(self, e, mv, v, now):
        """``e``'s tacho has stood still for ``stall_s`` short of its target: a stall, or a move that ended off."""
        busy = self._call(lambda c, p: c.busy([p]), self._port(e))
        if busy is None or e not in self.moves:
            return
        del self.moves[e]
        if busy:
            self._call(lambda c, p: c.release([p]), self._port(e))
            self.stalls.append((e, v, mv.target, now))
            self.reports.append(f"{e} stalled at {v:.0f}° on its way to {mv.target:.0f}°: stopped "
                                "(something blocks the prop)")
            return
        if mv.corrections < 2 and abs(v - mv.target) <= self.max_travel_deg:   # the step ended off the mark
            nxt = _Move(mv.target, mv.hold, mv.pct, now, v, now, mv.corrections + 1, mv.limit, speed=mv.speed or
                        self._deg_s(e, mv.pct))
            step = self._chunk(nxt, v)
            if self._step({self._port(e): (step, nxt.pct)}):
                self.moves[e] = nxt
            return
        self.reports.append(f"{e} ended at {v:.0f}°, not at {mv.target:.0f}°")
        if not mv.hold:
            self._call(lambda c, p: c.release([p]), self._port(e))

    def _limit(self, e, v, lo, hi, now):
        at = self.braked.get(e)
        if at is None:
            bound = hi if hi is not None and v >= hi else lo if lo is not None and v <= lo else None
            if bound is None:
                return
            self.braked[e] = bound
            self._call(lambda c, p: c.hold([p]), self._port(e))
            pct = self._pct(e, 4 * MIN_SPEED_DEG_S)            # it overshot while the sample travelled: back
            if self._call(lambda c, p: c.move_to(p, bound, pct, brake=True), self._port(e)):
                self.moves[e] = _Move(bound, True, pct, now, v, now, limit=True)
            return
        inward = (at - v) if at == hi else (v - at)
        if inward >= self.release_deg:                        # the hand turns it back: let go
            del self.braked[e]
            self._call(lambda c, p: c.release([p]), self._port(e))
