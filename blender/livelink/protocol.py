"""The ``waldo-live`` v1 wire format: framing and validation (no bpy).

A message is a 4-byte big-endian unsigned length followed by that many bytes of
UTF-8 JSON holding one object with a ``"type"``.  Nothing received is ever
exec'd, eval'd or unpickled: :func:`decode` parses JSON and
:func:`validate` checks every field against the schema below, raising
:class:`ProtocolError` with the reason.  See ``docs/protocol.md``.
"""
from __future__ import annotations

import json
import math
import struct

PROTOCOL = "waldo-live"
VERSION = 1
DEFAULT_PORT = 11000
DEFAULT_MAX_BYTES = 256 * 1024
HEADER = struct.Struct(">I")

POSE_TYPES = ("pose", "values")              # pose frames: may be dropped when Blender lags
COMMANDS = {
    # name: {arg: type or tuple of allowed values}
    "keyframe": {"what": ("rotation", "location", "both"), "bones": "names", "frame": "number"},
    "delete_keys": {"bones": "names", "frame": "number"},
    "delete_all": {},
    "step_frame": {"n": "int"},
    "first_frame": {},
    "last_frame": {},
    "copy_pose": {"frame": "number", "bones": "names"},
    "paste_pose": {"frame": "number", "mirrored": "bool"},
    "record": {"on": "bool", "what": ("rotation", "location", "both")},
    "configuration": {"name": "str"},
    "register": {"values": "values"},
    "play": {"on": "bool"},
    "ping": {},
}
_REQUIRED = {"configuration": ("name",), "step_frame": ("n",), "record": ("on",), "register": ("values",)}


class ProtocolError(ValueError):
    """A message that breaks the protocol; the text is the logged reason."""


def encode(msg):
    """Frame one message (a dict) as bytes: length prefix + compact UTF-8 JSON."""
    body = json.dumps(msg, separators=(",", ":"), allow_nan=False).encode("utf-8")
    return HEADER.pack(len(body)) + body


# Bounds: every number must mean something on its channel (docs/protocol.md, "Values").
ROT_TOLERANCE = 0.01          # |‖q‖ − 1| allowed for a rotation quaternion (then normalised)
LOC_LIMIT_M = 1.0e4           # |location| per axis, metres
VALUE_LIMIT = 2.0 ** 31       # |element reading|: an EV3 tacho count is a 32-bit integer (degrees)
MAX_FRAME = 1048574           # Blender's largest scene frame (MAXFRAME)
T_LIMIT_S = 1.0e12            # |t|, seconds
MAX_SEQ = 2 ** 63 - 1

_POSE_KEYS = {"rot", "loc"}
_NUM = (int, float)


def _numbers(v, n, limit):
    """``v`` is a list of ``n`` ints/floats (bools excluded) with ``|x| <= limit`` (so finite)."""
    if type(v) is not list or len(v) != n:
        return False
    for x in v:
        if type(x) not in _NUM or not -limit <= x <= limit:      # NaN fails both comparisons
            return False
    return True


def _finite(v, limit=math.inf):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and -limit <= v <= limit


def _text(s):
    """``s`` is a str that UTF-8 can encode (no lone surrogates, which JSON escapes allow)."""
    if type(s) is not str:
        return False
    if s.isascii():
        return True
    try:
        s.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _reject_constant(name):
    raise ValueError(f"non-finite number {name}")


_DECODER = json.JSONDecoder(parse_constant=_reject_constant)     # one for every message (json.loads makes one each)


def decode(body):
    """Parse one message body (bytes) into a dict; raises :class:`ProtocolError`."""
    try:
        msg = _DECODER.decode(body.decode("utf-8"))
    except UnicodeDecodeError:
        raise ProtocolError("message is not UTF-8") from None
    except RecursionError:
        raise ProtocolError("message nests too deeply") from None
    except ValueError as e:
        raise ProtocolError(f"message is not valid JSON ({e})") from None
    if not isinstance(msg, dict):
        raise ProtocolError("message is not a JSON object")
    return msg


def _values(v, what="values"):
    if not isinstance(v, dict) or not all(_text(k) and _finite(x, VALUE_LIMIT) for k, x in v.items()):
        raise ProtocolError(f"{what} must map element ids to numbers within ±{VALUE_LIMIT:.0f}")
    return {k: float(x) for k, x in v.items()}


def seq_of(msg):
    """The message's ``seq`` when it is a valid one (to answer a refusal with it), else None."""
    seq = msg.get("seq")
    return seq if type(seq) is int and 0 <= seq <= MAX_SEQ else None


def _seq(msg):
    seq = msg.get("seq", 0)
    if type(seq) is not int or not 0 <= seq <= MAX_SEQ:
        raise ProtocolError(f"seq must be an integer from 0 to {MAX_SEQ}")
    return seq


def validate(msg):
    """Check a decoded message against the schema; returns a clean copy.

    Raises
    ------
    ProtocolError
        Unknown type or command, a missing, ill-typed or out-of-bounds field.
    """
    try:
        return _validate(msg)
    except RecursionError:          # the repr of a deeply nested field in a reason
        raise ProtocolError("message nests too deeply") from None


def _validate(msg):
    t = msg.get("type")
    if t == "hello":
        if msg.get("protocol") != PROTOCOL:
            raise ProtocolError(f"hello names protocol {msg.get('protocol')!r}, expected {PROTOCOL!r}")
        if msg.get("version") != VERSION:
            raise ProtocolError(f"protocol version {msg.get('version')!r} is not supported (server speaks {VERSION})")
        if not _text(msg.get("token")):
            raise ProtocolError("hello needs a string token (UTF-8)")
        client = msg.get("client", "")
        return {"type": t, "version": VERSION, "token": msg["token"], "client": client[:80] if _text(client) else ""}
    seq = _seq(msg)
    out = {"type": t, "seq": seq, "ack": bool(msg.get("ack", False))}
    if "t" in msg:
        if not _finite(msg["t"], T_LIMIT_S):
            raise ProtocolError(f"t must be a number of seconds within ±{T_LIMIT_S:g}")
        out["t"] = float(msg["t"])
    if t == "pose":
        bones = msg.get("bones")
        if type(bones) is not dict or not bones:
            raise ProtocolError("pose needs a non-empty 'bones' object")
        for name, b in bones.items():          # hot path (1000+ frames/s): checks only, no copies
            if not _text(name):
                raise ProtocolError(f"pose bone name {name!r} is not valid UTF-8")
            if type(b) is not dict or not b or not b.keys() <= _POSE_KEYS:
                raise ProtocolError(f"pose bone {name!r} must be an object with 'rot' and/or 'loc'")
            q = b.get("rot")
            if q is not None:
                if not _numbers(q, 4, 2.0):
                    raise ProtocolError(f"bone {name!r} rot must be a list of 4 numbers (w, x, y, z), "
                                        "a unit quaternion")
                norm = math.hypot(*q)
                if abs(norm - 1.0) > ROT_TOLERANCE:
                    raise ProtocolError(f"bone {name!r} rot is not a unit quaternion (norm {norm:.6g}; "
                                        f"1 ± {ROT_TOLERANCE:g} is normalised, the rest refused)")
            v = b.get("loc")
            if v is not None and not _numbers(v, 3, LOC_LIMIT_M):
                raise ProtocolError(f"bone {name!r} loc must be a list of 3 numbers of metres "
                                    f"within ±{LOC_LIMIT_M:g}")
        out["bones"] = bones
        return out
    if t == "values":
        out["values"] = _values(msg.get("values"))
        return out
    if t == "command":
        name = msg.get("name")
        if name not in COMMANDS:
            raise ProtocolError(f"unknown command {name!r}")
        args = msg.get("args", {})
        if not isinstance(args, dict):
            raise ProtocolError(f"command {name!r}: args must be an object")
        spec = COMMANDS[name]
        clean = {}
        for k, v in args.items():
            kind = spec.get(k)
            if kind is None:
                raise ProtocolError(f"command {name!r} takes no argument {k!r}")
            if isinstance(kind, tuple):
                ok = v in kind
            elif kind == "names":
                ok = isinstance(v, list) and all(_text(x) for x in v)
            elif kind == "number":
                ok = _finite(v, MAX_FRAME)
            elif kind == "int":
                ok = type(v) is int and -2 * MAX_FRAME <= v <= 2 * MAX_FRAME
            elif kind == "bool":
                ok = isinstance(v, bool)
            elif kind == "str":
                ok = _text(v)
            else:  # values
                clean[k] = _values(v, f"command {name!r}: {k}")
                continue
            if not ok:
                raise ProtocolError(f"command {name!r}: bad value for {k!r}")
            clean[k] = v
        for k in _REQUIRED.get(name, ()):
            if k not in clean:
                raise ProtocolError(f"command {name!r} needs {k!r}")
        out["name"], out["args"] = name, clean
        return out
    raise ProtocolError(f"unknown message type {t!r}")


class Reader:
    """Incremental de-framer: feed bytes, get message bodies; enforces the size limit."""

    def __init__(self, max_bytes=DEFAULT_MAX_BYTES):
        self.max_bytes = max_bytes
        self._buf = bytearray()

    def feed(self, data, max_bodies=None):
        """Add received bytes; returns the list of complete bodies (at most ``max_bodies``).

        Raises :class:`ProtocolError` when a length prefix exceeds the limit (the
        stream cannot be trusted after that; the caller closes it).  Bodies
        complete before such a prefix are returned first; the next call (``feed(b"")``
        after the caller has handled them, perhaps raising :attr:`max_bytes`) raises.
        With ``max_bodies``, what is left stays bytes for the next call (a server
        frames only what it is about to handle: a flood costs it nothing until then).
        """
        self._buf += data
        out = []
        while len(self._buf) >= HEADER.size and (max_bodies is None or len(out) < max_bodies):
            (n,) = HEADER.unpack_from(self._buf)
            if n > self.max_bytes:
                if out:
                    break
                raise ProtocolError(f"message of {n} bytes exceeds the {self.max_bytes}-byte limit")
            if len(self._buf) < HEADER.size + n:
                break
            out.append(bytes(self._buf[HEADER.size:HEADER.size + n]))
            del self._buf[:HEADER.size + n]
        return out
