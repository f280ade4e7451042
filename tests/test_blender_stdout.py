"""`waldo blender ...` prints only Waldo's own lines on stdout (issue 12 item 6).

Blender's C code prints "Read blend: ..." when a file is opened and "Info: Saved ..."
when one is written, on file descriptor 1; run as a user does (a child process,
real descriptors), stdout must hold exactly the command's result lines.
"""
import json
import subprocess
import sys
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

from waldo.blender.armature_io import build_armature  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _waldo(*args):
    return subprocess.run([sys.executable, "-m", "waldo.assist.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=180)


def test_blender_commands_print_only_their_own_lines(tmp_path):
    lamp = json.loads((ROOT / "examples" / "lamp.json").read_text())
    blend = tmp_path / "lamp.blend"
    bpy.ops.wm.read_factory_settings(use_empty=True)
    build_armature(lamp, lamp["name"])
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))

    r = _waldo("blender", "export-armature", str(blend), "-o", str(tmp_path / "lamp.json"))
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == [f"{tmp_path / 'lamp.json'}: Lamp, {len(lamp['bones'])} bones"], r.stdout

    rigmap = {"format": "waldo-rigmap", "version": 1, "armature": "Lamp",
              "elements": [{"id": "large1", "type": "large"}], "total_cost": 1.0,
              "configurations": [{"name": "Lamp", "phrase": "lamp", "bones": ["Base"],
                                  "rotation_orders": {"Base": "z"},
                                  "bindings": [{"element": "large1", "bone": "Base", "channel": "rot", "axis": "z",
                                                "slot": 0, "sign": 1, "scale": 1.0}]}]}
    (tmp_path / "r.json").write_text(json.dumps(rigmap))
    head = {"format": "waldo-take", "version": 1, "created": "2026-12-16T20:00:00Z", "rate_hz": 10.0,
            "elements": [{"id": "large1", "type": "large", "unit": "deg", "port": "A"}]}
    rows = [json.dumps({"t": i / 10, "seq": i, "values": {"large1": 10.0 * i}}) for i in range(3)]
    (tmp_path / "t.jsonl").write_text("\n".join([json.dumps(head)] + rows) + "\n")
    out = tmp_path / "baked.blend"
    r = _waldo("blender", "apply", str(tmp_path / "r.json"), str(tmp_path / "t.jsonl"), str(blend), "-o", str(out),
               "--fps", "10")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{out}: 3 frames keyed on Lamp"), r.stdout
    assert "Read blend" not in r.stdout + r.stderr and "Saved" not in r.stdout and out.is_file()
