"""`waldo blender apply --keys-at touch1`: pose-to-pose keys where the touch
sensor was pressed (the paper's touch → insert keyframe, §3.2, on a take)."""
import json
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

from waldo.assist.cli import main  # noqa: E402
from waldo.blender import keyframes as kf  # noqa: E402
from waldo.blender.armature_io import build_armature  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RIGMAP = {"format": "waldo-rigmap", "version": 1, "armature": "Lamp", "elements": [], "total_cost": 0.0,
          "configurations": [{"name": "Lamp", "phrase": "lamp", "bones": ["LowerArm"],
                              "rotation_orders": {"LowerArm": "x"},
                              "bindings": [{"element": "large1", "bone": "LowerArm", "channel": "rot", "axis": "x",
                                            "slot": 0, "sign": 1, "scale": 1.0}]}]}


def test_keys_only_at_touch_presses(tmp_path, capsys):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    build_armature(json.loads((ROOT / "examples/lamp.json").read_text()), "Lamp")
    blend = tmp_path / "lamp.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    head = {"format": "waldo-take", "version": 1, "created": "2026-12-13T10:00:00Z", "rate_hz": 10.0,
            "elements": [{"id": "large1", "type": "large", "unit": "deg", "port": "A"},
                         {"id": "touch1", "type": "touch", "unit": "state", "port": "1"}]}
    lines = [json.dumps(head)]
    presses = {5: 30.0, 12: -20.0}          # sample seq -> angle held at that press
    for i in range(20):                     # 0 .. 1.9 s at 10 Hz
        angle = presses.get(i, 3.0 * i)
        lines.append(json.dumps({"t": i / 10, "seq": i, "values": {"large1": angle, "touch1": int(i in presses)}}))
        if i in presses:
            lines.append(json.dumps({"t": i / 10, "seq": i, "event": "touch", "element": "touch1",
                                     "state": "pressed"}))
            lines.append(json.dumps({"t": i / 10 + 0.05, "seq": i, "event": "touch", "element": "touch1",
                                     "state": "released"}))
    take = tmp_path / "take.jsonl"
    take.write_text("\n".join(lines) + "\n")
    out = tmp_path / "posed.blend"
    rc = main(["blender", "apply", json_file(tmp_path, RIGMAP), str(take), str(blend), "-o", str(out),
               "--fps", "10", "--keys-at", "touch1"])
    assert rc == 0, capsys.readouterr().err
    assert "2 frames keyed" in capsys.readouterr().out
    bpy.ops.wm.open_mainfile(filepath=str(out))
    obj = bpy.data.objects["Lamp"]
    fc = {(c.data_path, c.array_index): c for c in kf.fcurves(obj)}[('pose.bones["LowerArm"].rotation_euler', 0)]
    frames = [round(k.co[0]) for k in fc.keyframe_points]
    assert frames == [1 + 5, 1 + 12]                                   # start frame 1 + t * fps
    for seq, angle in presses.items():
        assert fc.evaluate(1 + seq) == pytest.approx(angle * 3.141592653589793 / 180, abs=1e-5)
    # a take without presses of that element is a clear error
    assert main(["blender", "apply", json_file(tmp_path, RIGMAP), str(take), str(blend), "-o", str(out),
                 "--keys-at", "touch2"]) == 2
    assert capsys.readouterr().err.startswith("waldo: ")


def json_file(tmp_path, doc):
    p = tmp_path / "rigmap.json"
    p.write_text(json.dumps(doc))
    return str(p)
