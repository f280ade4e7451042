"""Blender's follow/limits messages (docs/protocol.md): when they are sent and what they hold, read by a real client."""
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

bpy = pytest.importorskip("bpy")

from test_follow_blender import RIGMAP  # noqa: E402

from waldo.blender import keyframes as kf  # noqa: E402
from waldo.blender.armature_io import build_armature  # noqa: E402
from waldo.blender.livelink import follow  # noqa: E402
from waldo.blender.livelink.apply import BlenderApplier  # noqa: E402
from waldo.blender.livelink.client import LiveLinkClient  # noqa: E402
from waldo.blender.livelink.pushes import PushError, validate_push  # noqa: E402
from waldo.blender.livelink.server import LiveLinkServer  # noqa: E402
from waldo.blender.posing import Poser  # noqa: E402
from waldo.blender.rigmap import rigmap_from_dict  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TOKEN = "tok-messages-0123456"


@pytest.fixture
def link():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = build_armature(json.loads((ROOT / "examples/lamp.json").read_text()), "Lamp")
    server = LiveLinkServer(TOKEN, BlenderApplier(obj, Poser(obj, rigmap_from_dict(RIGMAP))), port=0)
    port = server.start()[1]
    f = follow.attach(server)
    c = LiveLinkClient(TOKEN, port=port)
    c.connect()
    yield obj, server, f, c
    c.close()
    follow.detach(server)
    server.stop()


def _pushes(server, client, seconds=0.25):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        server.tick()
        time.sleep(0.005)
    out = [validate_push(m) for m in client.pushes]
    client.pushes.clear()
    return out


def _call_handlers(lst):
    for fn in list(lst):                     # what Blender does at playback start / stop
        fn(bpy.context.scene, None)


def test_playback_sends_only_when_it_stops_and_the_pose_is_blenders(link):
    obj, server, f, c = link
    pb = obj.pose.bones["UpperArm"]
    pb.rotation_mode = "XYZ"
    _call_handlers(bpy.app.handlers.animation_playback_pre)
    for frame in (2, 3, 4):
        pb.rotation_euler = (math.radians(10 * frame), 0, 0)
        kf.insert_keyframe(obj, frame=frame, what="rotation", bones=["UpperArm"])
        bpy.context.scene.frame_set(frame)
    assert [m for m in _pushes(server, c) if m["type"] == "follow"] == []
    _call_handlers(bpy.app.handlers.animation_playback_post)
    (msg,) = [m for m in _pushes(server, c) if m["type"] == "follow"]
    assert msg["reason"] == "stop" and msg["frame"] == 4 and msg["configuration"] == "All"
    w, x, y, z = msg["bones"]["UpperArm"]["rot"]
    want = Rotation.from_euler("X", 40, degrees=True)
    assert np.degrees((Rotation.from_quat([x, y, z, w]).inv() * want).magnitude()) < 1e-4


def test_paste_and_configuration_commands_send_the_pose(link):
    obj, server, f, c = link
    assert c.command("copy_pose", wait=False)
    s = c.command("paste_pose", wait=False)
    _pushes(server, c, 0.1)
    assert c.wait_ack(s)[1]["type"] == "ack"
    c.command("configuration", wait=False, name="All")
    got = _pushes(server, c)
    assert f.sent["paste"] == 1 and [m["reason"] for m in got if m["type"] == "follow"] == ["configuration"]


def test_limits_carry_each_slot_in_degrees_and_can_be_switched_off(link):
    obj, server, f, c = link
    con = obj.pose.bones["Head"].constraints.new("LIMIT_ROTATION")    # Head's order is "yx"
    con.owner_space, con.use_limit_x, con.min_x, con.max_x = "LOCAL", True, math.radians(-15), math.radians(70)
    world = obj.pose.bones["Base"].constraints.new("LIMIT_ROTATION")  # not local: not felt in the prop
    world.use_limit_z, world.max_z = True, 0.5
    c.send_values({"large1": 0.0})
    (msg,) = [m for m in _pushes(server, c) if m["type"] == "limits"]
    assert msg["bones"] == {"Head": [[None, None], [pytest.approx(-15.0), pytest.approx(70.0)]]}
    c.send_values({"large1": 1.0})
    assert _pushes(server, c) == []                                  # unchanged: not sent again
    f.hold_at_limits = False
    c.send_values({"large1": 2.0})
    assert [m["bones"] for m in _pushes(server, c)] == [{}]


def test_the_app_refuses_other_versions_and_bad_values():
    good = {"type": "follow", "version": 1, "reason": "frame", "frame": 3, "configuration": "All",
            "speed_deg_s": 300.0, "hold": False, "bones": {"Head": {"rot": [1.0, 0.0, 0.0, 0.0]}}}
    assert validate_push(dict(good)) == good
    for bad, why in (({"version": 2}, "version 2"), ({"speed_deg_s": 0}, "speed"), ({"reason": "x"}, "reason"),
                     ({"bones": {"Head": {"rot": [2.0, 0, 0, 0]}}}, "unit quaternion"),
                     ({"bones": {"Head": {"rot": [float("nan"), 0, 0, 0]}}}, "unit quaternion")):
        with pytest.raises(PushError, match=why):
            validate_push(dict(good, **bad))
