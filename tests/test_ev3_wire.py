"""EV3 wire format: our encoders against ev3-dc's, our reply parser against hand-built bytes, and fuzzing."""
import math
import struct

import pytest
from ev3_dc import functions as dc
from hypothesis import given, settings, strategies as st

from waldo.capture.ev3 import opcodes as op
from waldo.capture.ev3 import wire
from waldo.capture.ev3.sim.brick import SimBrick
from waldo.capture.ev3.sim.vm import Machine, VMError


@pytest.mark.parametrize("value", [-2**31, -40000, -32768, -300, -128, -127, -33, -32, -1, 0, 1, 31, 32,
                                   127, 128, 300, 32767, 32768, 2**31 - 1])
def test_lc_matches_ev3dc(value):
    # ev3-dc's LCX picks LC1 only down to -127 and LC2 down to -32767; both are valid encodings,
    # so compare decoded values through our VM, and bytes where the ranges agree.
    ours = wire.lc(value)
    if value not in (-128, -32768):
        assert ours == dc.LCX(value)
    m = Machine(SimBrick({}), ours, 0, 0)
    assert m.get("32") == value


@pytest.mark.parametrize("index", [0, 1, 31, 32, 127, 300, 1000])
def test_gv_lv_match_ev3dc(index):
    # ev3-dc packs indices 128..255 as signed bytes and fails (platform-notes section 7), so skip those
    assert wire.gv(index) == dc.GVX(index)
    assert wire.lv(index) == dc.LVX(index)
    assert wire.lcs("WALDO") == dc.LCS("WALDO")


def test_command_framing_matches_reference_layout():
    ops = bytes([op.opOutput_Get_Count]) + wire.lc(0) + wire.lc(2) + wire.gv(0)
    cmd = wire.build_command(42, ops, global_size=4, local_size=3)
    # u16 len, u16 counter, u8 type, u16 local<<10|global (platform-notes section 7)
    assert cmd[:7] == struct.pack("<HHBH", len(ops) + 5, 42, 0x00, (3 << 10) | 4)
    assert cmd[7:] == ops
    assert wire.build_command(1, ops, reply=False)[4] == 0x80
    assert wire.next_counter(65535) == 1 and wire.next_counter(42) == 43


def test_parse_reply_each_documented_error():
    ok = struct.pack("<HHB", 7, 42, 0x02) + b"\x01\x02\x03\x04"
    assert wire.parse_reply(ok, 42, 4) == b"\x01\x02\x03\x04"
    assert wire.parse_reply(ok + b"\x00" * 100, 42, 4) == b"\x01\x02\x03\x04"   # USB padding
    with pytest.raises(wire.WrongCounter):
        wire.parse_reply(ok, 43, 4)
    with pytest.raises(wire.WrongLength):
        wire.parse_reply(ok, 42, 8)
    with pytest.raises(wire.ErrorStatus):
        wire.parse_reply(struct.pack("<HHB", 7, 42, 0x04) + bytes(4), 42, 4)
    with pytest.raises(wire.Truncated):
        wire.parse_reply(ok[:-1], 42, 4)
    with pytest.raises(wire.Garbage):
        wire.parse_reply(b"\xff\xff\x00\x00\x02", 42, 4)
    with pytest.raises(wire.Garbage):
        wire.parse_reply(struct.pack("<HHB", 3, 42, 0x77), 42, 0)


@settings(max_examples=1500, deadline=None)
@given(st.binary(max_size=1100), st.integers(0, 65535), st.integers(0, 1019))
def test_fuzz_parse_reply_raises_only_documented_errors(data, counter, gsize):
    try:
        body = wire.parse_reply(data, counter, gsize)
    except wire.ReplyError:
        return
    assert len(body) == gsize
    assert data[2] | data[3] << 8 == counter


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from([0x00, 0x02, 0x04]), min_size=0, max_size=4), st.binary(max_size=60))
def test_fuzz_stream_framing(statuses, junk):
    """Arbitrary bytes through the stream transport's framer: only ReplyError, TimeoutError."""
    import socket
    from waldo.capture.ev3.transport import StreamTransport
    a, b = socket.socketpair()
    try:
        t = StreamTransport(a, "pair")
        b.sendall(junk)
        b.shutdown(socket.SHUT_WR)
        for _ in range(3):
            try:
                wire.parse_reply(t.recv_frame(0.01), None, None)
            except (wire.ReplyError, TimeoutError):
                pass
            except ConnectionError:
                break
    finally:
        a.close()
        b.close()


@settings(max_examples=800, deadline=None)
@given(st.binary(max_size=80), st.integers(0, 64), st.integers(0, 16))
def test_fuzz_simulator_vm_fails_only_with_vmerror(ops, gsize, lsize):
    brick = SimBrick()
    try:
        Machine(brick, ops, gsize, lsize).run()
    except VMError:
        pass
    reply, _ = brick.handle(wire.build_command(42, ops or b"\x01", gsize, lsize))
    assert reply[4] in (0x02, 0x04) and len(reply) == 5 + gsize


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=40), st.integers(0, 65535), st.integers(0, 60), st.lists(st.integers(1, 8), max_size=6))
def test_fuzz_stream_half_frames(body, counter, cut, chunks):
    """A real reply cut anywhere (half a length field, half a body) and sent in pieces: the framer gives
    the whole reply or only Truncated / TimeoutError / a lost connection, never a wrong frame."""
    import socket
    from waldo.capture.ev3.transport import StreamTransport
    reply = wire.build_reply(counter, body)
    part = reply[:max(0, len(reply) - cut)]
    a, b = socket.socketpair()
    try:
        t = StreamTransport(a, "pair")
        pos = 0
        for n in chunks + [len(part)]:
            b.sendall(part[pos:pos + n])
            pos += n
        b.shutdown(socket.SHUT_WR)
        try:
            frame = t.recv_frame(0.05)
        except (wire.Truncated, TimeoutError, ConnectionError):
            assert len(part) < len(reply)
            return
        assert frame == reply and wire.parse_reply(frame, counter, len(body)) == body
    finally:
        a.close()
        b.close()


@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(st.binary(min_size=4, max_size=4),
                          st.sampled_from([struct.pack("<f", x) for x in (float("inf"), -float("inf"), float("nan"),
                                                                            3.4e38, -3.4e38, 2.2e9, 1e-38)])),
                min_size=4, max_size=4),
       st.lists(st.sampled_from([7, 8, 30, 33, 16, 126, 127, 125, 0, 255]), min_size=4, max_size=4))
def test_fuzz_read_plan_values_are_bounded(raws, found):
    """Whatever numbers a well-framed reply carries (huge finite, inf, NaN), a reading is None or a
    finite number within the ±2^31 a 32-bit tacho count allows, and None where the device changed."""
    from waldo.capture.ev3.client import Client, PortInfo
    inv = [PortInfo("A", 7, 0), PortInfo("1", 32, 0), PortInfo("2", 30, 0), PortInfo("4", 16, 0)]
    plan = Client(None).plan(inv)
    assert plan.global_size == 4 * 4 + 2 * 4
    body = b"".join(raws) + bytes(x for t in found for x in (t, 0))
    values, types = plan.decode_checked(body)
    for (port, v), info, t in zip(values.items(), inv, found):
        assert types[port] == t
        assert v is None or (math.isfinite(v) and abs(v) <= 2 ** 31)
        if t != info.type_id:
            assert v is None


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.binary(max_size=120),
                 st.tuples(st.sampled_from(["0016535f1234", "0016535F12", "0016535f1234567", "zz16535f1234"]),
                           st.sampled_from(["5555", "0", "65536", "99999999999", "1" * 5000, "-1"]),
                           st.sampled_from(["EV3", "\ud800", "a" * 100, ""]),
                           st.integers(0, 80)).map(
                     lambda t: ("Serial-Number: %s\r\nPort: %s\r\nName: %s\r\nProtocol: EV3\r\n" % t[:3])
                     .encode("utf-8", "surrogatepass")[:None if t[3] == 0 else -t[3]])))
def test_fuzz_beacon_parse(data):
    """Beacons with huge ports, half datagrams and lone surrogates: None or a usable beacon, never a crash."""
    from waldo.capture.ev3.wifi import parse_beacon
    b = parse_beacon(data, "127.0.0.1")
    if b is not None:
        assert 1 <= b.port <= 65535 and len(b.serial) == 12 and int(b.serial, 16) >= 0
        b.name.encode("utf-8")
