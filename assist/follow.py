"""``waldo live``'s side of "the prop follows Blender": follow/limits messages -> motor moves and brakes.

Blender sends the active configuration's bones when the frame changes, playback stops,
a pose is pasted or the configuration switches, and the bones' Limit Rotation bounds
(:mod:`blender.livelink.follow`, docs/protocol.md).  :class:`Follow` turns the pose
back into motor targets through the rig map (:func:`mapping.inverse.element_targets`,
with the offsets the session registered) and the limits into reading ranges
(:func:`mapping.inverse.limit_range`), and drives :class:`capture.ev3.motion.Motion`
from the live loop's own samples.  Bones bound to sensors are named once per
configuration: the animator sets them by hand.  ``waldo live --no-motion`` makes none.
"""
from __future__ import annotations

import sys

from waldo.blender.livelink.pushes import PushError, validate_push
from waldo.capture.ev3.motion import Motion
from waldo.capture.ev3.stream import Sample
from waldo.mapping.inverse import element_targets, limit_range
from waldo.mapping.movable import MOTOR_TYPES

MIN_RATE_HZ = 30.0       # slower samples cannot stop a stall within 200 ms


def add_follow_arguments(p):
    """``--no-motion``, ``--max-speed``, ``--max-travel`` of ``waldo live``."""
    p.add_argument("--no-motion", action="store_true",
                   help="never move or brake the prop's motors (Blender's 'prop follows timeline' is ignored)")
    p.add_argument("--max-speed", type=float, default=500.0, metavar="DEG_S",
                   help="no motor moves faster than this, whatever Blender asks (degrees/s, default 500)")
    p.add_argument("--max-travel", type=float, default=360.0, metavar="DEG",
                   help="a motor more than this from its target is not moved (degrees, default 360)")


class Follow:
    """Moves the prop to what Blender shows.

    Parameters
    ----------
    session : assist.live.LiveSession
        Its rig map, registration offsets and latest readings.
    client : blender.livelink.client.LiveLinkClient
        Its ``pushes`` are read; when it is ``closed`` every motor stops.
    motion : capture.ev3.motion.Motion
    out, err : file, optional
        Where progress and problems are written (default: sys.stdout, sys.stderr at the time).
    ready : callable, optional
        False while the rest pose is still to be registered (``--register-now``): poses are
        not followed before (the offsets would be wrong).
    """

    def __init__(self, session, client, motion, out=None, err=None, ready=None):
        self.session, self.client, self.motion = session, client, motion
        self.ready = ready or (lambda: True)
        for msg in [m for m in client.pushes if m.get("type") == "follow"]:
            client.pushes.remove(msg)        # the answer to the session's own start-up switch: nothing to follow
        self.out, self.err = out, err
        self.limits = {}            # bone -> [[lo, hi] per slot], as Blender last sent them
        self.told = set()           # configurations whose by-hand bones were named
        self.moves = 0
        self.refused = 0
        self.link_lost = False
        self._offsets = dict(session.offsets)

    def _conf(self, name):
        for c in self.session.doc["configurations"]:
            if c["name"] == name:
                return c
        return None

    def _say(self, text, err=False):
        print(text, file=(self.err or sys.stderr) if err else (self.out or sys.stdout), flush=True)

    def step(self, rec):
        """One record of the live loop: read Blender's messages, then check moves against a fresh sample."""
        if self.client.closed and not self.link_lost:
            self.link_lost = True
            self.motion.stop_all("the live link to Blender was lost")
        while self.client.pushes:
            self._handle(self.client.pushes.popleft())
        if isinstance(rec, Sample) and not rec.stale:
            self.motion.update(rec.values)
        elif isinstance(rec, Sample) and self.motion.client_of() is None:
            self.motion.link_lost()                    # the brick is gone: no move goes on when it is back
        if self.session.offsets != self._offsets:           # registered again: the limits move with the offsets
            self._offsets = dict(self.session.offsets)
            self.apply_limits()
        for r in self.motion.reports:
            self._say(f"waldo: {r}", err=True)
        self.motion.reports.clear()

    def _handle(self, msg):
        try:
            validate_push(msg)
        except PushError as e:
            self.refused += 1
            self._say(f"waldo: ignored a message from Blender: {e}", err=True)
            return
        conf = self._conf(msg["configuration"])
        if conf is None:
            self.refused += 1
            self._say(f"waldo: Blender's configuration {msg['configuration']!r} is not in this rig map", err=True)
            return
        if msg["type"] == "limits":
            self.limits = {"configuration": conf["name"], "bones": msg["bones"]}
            self.apply_limits()
            return
        if not self.ready():
            self._say("waldo: Blender's pose not followed: the rest pose is not registered yet", err=True)
            return
        inv = element_targets(conf, msg["bones"], self.session.offsets, self.session.latest,
                              movable=lambda e: e in self.motion.motors)
        if conf["name"] not in self.told:
            self.told.add(conf["name"])
            if inv.by_hand:
                self._say(f"follow: set by hand in configuration {conf['name']!r} (the prop cannot move them): "
                          + ", ".join(f"{b} ({e})" for b, e in sorted(set(inv.by_hand))), err=True)
        started = self.motion.go(inv.targets, self.session.latest, msg["speed_deg_s"], hold=msg["hold"])
        self.moves += 1
        if started:
            self._say(f"follow: frame {msg['frame']} ({msg['reason']}): moving {', '.join(started)}")

    def apply_limits(self):
        """The last limits Blender sent, as reading ranges with the current offsets (again after a registration)."""
        if not self.limits:
            return
        conf = self._conf(self.limits["configuration"])
        ranges = {}
        for b in conf["bindings"]:
            slots = self.limits["bones"].get(b["bone"])
            if b["channel"] != "rot" or not slots or b["slot"] >= len(slots) or b["element"] not in self.motion.motors:
                continue
            lo, hi = slots[b["slot"]]
            ranges[b["element"]] = limit_range(b, self.session.offsets.get(b["element"], 0.0), lo, hi)
        self.motion.set_limits(ranges)

    def close(self):
        """Release every motor (the session ends)."""
        self.motion.stop_all()


def start_follow(args, poller, session, client):
    """The :class:`Follow` of a ``waldo live`` run, or None (``--no-motion``, no motor, too slow a rate)."""
    if args.no_motion:
        print("live: motion off (--no-motion): the prop's motors are never moved or braked", flush=True)
        return None
    motors = {e.id: (e.port, e.type) for e in poller.elements if e.type in MOTOR_TYPES}
    if not motors:
        return None
    if args.rate and args.rate < MIN_RATE_HZ:
        print(f"waldo: motion off: at --rate {args.rate:g} a stalled motor could not be stopped within 200 ms "
              f"(use {MIN_RATE_HZ:g} or more)", file=sys.stderr)
        return None
    motion = Motion(lambda: poller.client, motors, max_speed_deg_s=args.max_speed, max_travel_deg=args.max_travel)
    return Follow(session, client, motion, ready=lambda: not args.register_now or bool(session.offsets))
