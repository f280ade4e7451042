"""Blender's "Open Assistant": the extension starts `waldo assist` for its rig map and the assistant links
back to Blender's live link by itself (a real `waldo` process, the real live-link server in bpy)."""
import sys
import time
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

from test_blender_cli import _Layout, extension, free_port, load_lamp  # noqa: E402,F401 - the installed extension fixture




@pytest.mark.xdist_group("waldo-livelink-port")
def test_open_assistant_starts_waldo_assist_linked_to_this_blender(extension, tmp_path, monkeypatch):
    monkeypatch.setenv("BROWSER", "true")                      # the child opens 'true', not a browser
    mod = sys.modules["bl_ext.waldo_test.waldo"]
    load_lamp(tmp_path)
    prefs = bpy.context.preferences.addons["bl_ext.waldo_test.waldo"].preferences
    prefs.port = free_port()
    prefs.waldo_path = str(Path(sys.executable).parent / "waldo")
    assert prefs.token == ""                                   # no token typed, no environment variable
    assert bpy.ops.waldo.open_assistant() == {"FINISHED"}
    server, proc = mod.STATE["server"], mod.STATE["assistant"]
    try:
        assert server is not None and proc.poll() is None
        end = time.monotonic() + 30
        while server.clients < 1 and time.monotonic() < end and proc.poll() is None:
            server.tick()
            time.sleep(0.01)
        assert server.clients >= 1, mod.STATE["assistant_log"]     # the assistant linked itself
        opened = lambda: any("waldo assist: open http://127.0.0.1:" in x for x in mod.STATE["assistant_log"])  # noqa
        while not opened() and time.monotonic() < end:
            server.tick()
            time.sleep(0.05)
        assert opened(), mod.STATE["assistant_log"]
        log = []
        panel = type("P", (), {"layout": _Layout(log)})()
        bpy.types.VIEW3D_PT_waldo.draw(panel, bpy.context)
        assert any("Close Assistant" in str(x) for x in log)
    finally:
        assert bpy.ops.waldo.open_assistant() == {"FINISHED"}     # closes it
        proc.wait(10)
        assert bpy.ops.waldo.live_link() == {"FINISHED"}
    assert proc.returncode is not None
