"""`waldo blender ...` and `waldo blender-addon` in-process, and the extension in bpy."""
import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

bpy = pytest.importorskip("bpy")

from waldo.assist.cli import main  # noqa: E402
from waldo.blender import keyframes as kf  # noqa: E402
from waldo.blender.armature_io import build_armature  # noqa: E402
from waldo.mapping.armature import load_armature  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DRONE_REF = ROOT / "tests" / "data" / "Drone.reference.json"   # the original plug-in's own export of Drone.blend, kept in the repository
LAMP_MAP = {"format": "waldo-rigmap", "version": 1, "armature": "Lamp",
            "elements": [{"id": "large1", "type": "large"}, {"id": "large2", "type": "large"},
                         {"id": "hip.x", "type": "hip"}],
            "total_cost": 1.0,
            "configurations": [{"name": "Lamp", "phrase": "lamp", "bones": ["Base", "LowerArm"],
                                "rotation_orders": {"Base": "z", "LowerArm": "x"},
                                "bindings": [
                                    {"element": "large1", "bone": "Base", "channel": "rot", "axis": "z",
                                     "slot": 0, "sign": 1, "scale": 1.0},
                                    {"element": "large2", "bone": "LowerArm", "channel": "rot", "axis": "x",
                                     "slot": 0, "sign": -1, "scale": 0.5},
                                    {"element": "hip.x", "bone": "Base", "channel": "loc", "axis": "x",
                                     "slot": None, "sign": 1, "scale": 1.0}]}]}


def _save_blend(path, *docs):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    for d in docs:
        build_armature(d, d["name"])
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def test_export_armature_from_a_blend(tmp_path, capsys):
    ref = json.loads(DRONE_REF.read_text())
    blend = tmp_path / "drone.blend"
    _save_blend(blend, dict(ref, name="Drone"))
    out = tmp_path / "drone.json"
    out.write_text("my own notes")
    assert main(["blender", "export-armature", str(blend), "-o", str(out)]) == 0
    assert (tmp_path / "drone.json.bak").read_text() == "my own notes"     # backup kept
    arm = load_armature(out)
    for b in ref["bones"]:
        got = arm[b["name"]]
        assert np.allclose(got.head, b["head"], atol=1e-5) and np.allclose(got.tail, b["tail"], atol=1e-5)
        assert (list(got.rot), list(got.loc)) == (b["extracted_dofs"]["rot"], b["extracted_dofs"]["loc"])
    assert "drone.json" in capsys.readouterr().out


def test_export_armature_errors_are_one_line(tmp_path, capsys):
    assert main(["blender", "export-armature", str(tmp_path / "none.blend"), "-o", str(tmp_path / "a.json")]) == 2
    assert "no such .blend file" in capsys.readouterr().err
    lamp = json.loads((ROOT / "examples/lamp.json").read_text())
    blend = tmp_path / "two.blend"
    _save_blend(blend, lamp, dict(lamp, name="Lamp2"))
    assert main(["blender", "export-armature", str(blend), "-o", str(tmp_path / "a.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("waldo: ") and "--object" in err and "Traceback" not in err
    assert main(["blender", "export-armature", str(blend), "--object", "Lamp2", "-o", str(tmp_path / "a.json")]) == 0


def _take_lines():
    """A take written by hand from the documented format (not by capture/take.py)."""
    head = {"format": "waldo-take", "version": 1, "created": "2026-12-13T10:00:00Z", "rate_hz": 10.0,
            "elements": [{"id": "large1", "type": "large", "unit": "deg", "port": "A"},
                         {"id": "large2", "type": "large", "unit": "deg", "port": "B"},
                         {"id": "hip.x", "type": "hip", "unit": "m", "port": None}]}
    lines = [json.dumps(head)]
    samples = []
    for i in range(11):            # 0 .. 1 s at 10 Hz → frames 1, 3.4→3, ... at 24 fps
        v = {"large1": 9.0 * i, "large2": -6.0 * i, "hip.x": 0.02 * i}
        samples.append((i / 10, v))
        lines.append(json.dumps({"t": i / 10, "seq": i, "values": v}))
        if i == 4:
            lines.append("{not json")
            lines.append(json.dumps({"t": 0.45, "seq": 99, "event": "touch", "element": "touch1",
                                     "state": "pressed"}))
    return "\n".join(lines) + '\n{"t": 1.1, "seq": 11, "val', samples


def test_apply_bakes_a_take_into_keyframes(tmp_path, capsys):
    lamp = json.loads((ROOT / "examples/lamp.json").read_text())
    blend = tmp_path / "lamp.blend"
    _save_blend(blend, lamp)
    rigmap = tmp_path / "lamp.rigmap.json"
    rigmap.write_text(json.dumps(LAMP_MAP))
    text, samples = _take_lines()
    take = tmp_path / "take.jsonl"
    take.write_text(text)
    out = tmp_path / "baked.blend"
    out.write_bytes(b"previous")
    rc = main(["blender", "apply", str(rigmap), str(take), str(blend), "-o", str(out), "--fps", "24"])
    assert rc == 0, capsys.readouterr().err
    msg = capsys.readouterr().out
    assert "11 frames keyed" in msg and "1 malformed" in msg
    assert (tmp_path / "baked.blend.bak").read_bytes() == b"previous"
    bpy.ops.wm.open_mainfile(filepath=str(out))
    obj = bpy.data.objects["Lamp"]
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (1, 1 + round(samples[-1][0] * 24))   # the take's range
    curves = {(fc.data_path, fc.array_index): fc for fc in kf.fcurves(obj)}
    # only what LAMP_MAP binds is keyed (issue 12 item 7): Base z and x, LowerArm x; no locked channel
    assert set(curves) == {('pose.bones["Base"].rotation_euler', 2), ('pose.bones["Base"].location', 0),
                           ('pose.bones["LowerArm"].rotation_euler', 0)}
    for t, v in samples:
        f = 1 + round(t * 24)
        at = lambda path, i: curves[(path, i)].evaluate(f) if (path, i) in curves else 0.0  # noqa: E731
        eul = [at('pose.bones["Base"].rotation_euler', i) for i in range(3)]
        want = Rotation.from_euler("Z", v["large1"], degrees=True)
        assert (Rotation.from_euler("xyz", eul).inv() * want).magnitude() < 1e-5
        lx = [at('pose.bones["LowerArm"].rotation_euler', i) for i in range(3)]
        assert lx[0] == pytest.approx(math.radians(-0.5 * v["large2"]), abs=1e-5) and abs(lx[1]) < 1e-6
        assert curves[('pose.bones["Base"].location', 0)].evaluate(f) == pytest.approx(v["hip.x"], abs=1e-6)


def test_apply_refuses_bad_inputs(tmp_path, capsys):
    rigmap = tmp_path / "r.json"
    rigmap.write_text('{"format": "waldo-rigmap", "version": 7}')
    take = tmp_path / "t.jsonl"
    take.write_text(_take_lines()[0])
    assert main(["blender", "apply", str(rigmap), str(take), "x.blend", "-o", str(tmp_path / "o.blend")]) == 2
    assert "version 7" in capsys.readouterr().err
    rigmap.write_text(json.dumps(LAMP_MAP))
    take.write_text("hello\n")
    assert main(["blender", "apply", str(rigmap), str(take), "x.blend", "-o", str(tmp_path / "o.blend")]) == 2
    assert "waldo: " in capsys.readouterr().err


@pytest.fixture()
def extension(tmp_path):
    zpath = tmp_path / "waldo.zip"
    assert main(["blender-addon", "-o", str(zpath)]) == 0
    names = zipfile.ZipFile(zpath).namelist()
    assert "blender_manifest.toml" in names and "lib/waldo/blender/posing.py" in names
    assert not any(n.startswith("lib/waldo/blender/addon") for n in names)
    # one namespace on Blender's sys.path: nothing that could shadow another add-on's `mapping` or `blender`
    assert {n.split("/")[1] for n in names if n.startswith("lib/")} == {"waldo"}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    prefs = bpy.context.preferences
    prefs.use_preferences_save = False
    repo = prefs.extensions.repos.new(name="waldo_test", module="waldo_test",
                                      custom_directory=str(tmp_path / "repo"), source="USER")
    res = bpy.ops.extensions.package_install_files(filepath=str(zpath), repo="waldo_test", enable_on_install=True)
    yield res
    bpy.ops.preferences.addon_disable(module="bl_ext.waldo_test.waldo")
    prefs.extensions.repos.remove(repo)


def load_lamp(tmp_path, rigmap_doc=None):
    """The lamp armature, active, with ``rigmap_doc`` (default :data:`LAMP_MAP`) loaded through the
    extension's own operator: the set-up of every panel test."""
    obj = build_armature(json.loads((ROOT / "examples/lamp.json").read_text()), "Lamp")
    bpy.context.view_layer.objects.active = obj
    rigmap = tmp_path / "lamp.json"
    rigmap.write_text(json.dumps(LAMP_MAP if rigmap_doc is None else rigmap_doc))
    assert bpy.ops.waldo.load_rigmap(filepath=str(rigmap)) == {"FINISHED"}
    return obj


def free_port():
    """A loopback TCP port nothing listens on now."""
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_extension_installs_enables_and_registers(extension, tmp_path):
    assert extension == {"FINISHED"}
    assert "bl_ext.waldo_test.waldo" in bpy.context.preferences.addons
    assert hasattr(bpy.types, "VIEW3D_PT_waldo")
    assert bpy.types.VIEW3D_PT_waldo.bl_region_type == "UI"
    for op in ("load_rigmap", "set_configuration", "register_rest", "keyframe", "delete_keys", "step_frame",
               "copy_pose", "paste_pose", "record", "live_link"):
        assert hasattr(bpy.ops.waldo, op), op
    prefs = bpy.context.preferences.addons["bl_ext.waldo_test.waldo"].preferences
    assert prefs.port == 11000 and prefs.host == "127.0.0.1"
    # the operators work on a real armature
    obj = load_lamp(tmp_path)
    assert bpy.ops.waldo.set_configuration(name="Lamp") == {"FINISHED"}
    obj.pose.bones["Base"].rotation_euler.z = 0.5
    assert bpy.ops.waldo.keyframe(what="rotation") == {"FINISHED"}
    paths = {fc.data_path for fc in kf.fcurves(obj)}
    assert paths == {'pose.bones["Base"].rotation_euler', 'pose.bones["LowerArm"].rotation_euler'}
    assert bpy.ops.waldo.step_frame(n=10) == {"FINISHED"} and bpy.context.scene.frame_current == 11


@pytest.mark.xdist_group("waldo-livelink-port")
def test_extension_live_link_operator_serves_a_real_client(extension):
    import sys
    import time
    from waldo.blender.livelink.client import LiveLinkClient
    mod = sys.modules["bl_ext.waldo_test.waldo"]
    obj = build_armature(json.loads((ROOT / "examples/lamp.json").read_text()), "Lamp")
    bpy.context.view_layer.objects.active = obj
    prefs = bpy.context.preferences.addons["bl_ext.waldo_test.waldo"].preferences
    with pytest.raises(RuntimeError, match="token"):            # no token yet: refused
        bpy.ops.waldo.live_link()
    port = free_port()
    prefs.token, prefs.port = "tok", port
    with pytest.raises(RuntimeError, match="at least 16 characters"):    # too short to resist guessing
        bpy.ops.waldo.live_link()
    prefs.token = "tok-of-16-characters"
    assert bpy.ops.waldo.live_link() == {"FINISHED"}
    server = mod.STATE["server"]
    try:
        assert server.address == ("127.0.0.1", port)
        c = LiveLinkClient("tok-of-16-characters", port=port)
        c.connect()
        seq = c.send_pose({"LowerArm": {"rot": [math.cos(0.25), math.sin(0.25), 0.0, 0.0]}}, ack=True)
        end = time.monotonic() + 5
        while server.stats["applied"] < 1 and time.monotonic() < end:
            server.tick()           # what bpy.app.timers does in the UI
            time.sleep(0.001)
        assert c.wait_ack(seq)[1]["type"] == "ack"
        assert obj.pose.bones["LowerArm"].rotation_euler.x == pytest.approx(0.5, abs=1e-6)
        c.close()
    finally:
        assert bpy.ops.waldo.live_link() == {"FINISHED"}        # stops it
    assert mod.STATE["server"] is None and not server.running


class _Layout:
    """Stands in for bpy.types.UILayout, checking icon names against Blender's own list."""
    ICONS = set(bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items.keys())

    def __init__(self, log):
        self.log = log

    def _icon(self, kw):
        assert kw.get("icon", "NONE") in self.ICONS, kw["icon"]

    def operator(self, idname, **kw):
        self._icon(kw)
        family, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, family), name), idname
        self.log.append(("op", idname, kw.get("text")))
        return type("Props", (), {})()

    def label(self, **kw):
        self._icon(kw)
        self.log.append(("label", kw.get("text")))

    def prop(self, *a, **kw):
        self.log.append(("prop", a[1]))

    def box(self):
        return self

    row = column = lambda self, **kw: self


def test_panel_draws_state_and_live_link_status(extension, tmp_path):
    import sys
    mod = sys.modules["bl_ext.waldo_test.waldo"]
    load_lamp(tmp_path)
    log = []
    panel = type("P", (), {"layout": _Layout(log)})()
    bpy.types.VIEW3D_PT_waldo.draw(panel, bpy.context)
    labels = [e[1] for e in log if e[0] == "label"]
    assert "large2 → LowerArm rot x (−)" in labels
    assert ("op", "waldo.live_link", "Start Live Link") in log
    prefs = bpy.context.preferences.addons["bl_ext.waldo_test.waldo"].preferences
    prefs.port = free_port()
    prefs.token = "tok-of-16-characters"
    bpy.ops.waldo.live_link()
    try:
        log.clear()
        bpy.types.VIEW3D_PT_waldo.draw(panel, bpy.context)
        assert any(e[0] == "label" and e[1].startswith(f"Listening on 127.0.0.1:{prefs.port}") for e in log)
    finally:
        bpy.ops.waldo.live_link()
    assert mod.STATE["server"] is None


def test_record_button_keys_each_scene_frame_from_its_timer(extension):
    """The Record operator's timer function (what bpy.app.timers calls in the UI) keys one frame per tick."""
    import sys
    mod = sys.modules["bl_ext.waldo_test.waldo"]
    tick = mod.operators._record_tick
    obj = build_armature(json.loads((ROOT / "examples/lamp.json").read_text()), "Lamp")
    bpy.context.view_layer.objects.active = obj
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 24, 1.0
    scene.frame_set(1)
    assert bpy.ops.waldo.record() == {"FINISHED"}
    rec = mod.STATE["recorder"]
    try:
        assert rec.on and bpy.app.timers.is_registered(tick)
        t = [0.0]
        rec.clock, rec._t0 = (lambda: t[0]), 0.0
        base = obj.pose.bones["Base"]
        angles = {}
        for i in range(6):                       # six scene frames, two ticks each
            t[0] = i / 24.0
            base.rotation_euler.z = 0.1 * (i + 1)
            angles[1 + i] = 0.1 * (i + 1)
            assert tick() == pytest.approx(0.5 / 24.0)
            assert tick() == pytest.approx(0.5 / 24.0)   # same frame: nothing new
        assert bpy.ops.waldo.record() == {"FINISHED"}                # stops
        assert not rec.on and tick() is None             # the timer ends itself
    finally:
        if bpy.app.timers.is_registered(tick):
            bpy.app.timers.unregister(tick)
        mod.STATE["recorder"] = None
    fc = next(c for c in kf.fcurves(obj) if c.data_path == 'pose.bones["Base"].rotation_euler' and c.array_index == 2)
    assert sorted(round(k.co.x) for k in fc.keyframe_points) == list(angles)
    for frame, z in angles.items():
        assert fc.evaluate(frame) == pytest.approx(z, abs=1e-6)


_SELF_CONTAINED = r'''
import json, sys, pathlib
sys.meta_path = [f for f in sys.meta_path if "editable" not in getattr(f, "__module__", "")
                 and "editable" not in type(f).__module__]
sys.path = [p for p in sys.path if pathlib.Path(p or ".").resolve() != pathlib.Path(ROOT).resolve()]
import bpy
zpath, repo_dir, rigmap, lamp = sys.argv[1:5]
bpy.ops.wm.read_factory_settings(use_empty=True)
prefs = bpy.context.preferences
prefs.use_preferences_save = False
prefs.extensions.repos.new(name="waldo_iso", module="waldo_iso", custom_directory=repo_dir, source="USER")
assert bpy.ops.extensions.package_install_files(filepath=zpath, repo="waldo_iso", enable_on_install=True) == {"FINISHED"}
assert "bl_ext.waldo_iso.waldo" in prefs.addons, "not enabled"
from waldo.blender.armature_io import build_armature
obj = build_armature(json.loads(pathlib.Path(lamp).read_text()), "Lamp")
bpy.context.view_layer.objects.active = obj
assert bpy.ops.waldo.load_rigmap(filepath=rigmap) == {"FINISHED"}
assert bpy.ops.waldo.keyframe(what="rotation") == {"FINISHED"}
mods = {m: sys.modules[m].__file__ for m in sys.modules if m.split(".")[0] in ("mapping", "blender")}
outside = {m: f for m, f in mods.items() if not f.startswith(repo_dir)}
assert not outside, outside
print("OK", len(mods))
'''


def test_extension_zip_is_self_contained(tmp_path):
    """Installed where no Waldo checkout is importable, the extension loads a rig map and keys from its own lib/."""
    import subprocess
    import sys
    zpath = tmp_path / "waldo.zip"
    assert main(["blender-addon", "-o", str(zpath)]) == 0
    rigmap = tmp_path / "lamp.json"
    rigmap.write_text(json.dumps(LAMP_MAP))
    (tmp_path / "repo").mkdir()
    code = _SELF_CONTAINED.replace("ROOT", repr(str(ROOT)))
    r = subprocess.run([sys.executable, "-c", code, str(zpath), str(tmp_path / "repo"), str(rigmap),
                        str(ROOT / "examples/lamp.json")], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120, env={k: v for k, v in __import__("os").environ.items() if k != "PYTHONPATH"})
    assert r.returncode == 0 and "OK" in r.stdout, r.stdout[-2000:] + r.stderr[-3000:]
