"""The live link end to end: the real client, the real server, its tick() and bpy."""
import json
import logging
import math
import socket
import struct
import time

import pytest

bpy = pytest.importorskip("bpy")

from waldo.blender.armature_io import build_armature  # noqa: E402
from waldo.blender.livelink import protocol as P      # noqa: E402
from waldo.blender.livelink.apply import BlenderApplier  # noqa: E402
from waldo.blender.livelink.client import LiveLinkClient, LiveLinkError  # noqa: E402
from waldo.blender.livelink.server import LiveLinkServer  # noqa: E402
from waldo.blender.posing import Poser                 # noqa: E402
from waldo.blender.rigmap import rigmap_from_dict      # noqa: E402
from waldo.blender import keyframes as kf              # noqa: E402

TOKEN = "s3cret-token"
DOC = {"format": "waldo-armature", "version": 1, "name": "Rig", "bones": [
    {"name": "Base", "parent": None, "head": [0, 0, 0], "tail": [0, 0, 0.1], "rotation_mode": "XYZ"},
    {"name": "Arm", "parent": "Base", "head": [0, 0, 0.1], "tail": [0, 0, 0.4], "use_connect": True},
]}
RIGMAP = {"format": "waldo-rigmap", "version": 1, "armature": "Rig", "elements": [{"id": "large1", "type": "large"}],
          "configurations": [{"name": "Arm", "phrase": "arm", "bones": ["Arm"], "rotation_orders": {"Arm": "x"},
                              "bindings": [{"element": "large1", "bone": "Arm", "channel": "rot", "axis": "x",
                                            "slot": 0, "sign": 1, "scale": 1.0}]}]}


class Recording(BlenderApplier):
    """The real applier, noting the seq of each message it applied."""
    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.seqs = []

    def __call__(self, msg):
        out = super().__call__(msg)
        self.seqs.append(msg["seq"])
        return out


@pytest.fixture()
def link():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = build_armature(DOC, "Rig")
    applier = Recording(obj, Poser(obj, rigmap_from_dict(RIGMAP)))
    server = LiveLinkServer(TOKEN, applier, port=0, max_bytes=4096, max_pose_frames=5)
    host, port = server.start()
    assert host == "127.0.0.1"
    yield server, applier, obj, port
    server.stop()


def _wait(cond, timeout=5.0):
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError("timed out")
        time.sleep(0.002)


def _drain(server, n_applied, timeout=5.0):
    end = time.monotonic() + timeout
    while server.stats["applied"] < n_applied:
        server.tick()
        if time.monotonic() > end:
            raise AssertionError(f"applied {server.stats['applied']} of {n_applied}")
        time.sleep(0.001)


def _quat_x(deg):
    h = math.radians(deg) / 2
    return [math.cos(h), math.sin(h), 0.0, 0.0]


def test_frames_are_applied_in_order_on_tick(link):
    server, applier, obj, port = link
    c = LiveLinkClient(TOKEN, port=port)
    assert c.connect()["version"] == 1
    seqs = []
    for i in range(20):
        seqs.append(c.send_pose({"Base": {"rot": _quat_x(i), "loc": [0.01 * i, 0, 0]}}))
        _wait(lambda: server.pending() > 0 or server.stats["received"] == len(seqs))
        server.tick()                 # keep up: nothing dropped
    _drain(server, 20)
    assert applier.seqs == seqs and server.stats["dropped"] == 0
    base = obj.pose.bones["Base"]
    assert base.rotation_euler.x == pytest.approx(math.radians(19), abs=1e-6)   # XYZ-mode bone
    assert base.location.x == pytest.approx(0.19, abs=1e-7)
    # values through the rig map, then a command that keys the configuration's bones
    s = c.send_values({"large1": 30.0}, ack=True)
    _drain(server, 21)
    assert c.wait_ack(s)[1]["type"] == "ack"
    assert obj.pose.bones["Arm"].rotation_quaternion.to_matrix()[2][1] == pytest.approx(0.5, abs=1e-6)
    assert c.command("keyframe", wait=False) > 0
    _drain(server, 22)
    assert [fc.data_path for fc in kf.fcurves(obj)].count('pose.bones["Arm"].rotation_quaternion') == 4
    c.close()


def test_oldest_pose_frames_are_dropped_never_commands(link):
    server, applier, obj, port = link
    c = LiveLinkClient(TOKEN, port=port)
    c.connect()
    poses1 = [c.send_pose({"Base": {"rot": _quat_x(i)}}) for i in range(10)]
    cmd = c.command("step_frame", wait=False, n=3)
    poses2 = [c.send_pose({"Base": {"rot": _quat_x(i)}}) for i in range(10, 20)]
    _wait(lambda: server.stats["received"] == 21)
    _drain(server, 6)
    assert applier.seqs == [cmd] + poses2[-5:]
    assert server.stats["dropped"] == 15 and len(poses1) == 10
    assert bpy.context.scene.frame_current == 4
    c.close()


def _raw(port):
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    return s


def _hello(token=TOKEN, version=1):
    return P.encode({"type": "hello", "protocol": "waldo-live", "version": version, "token": token})


def _recv_msg(s):
    r = P.Reader()
    while True:
        data = s.recv(65536)
        if not data:
            return None
        out = r.feed(data)
        if out:
            return json.loads(out[0])


@pytest.mark.parametrize("case", ["wrong_token", "wrong_version", "no_hello"])
def test_bad_handshakes_are_refused_and_server_keeps_serving(link, case, caplog):
    server, applier, obj, port = link
    caplog.set_level(logging.WARNING, logger="waldo.livelink")
    s = _raw(port)
    first = {"wrong_token": _hello("guess"), "wrong_version": _hello(version=2),
             "no_hello": P.encode({"type": "pose", "seq": 1, "bones": {"Base": {"loc": [1, 1, 1]}}})}[case]
    s.sendall(first + P.encode({"type": "pose", "seq": 2, "bones": {"Base": {"loc": [1, 1, 1]}}}))
    reply = _recv_msg(s)
    assert reply["type"] == "error"
    reason = {"wrong_token": "wrong token", "wrong_version": "version 2", "no_hello": "hello"}[case]
    assert reason in reply["reason"]
    assert _recv_msg(s) is None            # closed by the server
    s.close()
    server.tick()
    assert server.stats["applied"] == 0 and tuple(obj.pose.bones["Base"].location) == (0, 0, 0)
    assert any(reason in r.getMessage() for r in caplog.records)
    # and a good client is still served
    c = LiveLinkClient(TOKEN, port=port)
    c.connect()
    c.send_pose({"Base": {"loc": [0.5, 0, 0]}})
    _drain(server, 1)
    assert obj.pose.bones["Base"].location.x == pytest.approx(0.5)
    c.close()


BAD = {
    "not_json": b"{nope",
    "not_object": b"[1, 2]",
    "nan": b'{"type": "pose", "seq": 5, "bones": {"Base": {"loc": [NaN, 0, 0]}}}',
    "bad_type": b'{"type": "exec", "seq": 5, "code": "import os"}',
    "unknown_command": b'{"type": "command", "seq": 5, "name": "quit", "args": {}}',
    "bad_arg": b'{"type": "command", "seq": 5, "name": "step_frame", "args": {"n": "ten"}}',
    "short_quat": b'{"type": "pose", "seq": 5, "bones": {"Base": {"rot": [1, 0, 0]}}}',
    "unknown_bone": b'{"type": "pose", "seq": 5, "bones": {"Tail": {"loc": [1, 0, 0]}}}',
    "bad_utf8": b'{"type": "pose", "seq": 5, "bones": {"\xff": {"loc": [1, 0, 0]}}}',
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_malformed_messages_are_refused_nothing_applied(link, case, caplog):
    server, applier, obj, port = link
    caplog.set_level(logging.WARNING, logger="waldo.livelink")
    c = LiveLinkClient(TOKEN, port=port)
    c.connect()
    c.sock.sendall(struct.pack(">I", len(BAD[case])) + BAD[case])
    good = c.send_pose({"Base": {"loc": [0.25, 0, 0]}}, ack=True)
    end = time.monotonic() + 5
    while good not in applier.seqs:
        server.tick()
        assert time.monotonic() < end
    assert applier.seqs == [good]                  # the bad one was never applied
    assert c.wait_ack(good)[1]["type"] == "ack"     # replies are ordered: the error came first
    assert server.stats["refused"] == 1 and len(c.errors) == 1 and c.errors[0]["reason"]
    assert caplog.records and c.errors[0]["reason"] in caplog.records[-1].getMessage()
    assert obj.pose.bones["Base"].location.x == pytest.approx(0.25)
    c.close()


def test_oversized_message_closes_that_connection_only(link, caplog):
    server, applier, obj, port = link
    caplog.set_level(logging.WARNING, logger="waldo.livelink")
    c = LiveLinkClient(TOKEN, port=port)
    c.connect()
    big = {"Base": {"loc": [0.1, 0, 0]}}
    big.update({f"b{i:05d}": {"loc": [0, 0, 0]} for i in range(200)})     # > 4096 bytes
    c.send_pose(big)
    _wait(lambda: server.stats["refused"] == 1)
    assert "exceeds the 4096-byte limit" in server.refusals[-1][2]
    with pytest.raises((LiveLinkError, OSError)):
        for _ in range(50):
            c.command("ping")
            time.sleep(0.01)
    server.tick()
    assert server.stats["applied"] == 0 and obj.pose.bones["Base"].location.x == 0
    c2 = LiveLinkClient(TOKEN, port=port)
    c2.connect()
    s = c2.send_pose({"Base": {"loc": [0.3, 0, 0]}})
    _drain(server, 1)
    assert applier.seqs == [s]
    c2.close()


def test_server_refuses_empty_token_and_binds_loopback_by_default():
    with pytest.raises(ValueError):
        LiveLinkServer("", lambda m: None)
    s = LiveLinkServer("t", lambda m: None, port=0)
    try:
        assert s.start()[0] == "127.0.0.1"
    finally:
        s.stop()


def test_client_and_protocol_do_not_import_bpy():
    import subprocess
    import sys
    code = ("import sys, blender.livelink.client, blender.livelink.protocol, blender.rigmap; "
            "sys.exit(int('bpy' in sys.modules or 'mathutils' in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code], cwd=str(__import__('pathlib').Path(__file__).parents[1]),
                          timeout=60).returncode == 0



def test_play_starts_and_stops_playback(link):
    """Blender's own screen state says whether the animation plays; the link keeps serving afterwards."""
    server, applier, obj, port = link
    win = bpy.context.window_manager.windows[0]
    c = LiveLinkClient(TOKEN, port=port)
    c.connect()
    for on in (True, True, False):                     # a second "on" must not toggle it off
        seq = c.command("play", wait=False, on=on)
        end = time.monotonic() + 5
        while seq not in applier.seqs and time.monotonic() < end:
            server.tick()
            time.sleep(0.001)
        assert c.wait_ack(seq)[1] == {"type": "ack", "seq": seq, "result": on}
        assert bool(win.screen.is_animation_playing) is on
    c.close()


# ------------------------------------------------------------ values that validate but corrupt (issue 10)

def _finite_keys(obj):
    return all(math.isfinite(v) for fc in kf.fcurves(obj) for kp in fc.keyframe_points for v in kp.co)


HUGE = {
    "rot_1e300": {"type": "pose", "bones": {"Arm": {"rot": [1e300, 0, 0, 0]}}},
    "rot_1e39": {"type": "pose", "bones": {"Arm": {"rot": [1e39, 0, 0, 0]}}},
    "rot_not_unit": {"type": "pose", "bones": {"Arm": {"rot": [2.0, 0, 0, 0]}}},
    "loc_1e39": {"type": "pose", "bones": {"Arm": {"loc": [1e39, 0, 0]}}},      # inf in Blender's float32
    "value_1e300": {"type": "values", "values": {"large1": 1e300}},
    "frame_1e300": {"type": "command", "name": "keyframe", "args": {"frame": 1e300}},
}


@pytest.mark.parametrize("case", sorted(HUGE))
def test_huge_finite_numbers_are_refused_and_no_key_is_non_finite(link, case):
    """rot [1e300, 0, 0, 0] passed, was acked and gave a NaN rotation that the next keyframe wrote
    into the action; every such number is now refused and the keys stay finite."""
    server, applier, obj, port = link
    c = LiveLinkClient(TOKEN, port=port)
    c.connect()
    c.send_pose({"Arm": {"rot": _quat_x(30)}})
    msg = dict(HUGE[case], seq=100, ack=True)
    c.sock.sendall(P.encode(msg))
    key = c.command("keyframe", wait=False, bones=["Arm"])
    end = time.monotonic() + 5
    while key not in applier.seqs and time.monotonic() < end:
        server.tick()
        time.sleep(0.001)
    assert c.wait_ack(100)[1]["type"] == "error"
    assert c.wait_ack(key)[1]["type"] == "ack"
    arm = obj.pose.bones["Arm"]
    assert list(arm.rotation_quaternion) == pytest.approx(_quat_x(30), abs=1e-6)
    assert tuple(arm.location) == (0, 0, 0)
    assert kf.fcurves(obj) and _finite_keys(obj)
    c.close()


def test_near_unit_quaternions_are_normalised(link):
    server, applier, obj, port = link
    c = LiveLinkClient(TOKEN, port=port)
    c.connect()
    q = [1.004 * x for x in _quat_x(40)]                      # within the 1 % tolerance
    s = c.send_pose({"Arm": {"rot": q}}, ack=True)
    _drain(server, 1)
    assert c.wait_ack(s)[1]["type"] == "ack"
    assert list(obj.pose.bones["Arm"].rotation_quaternion) == pytest.approx(_quat_x(40), abs=1e-6)
    c.close()


def test_a_rig_map_that_overflows_cannot_write_nan_into_the_pose(link):
    """The applier's last guard: a values frame whose result overflows (a rig map scale of 1e308 on an
    Euler bone: Blender clamps the inf to 3.4e38) is refused and the bone is left at its last pose."""
    server, applier, obj, port = link
    doc = json.loads(json.dumps(RIGMAP))
    doc["configurations"][0]["bindings"][0]["scale"] = 1e308
    obj.pose.bones["Arm"].rotation_mode = "XYZ"
    applier.poser = Poser(obj, rigmap_from_dict(doc))
    c = LiveLinkClient(TOKEN, port=port)
    c.connect()
    c.send_pose({"Arm": {"rot": _quat_x(20)}})
    bad = c.send_values({"large1": 30.0}, ack=True)
    _drain(server, 1)
    end = time.monotonic() + 5
    while bad not in c._acks and time.monotonic() < end:
        server.tick()
        time.sleep(0.001)
    reply = c.wait_ack(bad)[1]
    assert reply["type"] == "error" and "non-finite" in reply["reason"]
    arm = obj.pose.bones["Arm"]
    assert list(arm.rotation_euler) == pytest.approx([math.radians(20), 0, 0], abs=1e-6)
    kf.insert_keyframe(obj, frame=1, bones=["Arm"])
    assert _finite_keys(obj)
    c.close()


def test_the_keyer_refuses_to_key_a_non_finite_value():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = build_armature(DOC, "Rig")
    obj.pose.bones["Arm"].rotation_quaternion = (float("nan"), 0, 0, 0)
    with pytest.raises(ValueError, match="non-finite"):
        kf.insert_keyframe(obj, frame=1)
    assert kf.fcurves(obj) == []                              # nothing keyed, not even the finite bones
    obj.pose.bones["Arm"].rotation_quaternion = (1, 0, 0, 0)
    obj.pose.bones["Base"].location = (1e39, 0, 0)            # float32 overflow: clamped to 3.4e38
    with pytest.raises(ValueError, match="non-finite"):
        kf.insert_keyframe(obj, frame=1)
    obj.pose.bones["Base"].location = (0, 0, 0)
    obj.pose.bones["Arm"].rotation_quaternion = (1, 0, 0, 0)
    assert kf.insert_keyframe(obj, frame=1) > 0 and _finite_keys(obj)


def test_blender_start_refuses_a_short_token():
    from waldo.blender.livelink import apply as live
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = build_armature(DOC, "Rig")
    with pytest.raises(ValueError, match="at least 16 characters"):
        live.start(obj, "secret", port=0)
    server = live.start(obj, "a-long-enough-token", port=0)
    try:
        assert server.address[0] == "127.0.0.1"
    finally:
        live.stop(server)


MODE_BONES = {"Q": "QUATERNION", "E": "XYZ", "Z": "ZXY", "A": "AXIS_ANGLE"}


def test_pose_frames_reach_the_evaluated_pose_in_every_rotation_mode():
    """Pose frames (checked, then written with no read-back) reach Blender's own evaluation (the
    depsgraph's pose matrices) in every rotation mode, with the quaternion kept in its hemisphere and
    the Euler triple nearest the previous one (keys interpolate smoothly); other bones are untouched."""
    import numpy as np
    from scipy.spatial.transform import Rotation
    bpy.ops.wm.read_factory_settings(use_empty=True)
    doc = {"format": "waldo-armature", "version": 1, "name": "M", "bones": [
        {"name": n, "parent": None, "head": [0.2 * i, 0, 0], "tail": [0.2 * i, 0.1, 0.1], "roll": 0.3 * i,
         "rotation_mode": m} for i, (n, m) in enumerate(MODE_BONES.items())] + [
        {"name": "Still", "parent": None, "head": [1, 0, 0], "tail": [1, 0, 0.1], "rotation_mode": "XYZ"}]}
    obj = build_armature(doc, "M")
    obj.pose.bones["Still"].rotation_euler = (0.1, 0.2, 0.3)
    applier = BlenderApplier(obj)
    rng = np.random.default_rng(5)
    for deg in (170.0, 190.0):                    # about x, for the Euler continuity
        want = {n: Rotation.from_rotvec(rng.normal(size=3)) for n in MODE_BONES}
        want["E"] = Rotation.from_euler("x", deg, degrees=True)
        bones = {n: {"rot": [float(x) for x in r.as_quat(scalar_first=True)]} for n, r in want.items()}
        bones["Q"]["rot"] = [-x for x in bones["Q"]["rot"]]    # the same rotation from the other hemisphere
        bones["A"]["loc"] = [0.1, -0.2, 0.3]
        q_before = obj.pose.bones["Q"].rotation_quaternion.copy()
        applier(P.validate(dict(type="pose", seq=1, bones=bones)))
        bpy.context.view_layer.update()
        for n, r in want.items():
            pb = obj.pose.bones[n]
            basis = Rotation.from_matrix(np.array((pb.bone.matrix_local.inverted() @ pb.matrix).to_3x3()))
            assert (basis.inv() * r).magnitude() < 1e-5, n
        assert obj.pose.bones["Q"].rotation_quaternion.dot(q_before) >= 0          # same hemisphere
        assert list(obj.pose.bones["A"].location) == pytest.approx([0.1, -0.2, 0.3], abs=1e-6)
    assert obj.pose.bones["E"].rotation_euler.x == pytest.approx(math.radians(190), abs=1e-5)
    assert list(obj.pose.bones["Still"].rotation_euler) == pytest.approx([0.1, 0.2, 0.3], abs=1e-6)
