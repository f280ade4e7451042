"""Messages Blender sends on its own over the live link: ``follow`` and ``limits``, version 1 (no bpy).

docs/protocol.md, "Blender → app: follow v1".  Built by :mod:`.follow` (Blender's side),
checked by :func:`validate_push` on the app's side before anything moves: nothing received
is trusted, and a message of another version is refused (the app says so and moves nothing).
"""
from __future__ import annotations

from . import protocol as P

PUSH_VERSION = 1
PUSH_TYPES = ("follow", "limits")
REASONS = ("frame", "stop", "paste", "configuration", "request")
MAX_SPEED_DEG_S = 10000.0
_LIMIT_DEG = 1.0e6


class PushError(ValueError):
    """A follow or limits message that breaks its schema (the text is the reason)."""


def follow_message(reason, frame, configuration, bones, speed_deg_s, hold):
    """The ``follow`` message: the active configuration's bones at ``frame``.

    Parameters
    ----------
    reason : str
        One of :data:`REASONS`.
    frame : int
    configuration : str
    bones : dict
        Bone -> ``{"rot": [w, x, y, z], "loc": [x, y, z]}`` (local, relative to rest; metres).
    speed_deg_s : float
        The motors' speed the animator set (degrees of shaft per second).
    hold : bool
        Keep the motors braked at the pose (else release them there).
    """
    return {"type": "follow", "version": PUSH_VERSION, "reason": reason, "frame": int(frame),
            "configuration": configuration, "bones": bones, "speed_deg_s": float(speed_deg_s),
            "hold": bool(hold)}


def limits_message(configuration, bones):
    """The ``limits`` message: bone -> one ``[lo, hi]`` (degrees, None = free) per rotation-order slot."""
    return {"type": "limits", "version": PUSH_VERSION, "configuration": configuration, "bones": bones}


def _bound(x):
    return x is None or (type(x) in (int, float) and -_LIMIT_DEG <= x <= _LIMIT_DEG)


def validate_push(msg):
    """Check a ``follow`` or ``limits`` message; returns it, or raises :class:`PushError`."""
    t = msg.get("type")
    if t not in PUSH_TYPES:
        raise PushError(f"unknown message type {t!r}")
    if msg.get("version") != PUSH_VERSION:
        raise PushError(f"{t} version {msg.get('version')!r} is not supported (this waldo reads {PUSH_VERSION})")
    if not P._text(msg.get("configuration")):
        raise PushError(f"{t} needs a configuration name")
    bones = msg.get("bones")
    if type(bones) is not dict or not all(P._text(k) for k in bones):
        raise PushError(f"{t} needs a 'bones' object")
    if t == "limits":
        for name, slots in bones.items():
            if type(slots) is not list or len(slots) > 3 or not all(
                    type(s) is list and len(s) == 2 and _bound(s[0]) and _bound(s[1]) for s in slots):
                raise PushError(f"limits of bone {name!r} must be up to 3 [lo, hi] pairs of degrees or null")
        return msg
    if msg.get("reason") not in REASONS:
        raise PushError(f"follow reason {msg.get('reason')!r} is not one of {', '.join(REASONS)}")
    if type(msg.get("frame")) is not int or abs(msg["frame"]) > P.MAX_FRAME:
        raise PushError("follow needs an integer frame")
    speed = msg.get("speed_deg_s")
    if type(speed) not in (int, float) or not 0 < speed <= MAX_SPEED_DEG_S:
        raise PushError(f"follow speed_deg_s must be a number in (0, {MAX_SPEED_DEG_S:g}]")
    if type(msg.get("hold")) is not bool:
        raise PushError("follow hold must be true or false")
    for name, b in bones.items():
        if type(b) is not dict or not b.keys() <= {"rot", "loc"}:
            raise PushError(f"follow bone {name!r} must be an object with 'rot' and/or 'loc'")
        q = b.get("rot")
        if q is not None and (not P._numbers(q, 4, 2.0) or abs(sum(x * x for x in q) ** 0.5 - 1) > P.ROT_TOLERANCE):
            raise PushError(f"follow bone {name!r} rot must be a unit quaternion (w, x, y, z)")
        v = b.get("loc")
        if v is not None and not P._numbers(v, 3, P.LOC_LIMIT_M):
            raise PushError(f"follow bone {name!r} loc must be 3 numbers of metres within ±{P.LOC_LIMIT_M:g}")
    return msg
