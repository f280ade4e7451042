"""The extension's "prop follows timeline" settings: drawn in the panel, obeyed by the live link's follower."""
import sys
import time

import pytest

bpy = pytest.importorskip("bpy")

from test_blender_cli import _Layout, extension, free_port, load_lamp  # noqa: E402,F401 - the installed extension fixture
from test_follow_blender import RIGMAP  # noqa: E402

from waldo.blender.livelink.client import LiveLinkClient  # noqa: E402
from waldo.blender.livelink.pushes import validate_push  # noqa: E402

TOKEN = "tok-of-16-characters"


def _pushes(server, client, seconds=0.3):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        server.tick()
        time.sleep(0.005)
    out = list(client.pushes)
    client.pushes.clear()
    return out


@pytest.mark.xdist_group("waldo-livelink-port")
def test_panel_settings_drive_the_follow_messages(extension, tmp_path):
    mod = sys.modules["bl_ext.waldo_test.waldo"]
    load_lamp(tmp_path, RIGMAP)
    log = []
    panel = type("P", (), {"layout": _Layout(log)})()
    bpy.types.VIEW3D_PT_waldo.draw(panel, bpy.context)
    props = [e[1] for e in log if e[0] == "prop"]
    assert {"follow", "speed", "hold", "hold_at_limits"} <= set(props)
    labels = [e[1] for e in log if e[0] == "label"]
    assert any("Set by hand" in x for x in labels) and "  Head (gyro1)" in labels
    prefs = bpy.context.preferences.addons["bl_ext.waldo_test.waldo"].preferences
    prefs.port = free_port()
    prefs.token = TOKEN
    settings = bpy.context.window_manager.waldo_follow
    settings.speed = 120.0
    assert bpy.ops.waldo.live_link() == {"FINISHED"}
    server, follower = mod.STATE["server"], mod.STATE["follower"]
    try:
        assert follower is not None and follower.speed_deg_s == 120.0
        c = LiveLinkClient(TOKEN, port=prefs.port)
        c.connect()
        _pushes(server, c, 0.1)
        settings.follow = False                                  # off: a frame change sends nothing
        bpy.context.scene.frame_set(5)
        assert _pushes(server, c) == []
        settings.follow, settings.hold = True, True
        bpy.context.scene.frame_set(6)
        got = [validate_push(m) for m in _pushes(server, c)]
        follows = [m for m in got if m["type"] == "follow"]
        assert len(follows) == 1 and follows[0]["frame"] == 6 and follows[0]["reason"] == "frame"
        assert follows[0]["speed_deg_s"] == 120.0 and follows[0]["hold"] is True
        assert sorted(follows[0]["bones"]) == ["Base", "Head", "LowerArm", "UpperArm"]
        assert bpy.ops.waldo.set_configuration(name="All") == {"FINISHED"}
        assert [m["reason"] for m in _pushes(server, c) if m["type"] == "follow"] == ["configuration"]
        c.close()
    finally:
        assert bpy.ops.waldo.live_link() == {"FINISHED"}         # stops it, and the follower's handlers go
    assert mod.STATE["follower"] is None
    assert follower.on_frame_change not in bpy.app.handlers.frame_change_post
