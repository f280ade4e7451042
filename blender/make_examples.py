"""Build the example armatures in Blender and export them.

``python -m waldo.blender.make_examples -o examples [--drone PATH]`` writes

* ``drone.json``: the Drone of the original system, rebuilt with
  :func:`blender.armature_io.build_armature` from the reference dump of
  Drone.blend and exported back;
* ``lamp.json``: a desk lamp after the paper's Fig. 2 (4 moving bones, 7 DOFs):
  ``Base`` (root; rotates about z and moves in x, y, z), then the connected
  ``LowerArm``, ``UpperArm`` and ``Head`` that each rotate about their local x
  only.  The arm lies in the armature's YZ plane with roll 0, so every bone's
  local x axis is the armature's x axis.  Dimensions in metres.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import bpy

from .armature_io import armature_to_dict, build_armature
from waldo.mapping.outfile import write_text_atomic

from .docio import dumps_armature

DEFAULT_DRONE = Path(__file__).resolve().parents[2] / "shared/reference/armatures/Drone.json"

_F, _T = False, True
#: the lamp: (name, parent, head, tail) in metres; base disc 4 cm high, arms ~29 cm, shade ~13 cm
LAMP_BONES = (
    ("Base", None, (0.0, 0.0, 0.0), (0.0, 0.0, 0.04)),
    ("LowerArm", "Base", (0.0, 0.0, 0.04), (0.0, -0.10, 0.31)),
    ("UpperArm", "LowerArm", (0.0, -0.10, 0.31), (0.0, 0.12, 0.50)),
    ("Head", "UpperArm", (0.0, 0.12, 0.50), (0.0, 0.24, 0.44)),
)


def lamp_document():
    """The lamp as a ``waldo-armature`` dict (before the trip through Blender)."""
    bones = []
    for name, parent, head, tail in LAMP_BONES:
        root = parent is None
        bones.append({
            "name": name, "parent": parent, "head": list(head), "tail": list(tail), "roll": 0.0,
            "rotation_mode": "XYZ", "use_connect": not root,
            "lock_location": [_F, _F, _F] if root else [_T, _T, _T],
            "lock_rotation": [_T, _T, _F] if root else [_F, _T, _T],
            "constraints": [],
        })
    return {"format": "waldo-armature", "version": 1, "name": "Lamp", "object": "Lamp", "bones": bones}


def through_blender(doc, name, source):
    """Build ``doc`` in Blender, export it again and remove the object."""
    obj = build_armature(doc, name)
    out = armature_to_dict(obj)
    out["source"] = source
    data = obj.data
    bpy.data.objects.remove(obj)
    bpy.data.armatures.remove(data)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m waldo.blender.make_examples", description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", default="examples", help="output folder (default: %(default)s)")
    ap.add_argument("--drone", default=str(DEFAULT_DRONE), help="reference dump of Drone.blend (JSON)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    ref = json.loads(Path(args.drone).read_text(encoding="utf-8"))
    drone = through_blender(ref, ref.get("object", "Drone"),
                            "rebuilt in Blender from the reference dump of Drone.blend "
                            "(grainsgroup/tui-nui-char-anim, saved with Blender 2.73)")
    lamp = through_blender(lamp_document(), "Lamp", "desk lamp after Lamberti et al. 2018, Fig. 2")
    for fname, doc in (("drone.json", drone), ("lamp.json", lamp)):
        write_text_atomic(out / fname, dumps_armature(doc), skip_unchanged=True)
        print(f"{out / fname}: {len(doc['bones'])} bones")
    return 0


if __name__ == "__main__":
    sys.exit(main())
