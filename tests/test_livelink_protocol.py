"""Fuzzing the live-link parser (no bpy): whatever bytes arrive, only ProtocolError, and what passes is sane.

Draws deep nesting, huge finite numbers, lone surrogates and half frames (issue 10).
"""
import json
import math
import struct

from hypothesis import given, settings, strategies as st

from waldo.blender.livelink import protocol as P

# text with lone surrogates mixed in (JSON can carry them as \\udXXX escapes)
CHARS = list("aZ09 _.-\"\\/\n\x00\x7f") + ["\u00e9", "\u20ac", "\U0001f600", "\ufeff", "\ud800", "\udbff",
                                                  "\udc80", "\udfff"]
TEXT = st.lists(st.sampled_from(CHARS), max_size=12).map("".join) | st.sampled_from(["Base", "Arm", "large1"])
HUGE = st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.sampled_from([1e300, -1e300, 1e39, 3.5e38]),
                 st.integers(-2**70, 2**70))
NUMBER = st.one_of(HUGE, st.floats(-2, 2), st.integers(-3, 3))
JSONISH = st.recursive(st.one_of(st.none(), st.booleans(), NUMBER, TEXT),
                       lambda kids: st.one_of(st.lists(kids, max_size=4), st.dictionaries(TEXT, kids, max_size=4)),
                       max_leaves=8)
FIELDS = st.sampled_from(["type", "seq", "ack", "t", "bones", "values", "name", "args", "token", "protocol",
                          "version", "client"])


@st.composite
def messages(draw):
    """Message-shaped objects: real types and fields, hostile values."""
    kind = draw(st.sampled_from(["pose", "values", "command", "hello", "other"]))
    msg = {"type": kind if kind != "other" else draw(JSONISH), "seq": draw(st.one_of(st.integers(-2, 2**64), JSONISH))}
    if kind == "pose":
        bones = draw(st.dictionaries(TEXT, st.fixed_dictionaries({}, optional={
            "rot": st.lists(NUMBER, min_size=3, max_size=5), "loc": st.lists(NUMBER, min_size=2, max_size=4)}),
            max_size=3))
        msg["bones"] = bones
    elif kind == "values":
        msg["values"] = draw(st.dictionaries(TEXT, NUMBER, max_size=3))
    elif kind == "command":
        msg["name"] = draw(st.one_of(st.sampled_from(sorted(P.COMMANDS)), TEXT))
        msg["args"] = draw(st.dictionaries(st.sampled_from(["what", "bones", "frame", "n", "on", "name", "values",
                                                            "mirrored"]), JSONISH, max_size=3))
    elif kind == "hello":
        msg.update(protocol="waldo-live", version=1, token=draw(TEXT), client=draw(JSONISH))
    msg.update(draw(st.dictionaries(FIELDS, JSONISH, max_size=2)))
    return msg


def _body(draw_kind, data):
    if draw_kind == "message":
        return json.dumps(data).encode()               # ensure_ascii: lone surrogates become \\udXXX escapes
    if draw_kind == "deep":
        n, opener = data
        return (b'{"type": "pose", "seq": 1, "bones": ' + opener * n + (b"]" if opener == b"[" else b"}") * n
                + b"}")
    return data


BODIES = st.one_of(
    st.tuples(st.just("message"), messages()),
    st.tuples(st.just("message"), JSONISH),
    st.tuples(st.just("deep"), st.tuples(st.sampled_from([0, 1, 5, 999, 1000, 1001, 3000]), st.sampled_from([b"[", b'{"a":']))),
    st.tuples(st.just("bytes"), st.binary(max_size=200)),
)


def _check_sane(msg):
    """What validate() lets through is bounded and encodable (independent of its code: the docs' table)."""
    def text(s):
        assert isinstance(s, str)
        s.encode("utf-8")
    for k in ("token", "client", "name"):
        if k in msg:
            text(msg[k])
    assert isinstance(msg.get("seq", 0), int) and 0 <= msg.get("seq", 0) < 2**63
    if msg["type"] == "pose":
        for name, b in msg["bones"].items():
            text(name)
            if "rot" in b:
                n = math.sqrt(math.fsum(float(x) ** 2 for x in b["rot"]))
                assert len(b["rot"]) == 4 and abs(n - 1) <= 0.01
            if "loc" in b:
                assert len(b["loc"]) == 3 and all(abs(x) <= 1e4 for x in b["loc"])
    if msg["type"] == "values":
        assert all(abs(v) <= 2**31 and math.isfinite(v) for v in msg["values"].values())
        for k in msg["values"]:
            text(k)
    if msg["type"] == "command":
        for k, v in msg["args"].items():
            if k == "frame":
                assert math.isfinite(v) and abs(v) <= 1048574
            elif k == "values":
                assert all(math.isfinite(x) and abs(x) <= 2**31 for x in v.values())
            elif k == "bones":
                for x in v:
                    text(x)
            elif isinstance(v, str):
                text(v)


@settings(max_examples=150, deadline=None)
@given(BODIES)
def test_fuzz_decode_and_validate_raise_only_protocol_error(drawn):
    body = _body(*drawn)
    try:
        msg = P.validate(P.decode(body))
    except P.ProtocolError as e:
        assert str(e)
        return
    _check_sane(msg)
    P.encode(msg)                                     # a validated message can always be re-encoded


@settings(max_examples=60, deadline=None)
@given(st.lists(BODIES, min_size=1, max_size=4), st.lists(st.integers(0, 400), max_size=8), st.integers(0, 50))
def test_fuzz_reader_reassembles_half_frames(drawn, cuts, short):
    """Split anywhere (a half frame, a half length prefix), the de-framer returns exactly the bodies sent,
    and a stream cut short returns only the complete ones."""
    bodies = [_body(*d) for d in drawn]
    stream = b"".join(struct.pack(">I", len(b)) + b for b in bodies)
    stream = stream[:max(0, len(stream) - short)]
    r = P.Reader(1 << 20)
    got, pos = [], 0
    for c in sorted(set(cuts)) + [len(stream)]:
        c = min(c, len(stream))
        if c >= pos:
            got += r.feed(stream[pos:c])
            pos = c
    complete, off = [], 0
    for b in bodies:
        off += 4 + len(b)
        if off <= len(stream):
            complete.append(b)
    assert got == complete


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.binary(max_size=16))
def test_fuzz_reader_refuses_oversized_prefixes(n, rest):
    r = P.Reader(4096)
    try:
        out = r.feed(struct.pack(">I", n)) + r.feed(rest[:n])
    except P.ProtocolError as e:
        assert n > 4096 and "exceeds" in str(e)
        return
    assert n <= 4096 and out == ([rest[:n]] if len(rest) >= n else [])
